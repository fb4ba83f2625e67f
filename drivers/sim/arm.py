"""Simulated UR5e: a Cartesian TCP model with speed and acceleration limits.

The TCP moves straight toward its goal; each step its velocity changes at most by
``accel * dt`` toward ``min(speed, braking speed for the distance left)``, so it accelerates,
cruises and brakes to
stop on the goal (a trapezoidal profile that also handles a goal replaced mid-motion). The
pose is treated as one 6-vector in which 1 degree of rotation counts as 1 mm, so rotation
finishes together with translation. Joint moves are simulated as Cartesian moves to the
forward-kinematics pose of the goal joints (the sim has no inverse kinematics), at a TCP speed
of ``joint speed * joint_lever_mm``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from drivers.base import Pose, SafetyState
from drivers.sim.config import ArmSimConfig
from drivers.sim.kinematics import ur5e_tcp_pose

_EPS_MM = 1e-6


class ArmModel:
    """State and motion of the simulated arm (no I/O, no time source: stepped by the world)."""

    def __init__(self, config: ArmSimConfig) -> None:
        self.config = config
        self.pose: list[float] = config.start_pose.as_list()
        self.velocity: list[float] = [0.0] * 6
        self.goal: list[float] | None = None
        self.speed_mm_s = 0.0
        self.accel_mm_s2 = 1.0
        self.stopping = False
        self.safety = SafetyState.NORMAL
        self.stop_reason = ""
        self.q_deg: list[float] | None = None

    @property
    def moving(self) -> bool:
        """True while a motion is running or braking."""
        return self.goal is not None or any(v != 0.0 for v in self.velocity)

    def tcp_pose(self) -> Pose:
        """The current TCP pose."""
        return Pose(*self.pose)

    def start_linear(self, pose: Pose, speed_mm_s: float, accel_mm_s2: float) -> None:
        """Starts (or redirects) a straight-line motion to ``pose``."""
        self.goal = pose.as_list()
        self.speed_mm_s = float(speed_mm_s)
        self.accel_mm_s2 = float(accel_mm_s2)
        self.stopping = False
        self.q_deg = None

    def start_joint(self, q_deg: Sequence[float], speed_deg_s: float,
                    accel_deg_s2: float) -> None:
        """Starts a joint move, simulated as a Cartesian move to the goal's FK pose."""
        lever = self.config.joint_lever_mm
        pose = ur5e_tcp_pose(q_deg, self.config.tool_length_mm)
        self.start_linear(pose, math.radians(speed_deg_s) * lever,
                          math.radians(accel_deg_s2) * lever)
        self.q_deg = [float(q) for q in q_deg]

    def stop(self) -> None:
        """Brakes at the current acceleration and ends the motion."""
        self.goal = None
        self.stopping = True

    def halt(self, state: SafetyState, reason: str) -> None:
        """Stops at once and latches a safety stop (protective or emergency)."""
        self.goal = None
        self.velocity = [0.0] * 6
        self.stopping = False
        self.safety = state
        self.stop_reason = reason

    def unlock(self) -> None:
        """Clears a latched protective stop."""
        self.safety = SafetyState.NORMAL
        self.stop_reason = ""

    def step(self, dt_s: float) -> None:
        """Advances the motion by ``dt_s``."""
        if dt_s <= 0 or not self.moving:
            return
        a_max = self.accel_mm_s2
        v = self.velocity
        if self.goal is None:
            speed = math.sqrt(sum(c * c for c in v))
            new_speed = max(0.0, speed - a_max * dt_s)
            scale = new_speed / speed if speed > 0 else 0.0
            self.velocity = v = [c * scale for c in v]
            self.pose = [p + c * dt_s for p, c in zip(self.pose, v, strict=True)]
            if new_speed == 0.0:
                self.velocity = [0.0] * 6
                self.stopping = False
            return
        delta = [g - p for g, p in zip(self.goal, self.pose, strict=True)]
        dist = math.sqrt(sum(c * c for c in delta))
        if dist < _EPS_MM:
            self._arrive()
            return
        # The fastest speed from which braking by a*dt per step still stops within `dist`
        # (the discrete form of sqrt(2 a d), which would arrive with speed left over).
        a_dt = a_max * dt_s
        brake = a_dt * (math.sqrt(0.25 + 2.0 * dist / (a_dt * dt_s)) - 0.5)
        want = min(self.speed_mm_s, brake)
        target_v = [c / dist * want for c in delta]
        dv = [t - c for t, c in zip(target_v, v, strict=True)]
        dv_norm = math.sqrt(sum(c * c for c in dv))
        limit = a_max * dt_s
        if dv_norm > limit:
            dv = [c * limit / dv_norm for c in dv]
        v = [c + d for c, d in zip(v, dv, strict=True)]
        travel = math.sqrt(sum(c * c for c in v)) * dt_s
        # Arrive exactly when this step's travel would reach (or pass) the goal.
        if travel >= dist - _EPS_MM and sum(c * d for c, d in zip(v, delta, strict=True)) > 0:
            self._arrive()
            return
        self.velocity = v
        self.pose = [p + c * dt_s for p, c in zip(self.pose, v, strict=True)]

    def _arrive(self) -> None:
        assert self.goal is not None
        self.pose = list(self.goal)
        self.goal = None
        self.velocity = [0.0] * 6
