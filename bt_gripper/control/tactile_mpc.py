"""The tactile MPC loop: state estimate, solve, fallback, and the gripper goal.

:class:`TactileMpc` is ticked at the MPC rate (60 Hz by default) with whatever is new:

- a contact area measured on a tactile frame (25 Hz on the GelSight Mini), with the frame's
  age. The area is carried forward from the frame's capture to now with the model, using the
  width change since the capture; between frames it is predicted with the model (eq. 1) from
  the planned motion, so the loop runs at 60 Hz;
- a measured gripper width, which replaces the model's position when available. The velocity
  is always the model's (the gripper's own speed reading is too coarse to differentiate).

**Stiffness adaptation** (``mpc.adaptation``, on by default; not in the paper). The model's
``K_c`` is the contact-area gain per mm of squeeze; a real object may be half or twice as
stiff. With a fixed ``K_c`` the plan then under- or overshoots every frame and, against a
WSG that applies goals at 25 Hz with a lag, converges slowly (stiff objects) or rings. The
ratio ``kappa`` of the measured to the modelled gain is estimated from pairs of frames whose
capture widths differ enough (``min_change_px`` of modelled area change), as a log-average
with weight ``rate``, clipped to ``[min_ratio, max_ratio]``. The QP keeps its model and
matrices: it is handed the contact error divided by ``kappa``, which makes its planned motion
right for the true gain, and predictions use ``kappa * K_c``.

Each tick solves the MPC (:class:`~bt_gripper.control.mpc_solver.TactileMpcSolver`). When the
solver fails (OSQP not SOLVED: infeasible, iteration limit, garbage) the tick falls back to the
previous plan shifted by the ticks since it was made, if that plan still respects every box
limit from the current state, else to braking (decelerate to rest at the acceleration limit).
Every fallback is counted in :attr:`TactileMpc.stats`.

**Implausible areas** (``mpc.plausibility``) are ignored: an area above ``max_area_px`` (the
whole gel, as a black or saturated frame reads) or one that moved from the last accepted area
faster than ``max_rate_px_s``. Such a tick runs on the model's prediction, as between frames,
so the width is never driven by them; :attr:`TactileMpc.implausible` counts them (across
resets) and :meth:`TactileMpc.plausible` screens an area before the grasp starts.

The output is a goal for a WSG in script mode, which applies the newest goal only 20-30 times a
second: the width the plan reaches ``goal_lookahead_s`` ahead (one goal period), and the speed
that covers that distance in that time. A goal width is always inside the width box and a goal
speed inside ``[goal_speed_floor_mm_s, speed_max]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .contact_model import STATE_DIM
from .mpc_config import MpcConfig
from .mpc_solver import TactileMpcSolver


@dataclass(frozen=True)
class GripperGoal:
    """A position goal for the parallel gripper."""

    width_mm: float
    speed_mm_s: float


@dataclass(frozen=True)
class MpcStep:
    """What one tick decided.

    Attributes:
        goal: the gripper goal to send.
        accel_mm_s2: the acceleration applied to the model this tick.
        contact_area_px: the estimated contact area now (measured and carried forward, or
            predicted).
        measured: True if a new contact-area measurement was used this tick.
        path: ``"closed_form"``, ``"osqp"``, ``"fallback_shift"`` or ``"fallback_brake"``.
        iterations: OSQP iterations this tick (0 without OSQP).
        predicted_px: the contact area predicted at the end of the horizon.
        stiffness_ratio: the current estimate of true / modelled contact gain.
    """

    goal: GripperGoal
    accel_mm_s2: float
    contact_area_px: float
    measured: bool
    path: str
    iterations: int
    predicted_px: float
    stiffness_ratio: float


@dataclass
class MpcStats:
    """Counters since the last :meth:`TactileMpc.reset`."""

    steps: int = 0
    closed_form: int = 0
    osqp: int = 0
    condensed: int = 0
    fallbacks: int = 0
    implausible: int = 0
    osqp_iterations: int = 0
    last_failure: str = ""


class TactileMpc:
    """The paper's tactile MPC as a 60 Hz controller producing WSG goals."""

    def __init__(self, config: MpcConfig, *, solver: TactileMpcSolver | None = None) -> None:
        self.config = config
        self.solver = solver if solver is not None else TactileMpcSolver(config)
        self.stats = MpcStats()
        self._c_desired_px = config.c_desired_px
        self._state = np.zeros(STATE_DIM)  # [c_px, p_mm, v_mm_s], estimated
        self._plan: np.ndarray | None = None
        self._plan_age = 0
        self._widths = np.zeros(config.horizon + 1)  # width at the last ticks, newest first
        self._kappa = 1.0
        self._anchor: tuple[float, float] | None = None  # (area_px, width_mm) of a frame
        self._ready = False
        self._accepted: tuple[float, int] | None = None  # last accepted area, tick it came
        self._ticks = 0
        self.implausible = 0

    # ---------------------------------------------------------------- setup

    def reset(self, *, width_mm: float, contact_area_px: float = 0.0, speed_mm_s: float = 0.0) -> None:
        """Start a grasp from the given state (counters cleared, no previous plan)."""
        for name, value in (
            ("width_mm", width_mm),
            ("contact_area_px", contact_area_px),
            ("speed_mm_s", speed_mm_s),
        ):
            _check_finite(name, value)
        limit = self.config.limits.speed_max_mm_s
        self._state = np.array([contact_area_px, width_mm, min(max(speed_mm_s, -limit), limit)])
        self._plan = None
        self._plan_age = 0
        self._widths = np.full(self.config.horizon + 1, float(width_mm))
        self._kappa = 1.0
        self._anchor = None
        self.stats = MpcStats()
        self._ready = True
        self._ticks = 0
        self._accepted = (float(contact_area_px), 0)

    @property
    def c_desired_px(self) -> float:
        """The contact-area setpoint (defaults to the config's ``c_desired_px``)."""
        return self._c_desired_px

    @c_desired_px.setter
    def c_desired_px(self, value: float) -> None:
        _check_finite("c_desired_px", value)
        if value <= 0.0:
            raise ValueError(f"c_desired_px: expected a value > 0, got {value:g}")
        self._c_desired_px = float(value)

    @property
    def state(self) -> tuple[float, float, float]:
        """The current estimate ``(contact_area_px, width_mm, speed_mm_s)``."""
        c, p, v = self._state
        return float(c), float(p), float(v)

    @property
    def stiffness_ratio(self) -> float:
        """The estimated true / modelled contact gain (1 without adaptation)."""
        return self._kappa

    def plausible(self, area_px: float) -> bool:
        """False for an area that cannot be a contact: non-finite, above ``max_area_px``, or
        changed faster than ``max_rate_px_s`` from the last accepted one (as of the next
        tick)."""
        rule = self.config.plausibility
        ok = math.isfinite(area_px) and 0.0 <= area_px <= rule.max_area_px
        if ok and self._accepted is not None:
            last_px, tick = self._accepted
            elapsed_s = max(self._ticks + 1 - tick, 1) * self.config.dt_s
            ok = abs(area_px - last_px) <= rule.max_rate_px_s * elapsed_s
        return ok

    def screen(self, area_px: float) -> bool:
        """:meth:`plausible`, counting an implausible area in :attr:`implausible` and the
        stats (for a caller that screens frames before or between steps)."""
        if self.plausible(area_px):
            return True
        self.implausible += 1
        self.stats.implausible += 1
        return False

    # ---------------------------------------------------------------- the tick

    def step(
        self, *, contact_area_px: float | None = None, area_age_s: float = 0.0, width_mm: float | None = None
    ) -> MpcStep:
        """One controller tick; pass the measurements that are new since the last tick.

        Args:
            contact_area_px: the area of a tactile frame not seen before, else None.
            area_age_s: how long ago that frame was captured (tree time now minus the frame's
                timestamp).
            width_mm: the measured gripper width, else None (the model's width is used).
        """
        if not self._ready:
            raise RuntimeError("TactileMpc.step() before reset(width_mm=...)")
        if width_mm is not None:
            _check_finite("width_mm", width_mm)
            self._state[1] = width_mm
        self._widths[1:] = self._widths[:-1]
        self._widths[0] = self._state[1]
        if contact_area_px is not None:
            _check_finite("contact_area_px", contact_area_px)  # NaN is a bug, not a frame
        if contact_area_px is not None and not self.screen(contact_area_px):
            contact_area_px = None  # predicted, as between frames
        self._ticks += 1
        if contact_area_px is not None:
            _check_finite("area_age_s", area_age_s)
            self._accepted = (float(contact_area_px), self._ticks)
            self._measure(contact_area_px, max(area_age_s, 0.0))

        c, p, v = self.state
        target, kappa = self._c_desired_px, self._kappa
        # The QP plans in the model's units: the error scaled to what K_c would have produced.
        plan = self.solver.solve(target + (c - target) / kappa, p, v, target)
        self.stats.steps += 1
        if plan.ok:
            accel, states, path = plan.accel_mm_s2, plan.states, plan.path
            self._plan, self._plan_age = accel, 0
            if path == "osqp":
                self.stats.osqp += 1
            elif path == "osqp_condensed":
                self.stats.condensed += 1
            else:
                self.stats.closed_form += 1
        else:
            self.stats.fallbacks += 1
            self.stats.last_failure = plan.status
            accel, states, path = self._fallback(target + (c - target) / kappa, p, v)
        self.stats.osqp_iterations += plan.iterations
        self._plan_age += 1

        limits = self.config.limits
        accel_0 = min(max(float(accel[0]), -limits.accel_max_mm_s2), limits.accel_max_mm_s2)
        goal = self._goal(p, states)
        dt = self.config.dt_s
        self._state = np.array(
            [
                c - kappa * self.config.k_c_px_per_mm * dt * v,
                p + dt * v + 0.5 * dt * dt * accel_0,
                min(max(v + dt * accel_0, -limits.speed_max_mm_s), limits.speed_max_mm_s),
            ]
        )
        predicted = target + kappa * (float(states[-1, 0]) - target)
        return MpcStep(goal, accel_0, c, contact_area_px is not None, path, plan.iterations, predicted, kappa)

    # ---------------------------------------------------------------- helpers

    def _measure(self, area_px: float, age_s: float) -> None:
        """Take a frame's area: adapt the stiffness ratio, carry the area forward to now."""
        k_c = self.config.k_c_px_per_mm
        width_at_capture = self._width_ago(age_s)
        adaptation = self.config.adaptation
        if adaptation.enabled:
            if self._anchor is None or min(area_px, self._anchor[0]) < adaptation.min_contact_px:
                self._anchor = (area_px, width_at_capture)
            else:
                squeeze_mm = self._anchor[1] - width_at_capture
                if abs(squeeze_mm) * k_c >= adaptation.min_change_px:
                    ratio = (area_px - self._anchor[0]) / (k_c * squeeze_mm)
                    ratio = min(max(ratio, adaptation.min_ratio), adaptation.max_ratio)
                    log_kappa = math.log(self._kappa)
                    log_kappa += adaptation.rate * (math.log(ratio) - log_kappa)
                    self._kappa = min(max(math.exp(log_kappa), adaptation.min_ratio), adaptation.max_ratio)
                    self._anchor = (area_px, width_at_capture)
        self._state[0] = area_px - self._kappa * k_c * (self._widths[0] - width_at_capture)

    def _width_ago(self, age_s: float) -> float:
        """The width ``age_s`` ago, interpolated between ticks (oldest kept if older)."""
        ticks = min(age_s * self.config.rate_hz, len(self._widths) - 1.0)
        index = min(int(ticks), len(self._widths) - 2)
        fraction = ticks - index
        return float(self._widths[index] + fraction * (self._widths[index + 1] - self._widths[index]))

    def _fallback(self, c: float, p: float, v: float) -> tuple[np.ndarray, np.ndarray, str]:
        """The previous plan shifted, if it still fits the box from here; else a brake."""
        horizon = self.config.horizon
        if self._plan is not None and self._plan_age < horizon:
            shifted = np.concatenate([self._plan[self._plan_age :], np.zeros(self._plan_age)])
            states = self.solver.predict(c, p, v, shifted)
            if self._within_box(shifted, states):
                return shifted, states, "fallback_shift"
        limits = self.config.limits
        dt = self.config.dt_s
        brake = np.zeros(horizon)
        speed = v
        for k in range(horizon):
            brake[k] = min(max(-speed / dt, -limits.accel_max_mm_s2), limits.accel_max_mm_s2)
            speed += dt * brake[k]
        return brake, self.solver.predict(c, p, v, brake), "fallback_brake"

    def _within_box(self, accel: np.ndarray, states: np.ndarray) -> bool:
        limits = self.config.limits
        slack = 1e-9
        return bool(
            np.all(np.abs(accel) <= limits.accel_max_mm_s2 + slack)
            and np.all(np.abs(states[:, 2]) <= limits.speed_max_mm_s + slack)
            and np.all(states[:, 1] >= limits.width_min_mm - slack)
            and np.all(states[:, 1] <= limits.width_max_mm + slack)
        )

    def _goal(self, width_now_mm: float, states: np.ndarray) -> GripperGoal:
        """Where the plan is one goal period ahead, and the speed to get there in time."""
        cfg, limits = self.config, self.config.limits
        steps = cfg.goal_lookahead_s * cfg.rate_hz
        widths = np.concatenate([[width_now_mm], states[:, 1]])
        index = min(math.floor(steps), len(widths) - 2)
        fraction = steps - index
        target = widths[index] + fraction * (widths[index + 1] - widths[index])
        target = min(max(float(target), limits.width_min_mm), limits.width_max_mm)
        speed = abs(target - width_now_mm) / cfg.goal_lookahead_s
        speed = min(max(speed, cfg.goal_speed_floor_mm_s), limits.speed_max_mm_s)
        return GripperGoal(target, speed)


def _check_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
