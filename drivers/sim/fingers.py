"""Simulated finger actuators (L12-R linear actuators, RDS3235 servos).

Each axis moves toward its target at a constant speed (the parts' no-load / loaded speeds),
within its end stops. Neither part reports its position, so the state is the model's estimate
(``measured=False``), exactly as the real driver reports it.
"""

from __future__ import annotations

from drivers.base import FingerReading, FingerState
from drivers.sim.config import FingerSimConfig

_AXES = ("left_mm", "right_mm", "left_deg", "right_deg")


class FingerModel:
    """Positions and targets of the four finger axes (stepped by the world)."""

    def __init__(self, config: FingerSimConfig) -> None:
        self.config = config
        self.position = dict.fromkeys(_AXES, 0.0)
        self.target = dict.fromkeys(_AXES, 0.0)

    def set_targets(self, **targets: float | None) -> None:
        """Sets targets (None keeps one), limited to the end stops."""
        c = self.config
        half = c.angle_range_deg / 2
        for axis, value in targets.items():
            if value is None:
                continue
            lo, hi = (0.0, c.stroke_mm) if axis.endswith("_mm") else (-half, half)
            self.target[axis] = min(max(float(value), lo), hi)

    def halt(self) -> None:
        """Every axis stops where it is (as after a controller error)."""
        self.target = dict(self.position)

    @property
    def moving(self) -> bool:
        """True while any axis is away from its target."""
        return any(self.position[a] != self.target[a] for a in _AXES)

    def step(self, dt_s: float) -> None:
        """Moves each axis toward its target at its rate."""
        if dt_s <= 0:
            return
        for axis in _AXES:
            err = self.target[axis] - self.position[axis]
            if err == 0.0:
                continue
            rate = (self.config.extension_speed_mm_s if axis.endswith("_mm")
                    else self.config.servo_speed_deg_s)
            reach = rate * dt_s
            self.position[axis] = self.target[axis] if abs(err) <= reach else \
                self.position[axis] + (reach if err > 0 else -reach)

    def state(self, timestamp_s: float) -> FingerState:
        """The estimated positions with their targets."""
        p, t = self.position, self.target
        return FingerState(
            left=FingerReading(p["left_mm"], p["left_deg"], t["left_mm"], t["left_deg"], False),
            right=FingerReading(p["right_mm"], p["right_deg"], t["right_mm"], t["right_deg"],
                                False),
            timestamp_s=timestamp_s,
        )
