"""Parameters of the tactile MPC (paper eq. 1-5, Table II), parsed from the ``mpc:`` section.

Units: contact area in pixels of the 320x240 tactile frame, gripper width (position) in mm,
velocity in mm/s (positive = opening, the paper's convention), acceleration in mm/s^2.
The weights are those of the paper's cost with the contact area in pixels; the solver works
internally in ``area_unit_px`` (kilo-pixels by default) and rescales ``q_c`` so that the
optimum is the same.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..fields import FieldReader


@dataclass(frozen=True)
class MpcLimits:
    """Box limits on the predicted states and inputs (hard constraints of the QP)."""

    width_min_mm: float = 0.0
    width_max_mm: float = 68.0
    speed_max_mm_s: float = 10.0
    accel_max_mm_s2: float = 30.0

    @classmethod
    def parse(cls, reader: FieldReader) -> MpcLimits:
        width = reader.interval("width_mm", (cls.width_min_mm, cls.width_max_mm), strict=True)
        if width[0] < 0.0:
            raise reader.fail("width_mm", f"expected a low bound >= 0, got {width[0]:g}")
        limits = cls(
            width_min_mm=width[0],
            width_max_mm=width[1],
            speed_max_mm_s=reader.number("speed_mm_s", cls.speed_max_mm_s, gt=0.0),
            accel_max_mm_s2=reader.number("accel_mm_s2", cls.accel_max_mm_s2, gt=0.0),
        )
        reader.finish()
        return limits


@dataclass(frozen=True)
class SolverSettings:
    """OSQP settings used when a constraint is active (the rest are OSQP defaults).

    ``max_iter`` bounds the flat formulation's run; ``condensed_max_iter`` the condensed second
    attempt made when that one does not converge.
    """

    max_iter: int = 1000
    condensed_max_iter: int = 4000
    eps_abs: float = 1e-3
    eps_rel: float = 1e-3
    check_termination: int = 25
    polishing: bool = False
    warm_starting: bool = True

    @classmethod
    def parse(cls, reader: FieldReader) -> SolverSettings:
        settings = cls(
            max_iter=reader.integer("max_iter", cls.max_iter, ge=1),
            condensed_max_iter=reader.integer("condensed_max_iter", cls.condensed_max_iter, ge=1),
            eps_abs=reader.number("eps_abs", cls.eps_abs, gt=0.0),
            eps_rel=reader.number("eps_rel", cls.eps_rel, ge=0.0),
            check_termination=reader.integer("check_termination", cls.check_termination, ge=0),
            polishing=reader.boolean("polishing", cls.polishing),
            warm_starting=reader.boolean("warm_starting", cls.warm_starting),
        )
        reader.finish()
        return settings


@dataclass(frozen=True)
class StiffnessAdaptation:
    """Online estimate of the true dc/dp as a multiple of ``k_c_px_per_mm`` (see TactileMpc)."""

    enabled: bool = True
    rate: float = 0.5
    min_ratio: float = 0.25
    max_ratio: float = 4.0
    min_change_px: float = 1500.0
    min_contact_px: float = 300.0

    @classmethod
    def parse(cls, reader: FieldReader) -> StiffnessAdaptation:
        adaptation = cls(
            enabled=reader.boolean("enabled", cls.enabled),
            rate=reader.number("rate", cls.rate, gt=0.0, le=1.0),
            min_ratio=reader.number("min_ratio", cls.min_ratio, gt=0.0, le=1.0),
            max_ratio=reader.number("max_ratio", cls.max_ratio, ge=1.0),
            min_change_px=reader.number("min_change_px", cls.min_change_px, gt=0.0),
            min_contact_px=reader.number("min_contact_px", cls.min_contact_px, ge=0.0),
        )
        reader.finish()
        return adaptation


@dataclass(frozen=True)
class AreaPlausibility:
    """Which measured contact areas are physically possible (others are ignored, counted).

    A frame whose area exceeds ``max_area_px`` (most of the gel: a black, saturated or
    re-lit frame, not a contact) or that differs from the last accepted area by more than
    ``max_rate_px_s`` per second of tree time is not a measurement of the contact.
    """

    max_area_px: float = 40000.0
    max_rate_px_s: float = 1_000_000.0

    @classmethod
    def parse(cls, reader: FieldReader) -> AreaPlausibility:
        out = cls(
            max_area_px=reader.number("max_area_px", cls.max_area_px, gt=0.0),
            max_rate_px_s=reader.number("max_rate_px_s", cls.max_rate_px_s, gt=0.0),
        )
        reader.finish()
        return out


@dataclass(frozen=True)
class MpcConfig:
    """Everything the tactile MPC needs; defaults are the paper's Table II."""

    c_desired_px: float = 5500.0
    q_c: float = 1.0
    q_v: float = 2.0
    q_a: float = 1.0
    terminal_weight: float = 10.0
    horizon: int = 30
    k_c_px_per_mm: float = 50000.0
    rate_hz: float = 60.0
    area_unit_px: float = 1000.0
    goal_lookahead_s: float = 0.04
    goal_speed_floor_mm_s: float = 1.0
    limits: MpcLimits = field(default_factory=MpcLimits)
    solver: SolverSettings = field(default_factory=SolverSettings)
    adaptation: StiffnessAdaptation = field(default_factory=StiffnessAdaptation)
    plausibility: AreaPlausibility = field(default_factory=AreaPlausibility)

    @property
    def dt_s(self) -> float:
        """The controller period (the model's time step)."""
        return 1.0 / self.rate_hz

    @classmethod
    def from_mapping(cls, section: Mapping[str, Any] | None, prefix: str = "mpc") -> MpcConfig:
        """Parse the ``mpc:`` mapping; errors carry ``prefix.<field>`` as the key."""
        reader = FieldReader(section, prefix)
        config = cls(
            c_desired_px=reader.number("c_desired_px", cls.c_desired_px, gt=0.0),
            q_c=reader.number("q_c", cls.q_c, gt=0.0),
            q_v=reader.number("q_v", cls.q_v, ge=0.0),
            q_a=reader.number("q_a", cls.q_a, gt=0.0),
            terminal_weight=reader.number("terminal_weight", cls.terminal_weight, ge=1.0),
            horizon=reader.integer("horizon", cls.horizon, ge=2, le=200),
            k_c_px_per_mm=reader.number("k_c_px_per_mm", cls.k_c_px_per_mm, gt=0.0),
            rate_hz=reader.number("rate_hz", cls.rate_hz, gt=0.0, le=1000.0),
            area_unit_px=reader.number("area_unit_px", cls.area_unit_px, gt=0.0),
            goal_lookahead_s=reader.number("goal_lookahead_s", cls.goal_lookahead_s, gt=0.0),
            goal_speed_floor_mm_s=reader.number("goal_speed_floor_mm_s", cls.goal_speed_floor_mm_s, ge=0.0),
            limits=MpcLimits.parse(reader.child("limits", optional=True)),
            solver=SolverSettings.parse(reader.child("solver", optional=True)),
            adaptation=StiffnessAdaptation.parse(reader.child("adaptation", optional=True)),
            plausibility=AreaPlausibility.parse(reader.child("plausibility", optional=True)),
        )
        horizon_s = config.horizon / config.rate_hz
        if config.goal_lookahead_s > horizon_s:
            raise reader.fail(
                "goal_lookahead_s",
                f"expected a value <= the horizon "
                f"({config.horizon} steps = {horizon_s:g} s), "
                f"got {config.goal_lookahead_s:g}",
            )
        if config.goal_speed_floor_mm_s > config.limits.speed_max_mm_s:
            raise reader.fail(
                "goal_speed_floor_mm_s",
                f"expected a value <= limits.speed_mm_s "
                f"({config.limits.speed_max_mm_s:g}), "
                f"got {config.goal_speed_floor_mm_s:g}",
            )
        reader.finish()
        return config

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> MpcConfig:
        """Parse ``config["mpc"]`` from the whole configuration."""
        return cls.from_mapping(config.get("mpc"), "mpc")
