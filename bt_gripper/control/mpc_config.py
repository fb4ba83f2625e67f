"""Parameters of the tactile MPC (paper eq. 1-5, Table II): the ``mpc:`` section of the config.

Units: contact area in pixels of the 320x240 tactile frame, gripper width (position) in mm,
velocity in mm/s (positive = opening, the paper's convention), acceleration in mm/s^2.
The weights are those of the paper's cost with the contact area in pixels; the solver works
internally in ``area_unit_px`` (kilo-pixels by default) and rescales ``q_c`` so that the
optimum is the same.
"""

from __future__ import annotations

from pydantic import model_validator

from ..sections import ConfigFieldError, Field, Flag, Integer, Number, OpenInterval, Section


class MpcLimits(Section):
    """Box limits on the predicted states and inputs (hard constraints of the QP)."""

    width_mm: OpenInterval = Field((0.0, 68.0), description="gripper width p in the prediction, "
                                   "[min, max] mm (WSG 32 stroke)")
    speed_mm_s: Number = Field(10.0, gt=0, description="largest |v| in the prediction, mm/s "
                               "(LeTac-MPC's vel_max)")
    accel_mm_s2: Number = Field(30.0, gt=0, description="largest |a| in the prediction, mm/s^2 "
                                "(LeTac-MPC's acc_max)")

    @model_validator(mode="after")
    def _width_from_zero(self) -> MpcLimits:
        if self.width_mm[0] < 0.0:
            raise ConfigFieldError("width_mm", f"expected a low bound >= 0, got {self.width_mm[0]:g}")
        return self

    @property
    def width_min_mm(self) -> float:
        return self.width_mm[0]

    @property
    def width_max_mm(self) -> float:
        return self.width_mm[1]

    @property
    def speed_max_mm_s(self) -> float:
        return self.speed_mm_s

    @property
    def accel_max_mm_s2(self) -> float:
        return self.accel_mm_s2


class SolverSettings(Section):
    """OSQP settings used when a constraint is active (the rest are OSQP defaults).

    ``max_iter`` bounds the flat formulation's run; ``condensed_max_iter`` the condensed second
    attempt made when that one does not converge.
    """

    max_iter: Integer = Field(1000, ge=1, description="iterations of the flat QP before the "
                              "condensed retry, count")
    condensed_max_iter: Integer = Field(4000, ge=1, description="iterations of that retry before "
                                        "the tick falls back to the previous plan, count")
    eps_abs: Number = Field(1e-3, gt=0, description="OSQP's absolute tolerance, in the QP's units")
    eps_rel: Number = Field(1e-3, ge=0, description="OSQP's relative tolerance, dimensionless")
    check_termination: Integer = Field(25, ge=0, description="iterations between OSQP's "
                                       "convergence checks, count")
    polishing: Flag = Field(False, description="OSQP's active-set polish (prints on every solve "
                            "when inactive)")
    warm_starting: Flag = Field(True, description="start each solve from the previous solution")


class StiffnessAdaptation(Section):
    """Online estimate of the true dc/dp as a multiple of ``k_c_px_per_mm`` (see TactileMpc;
    not in the paper)."""

    enabled: Flag = Field(True, description="estimate the true contact gain online (false: the "
                          "paper's fixed K_c)")
    rate: Number = Field(0.5, gt=0, le=1, description="weight of a new estimate in the running "
                         "log-average")
    min_ratio: Number = Field(0.25, gt=0, le=1, description="lowest true / modelled gain accepted, "
                              "dimensionless")
    max_ratio: Number = Field(4.0, ge=1, description="highest true / modelled gain accepted, "
                              "dimensionless")
    min_change_px: Number = Field(1500.0, gt=0, description="modelled area change between two "
                                  "frames before they give an estimate, px")
    min_contact_px: Number = Field(300.0, ge=0, description="contact area both frames need before "
                                   "they give an estimate, px")


