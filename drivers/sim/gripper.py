"""Simulated WSG 32 in script mode.

The real gripper runs a Lua script that takes the newest position goal at its command rate
(20-30 Hz; 25 Hz here). The model does the same: ``move()`` only stores a goal; at every
command instant ``k / command_rate_hz`` the newest goal is sampled and held until the next
one. Between instants the width follows the held goal as a first-order lag (time constant
``lag_s``) whose rate is limited to the goal's speed (at most the mechanical maximum).

Squeezing an object: if an object between the fingers is wider than the opening, the
squeeze (object width minus opening) loads gel, pad and object as springs in series; the
motor's force limit stops the fingers where that force reaches ``grasp_force_n``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drivers.base import GraspState
from drivers.sim.config import GripperSimConfig

_TIME_EPS_S = 1e-9
_MOVING_MM_S = 0.01  # below this the lag's tail counts as settled
_SNAP_MM = 1e-4  # the lag's tail is cut here so the width settles exactly on the goal


@dataclass(frozen=True)
class GripLoad:
    """An object between the fingers: it touches both once the opening is below ``width_mm``;
    ``stiffness_n_per_mm`` is the combined series stiffness of gel, pad and object."""

    width_mm: float
    stiffness_n_per_mm: float


class WsgModel:
    """Width dynamics of the simulated WSG (stepped by the world)."""

    def __init__(self, config: GripperSimConfig) -> None:
        self.config = config
        self.width_mm = config.start_width_mm
        self.speed_mm_s = 0.0
        self.pending_goal: tuple[float, float] | None = None
        self.held_goal_mm = config.start_width_mm
        self.held_speed_mm_s = 0.0
        self.force_n = 0.0
        self.load: GripLoad | None = None
        self.samples = 0
        self._next_sample_s = 0.0

    def command(self, width_mm: float, speed_mm_s: float) -> None:
        """Stores the newest goal; it takes effect at the next command instant."""
        self.pending_goal = (float(width_mm), float(speed_mm_s))

    def halt(self) -> None:
        """Stops where the fingers are (stop, fast stop); drops any pending goal."""
        self.pending_goal = None
        self.held_goal_mm = self.width_mm
        self.held_speed_mm_s = 0.0

    @property
    def moving(self) -> bool:
        """True while the width changes or a goal is waiting for its command instant."""
        return abs(self.speed_mm_s) > _MOVING_MM_S or self.pending_goal is not None

    def step(self, t0_s: float, dt_s: float, load: GripLoad | None) -> None:
        """Advances from ``t0_s`` by ``dt_s``, splitting the step at command instants."""
        self.load = load
        t, t_end = t0_s, t0_s + dt_s
        w_start = self.width_mm
        while True:
            if self._next_sample_s <= t + _TIME_EPS_S:
                self._sample()
                period = 1.0 / self.config.command_rate_hz
                self._next_sample_s = (math.floor(t / period + _TIME_EPS_S) + 1) * period
            seg_end = min(t_end, self._next_sample_s)
            self._follow(seg_end - t)
            t = seg_end
            if t >= t_end - _TIME_EPS_S:
                break
        self.speed_mm_s = (self.width_mm - w_start) / dt_s if dt_s > 0 else 0.0
        self._update_force()

    def _sample(self) -> None:
        self.samples += 1
        if self.pending_goal is not None:
            goal, speed = self.pending_goal
            self.pending_goal = None
            self.held_goal_mm = min(max(goal, 0.0), self.config.max_width_mm)
            self.held_speed_mm_s = min(abs(speed), self.config.max_speed_mm_s)

    def _floor_mm(self) -> float:
        """Smallest reachable opening: where the squeeze force reaches the force limit."""
        if self.load is None:
            return 0.0
        return max(0.0, self.load.width_mm - self.config.grasp_force_n
                   / self.load.stiffness_n_per_mm)

    def _follow(self, dt_s: float) -> None:
        if dt_s <= 0:
            return
        goal = max(self.held_goal_mm, self._floor_mm())
        err = goal - self.width_mm
        if abs(err) <= _SNAP_MM:
            self.width_mm = goal
            return
        lag = self.config.lag_s
        step = err if lag <= 0 else err * -math.expm1(-dt_s / lag)
        limit = self.held_speed_mm_s * dt_s
        step = max(-limit, min(limit, step))
        self.width_mm += step

    def _update_force(self) -> None:
        if self.load is None or self.width_mm >= self.load.width_mm:
            self.force_n = 0.0
        else:
            self.force_n = (self.load.width_mm - self.width_mm) * self.load.stiffness_n_per_mm

    @property
    def squeeze_mm(self) -> float:
        """How much narrower than the object between the fingers the opening is."""
        if self.load is None:
            return 0.0
        return max(0.0, self.load.width_mm - self.width_mm)

    def grasp_state(self) -> GraspState:
        """HOLDING when squeezing at rest, GRASPING while closing on it, else
        POSITIONING / IDLE."""
        if self.force_n > 0:
            return GraspState.GRASPING if self.moving else GraspState.HOLDING
        return GraspState.POSITIONING if self.moving else GraspState.IDLE