class AreaPlausibility(Section):
    """Which measured contact areas are physically possible (others are ignored, counted).

    A frame whose area exceeds ``max_area_px`` (most of the gel: a black, saturated or
    re-lit frame, not a contact) or that differs from the last accepted area by more than
    ``max_rate_px_s`` per second of tree time is not a measurement of the contact.
    """

    max_area_px: Number = Field(40000.0, gt=0, description="a measured area above this (most of "
                                "the 76,800 px gel: a black or saturated frame) is ignored and "
                                "counted, px")
    max_rate_px_s: Number = Field(1_000_000.0, gt=0, description="an area that changed faster "
                                  "than this since the last accepted one is ignored and counted, "
                                  "px/s")


class MpcConfig(Section):
    """The tactile MPC (the paper's eq. 1-5); every default but the set-point is Table II's."""

    c_desired_px: Number = Field(gt=0, description="contact-area set-point, px of the 320x240 "
                                 "frame (Table II); trees use it as "
                                 "`$config.mpc.c_desired_px`, mpc_grasp's c_desired overrides it")
    q_c: Number = Field(1.0, gt=0, description="Q_c, cost per px^2 of contact-area error")
    q_v: Number = Field(2.0, ge=0, description="Q_v, cost per (mm/s)^2 of gripper velocity")
    q_a: Number = Field(1.0, gt=0, description="Q_a, cost per (mm/s^2)^2 of gripper acceleration")
    terminal_weight: Number = Field(10.0, ge=1, description="P, factor on Q for the last "
                                    "predicted state, dimensionless")
    horizon: Integer = Field(30, ge=2, le=200, description="N, prediction steps (30 x 1/60 s = "
                             "0.5 s)")
    k_c_px_per_mm: Number = Field(50000.0, gt=0, description="K_c, modelled contact area gained "
                                  "per mm of closing, px/mm")
    rate_hz: Number = Field(60.0, gt=0, le=1000, description="controller rate, Hz; one model "
                            "step is 1/rate_hz s (the tree's tick)")
    area_unit_px: Number = Field(1000.0, gt=0, description="px per internal contact-area unit "
                                 "(kilo-pixels: the solver's conditioning only)")
    goal_lookahead_s: Number = Field(0.04, gt=0, description="the width goal sent is the plan's "
                                     "width this far ahead, s (the WSG takes about 25 goals/s)")
    goal_speed_floor_mm_s: Number = Field(1.0, ge=0, description="slowest goal speed sent, mm/s "
                                          "(a WSG goal at speed 0 never moves)")
    limits: MpcLimits = Field(default_factory=dict, description="box constraints of the QP "
                              "on every predicted step")
    solver: SolverSettings = Field(default_factory=dict, description="OSQP settings, "
                                   "used only when a limit is active")
    adaptation: StiffnessAdaptation = Field(default_factory=dict,
                                            description="online estimate of true / modelled "
                                            "contact gain")
    plausibility: AreaPlausibility = Field(default_factory=dict,
                                           description="measured areas that cannot be a contact "
                                           "are ignored (and counted)")

    @property
    def dt_s(self) -> float:
        """The controller period (the model's time step)."""
        return 1.0 / self.rate_hz

    @model_validator(mode="after")
    def _consistent(self) -> MpcConfig:
        horizon_s = self.horizon / self.rate_hz
        if self.goal_lookahead_s > horizon_s:
            raise ConfigFieldError("goal_lookahead_s", f"expected a value <= the horizon ({self.horizon} "
                                f"steps = {horizon_s:g} s), got {self.goal_lookahead_s:g}")
        if self.goal_speed_floor_mm_s > self.limits.speed_mm_s:
            raise ConfigFieldError("goal_speed_floor_mm_s", f"expected a value <= limits.speed_mm_s "
                                f"({self.limits.speed_mm_s:g}), got {self.goal_speed_floor_mm_s:g}")
        return self

