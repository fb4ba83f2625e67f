"""The one safety layer: every command passes these checks before any driver sees it.

Limits come from the config's ``limits:`` (see configs/default.yaml). A command outside them
is refused with :class:`drivers.base.SafetyLimitError` naming the limit's config key, the
value and the allowed range; it is never clamped and never reaches the device. Every command
that passes emits a ``command`` event, every refusal a ``refused`` event.

Checked: arm TCP goal inside the workspace box, TCP speed and acceleration, joint goals,
joint speed and acceleration; gripper width and speed; finger extension (actuator stroke)
and angle (servo range). Readings (``state()``, ``latest()`` ...) pass through unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from drivers.base import (
    Arm,
    ConfigFieldError,
    EventListener,
    FieldReader,
    FingerActuators,
    FingerState,
    GripperLimits,
    GripperState,
    ParallelGripper,
    Pose,
    SafetyLimitError,
    SafetyState,
)

Interval = tuple[float, float]


@dataclass(frozen=True)
class ArmLimits:
    """Workspace box of the TCP (base frame) and motion limits of the arm."""

    x_mm: Interval
    y_mm: Interval
    z_mm: Interval
    max_speed_mm_s: float
    max_accel_mm_s2: float
    joint_deg: Interval
    max_joint_speed_deg_s: float
    max_joint_accel_deg_s2: float


@dataclass(frozen=True)
class GripperSafetyLimits:
    """Allowed opening and finger speed of the parallel gripper."""

    width_mm: Interval
    max_speed_mm_s: float


@dataclass(frozen=True)
class FingerSafetyLimits:
    """Allowed extension of the linear actuators and angle of the servos."""

    stroke_mm: Interval
    angle_deg: Interval


@dataclass(frozen=True)
class SafetyLimits:
    """All limits of the cell, parsed from ``limits:``."""

    arm: ArmLimits
    gripper: GripperSafetyLimits
    fingers: FingerSafetyLimits

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> SafetyLimits:
        """Parses ``limits`` of the whole config; raises ConfigFieldError at the bad key."""
        r = FieldReader(config, "").child("limits")
        a = r.child("arm")
        box = a.child("workspace_mm")
        arm = ArmLimits(
            x_mm=box.interval("x"), y_mm=box.interval("y"), z_mm=box.interval("z"),
            max_speed_mm_s=a.number("max_speed_mm_s", gt=0),
            max_accel_mm_s2=a.number("max_accel_mm_s2", gt=0),
            joint_deg=a.interval("joint_deg"),
            max_joint_speed_deg_s=a.number("max_joint_speed_deg_s", gt=0),
            max_joint_accel_deg_s2=a.number("max_joint_accel_deg_s2", gt=0),
        )
        box.finish()
        a.finish()
        g = r.child("gripper")
        gripper = GripperSafetyLimits(width_mm=g.interval("width_mm"),
                                      max_speed_mm_s=g.number("max_speed_mm_s", gt=0))
        g.finish()
        f = r.child("fingers")
        fingers = FingerSafetyLimits(stroke_mm=f.interval("stroke_mm"),
                                     angle_deg=f.interval("angle_deg"))
        f.finish()
        r.finish()
        return cls(arm, gripper, fingers)

    def check_poses(self, poses: Mapping[str, Pose]) -> None:
        """Raises ConfigFieldError (``poses.NAME``) for a named pose outside the workspace."""
        a = self.arm
        for name, pose in poses.items():
            for axis, value, (lo, hi) in (("x", pose.x_mm, a.x_mm), ("y", pose.y_mm, a.y_mm),
                                          ("z", pose.z_mm, a.z_mm)):
                if not lo <= value <= hi:
                    raise ConfigFieldError(
                        f"poses.{name}", f"{axis}_mm={value:g} is outside "
                                         f"limits.arm.workspace_mm.{axis} {_closed(lo, hi)}")


def _closed(lo: float, hi: float) -> str:
    return f"[{lo:g}, {hi:g}]"


def _half_open(hi: float) -> str:
    return f"(0, {hi:g}]"


def _is_number(value: Any) -> bool:
    return (not isinstance(value, bool) and isinstance(value, (int, float))
            and math.isfinite(value))


class _Guard:
    """Checks values for one device and reports commands and refusals."""

    def __init__(self, device: str, emit: EventListener) -> None:
        self.device = device
        self.emit = emit

    def refuse(self, op: str, limit: str, value: Any, allowed: str) -> SafetyLimitError:
        self.emit({"kind": "refused", "device": self.device, "op": op, "limit": limit,
                   "value": value, "allowed": allowed})
        return SafetyLimitError(self.device, limit, value, allowed,
                                f"{op} refused: {limit}: {value!r} is outside {allowed}")

    def within(self, op: str, limit: str, value: Any, lo: float, hi: float) -> None:
        if not (_is_number(value) and lo <= value <= hi):
            raise self.refuse(op, limit, value, _closed(lo, hi))

    def positive(self, op: str, limit: str, value: Any, hi: float, *,
                 zero_ok: bool = False) -> None:
        ok = _is_number(value) and (value >= 0 if zero_ok else value > 0) and value <= hi
        if not ok:
            raise self.refuse(op, limit, value, _closed(0, hi) if zero_ok else _half_open(hi))

    def command(self, op: str, **args: Any) -> None:
        self.emit({"kind": "command", "device": self.device, "op": op, "args": args})


class _Checked:
    """What the three checked devices share: the wrapped device, its limits, the guard."""

    def __init__(self, inner: Any, limits: Any, emit: EventListener) -> None:
        self._inner = inner
        self._limits = limits
        self.name = inner.name
        self._guard = _Guard(inner.name, emit)

    def connect(self) -> None:
        """Connects the wrapped device."""
        self._inner.connect()

    def close(self) -> None:
        """Closes the wrapped device."""
        self._inner.close()


class SafeArm(_Checked, Arm):
    """An :class:`Arm` whose commands are checked against :class:`ArmLimits` first."""

    _inner: Arm
    _limits: ArmLimits

    def move_linear(self, pose: Pose, speed_mm_s: float, accel_mm_s2: float) -> None:
        """Starts a linear move if the goal lies in the workspace and speed/accel are allowed."""
        g, lim, op = self._guard, self._limits, "move_linear"
        values = list(pose) if isinstance(pose, Sequence) else []
        if len(values) != 6:
            raise g.refuse(op, "pose", pose, "[x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg]")
        for axis, value, (lo, hi) in zip("xyz", values[:3], (lim.x_mm, lim.y_mm, lim.z_mm),
                                         strict=True):
            g.within(op, f"limits.arm.workspace_mm.{axis}", value, lo, hi)
        for axis, value in zip(("rx_deg", "ry_deg", "rz_deg"), values[3:], strict=True):
            if not _is_number(value):
                raise g.refuse(op, f"pose.{axis}", value, "a finite number")
        g.positive(op, "limits.arm.max_speed_mm_s", speed_mm_s, lim.max_speed_mm_s)
        g.positive(op, "limits.arm.max_accel_mm_s2", accel_mm_s2, lim.max_accel_mm_s2)
        goal = Pose(*(float(v) for v in values))
        g.command(op, pose=goal.as_list(), speed_mm_s=float(speed_mm_s),
                  accel_mm_s2=float(accel_mm_s2))
        self._inner.move_linear(goal, float(speed_mm_s), float(accel_mm_s2))

    def move_joint(self, q_deg: Sequence[float], speed_deg_s: float,
                   accel_deg_s2: float) -> None:
        """Starts a joint move if every joint goal, the speed and the accel are allowed.

        The workspace box applies to linear moves: a joint goal's TCP depends on the arm's
        kinematics and calibration, which this layer does not model.
        """
        g, lim, op = self._guard, self._limits, "move_joint"
        values = list(q_deg) if isinstance(q_deg, Sequence) else []
        if len(values) != 6:
            raise g.refuse(op, "q_deg", q_deg, "6 joint angles")
        for q in values:
            g.within(op, "limits.arm.joint_deg", q, *lim.joint_deg)
        g.positive(op, "limits.arm.max_joint_speed_deg_s", speed_deg_s,
                   lim.max_joint_speed_deg_s)
        g.positive(op, "limits.arm.max_joint_accel_deg_s2", accel_deg_s2,
                   lim.max_joint_accel_deg_s2)
        q = [float(v) for v in values]
        g.command(op, q_deg=q, speed_deg_s=float(speed_deg_s), accel_deg_s2=float(accel_deg_s2))
        self._inner.move_joint(q, float(speed_deg_s), float(accel_deg_s2))

    def stop(self) -> None:
        """Stops the arm (always allowed)."""
        self._guard.command("stop")
        self._inner.stop()

    def is_moving(self) -> bool:
        """Passes through."""
        return self._inner.is_moving()

    def tcp_pose(self) -> Pose:
        """Passes through."""
        return self._inner.tcp_pose()

    def safety_state(self) -> SafetyState:
        """Passes through."""
        return self._inner.safety_state()


class SafeGripper(_Checked, ParallelGripper):
    """A :class:`ParallelGripper` whose goals are checked against the gripper limits first."""

    _inner: ParallelGripper
    _limits: GripperSafetyLimits

    def move(self, width_mm: float, speed_mm_s: float) -> None:
        """Sends the goal if width and speed are allowed (speed 0 is allowed: hold)."""
        g, lim = self._guard, self._limits
        g.within("move", "limits.gripper.width_mm", width_mm, *lim.width_mm)
        g.positive("move", "limits.gripper.max_speed_mm_s", speed_mm_s, lim.max_speed_mm_s,
                   zero_ok=True)
        g.command("move", width_mm=float(width_mm), speed_mm_s=float(speed_mm_s))
        self._inner.move(float(width_mm), float(speed_mm_s))

    def stop(self) -> None:
        """Stops the gripper (always allowed)."""
        self._guard.command("stop")
        self._inner.stop()

    def home(self) -> None:
        """Homes the gripper (always allowed)."""
        self._guard.command("home")
        self._inner.home()

    def state(self) -> GripperState:
        """Passes through."""
        return self._inner.state()

    def limits(self) -> GripperLimits:
        """The device's own limits (the safety limits are in ``SafetyLimits.gripper``)."""
        return self._inner.limits()


class SafeFingers(_Checked, FingerActuators):
    """A :class:`FingerActuators` whose targets are checked against stroke and angle first."""

    _inner: FingerActuators
    _limits: FingerSafetyLimits

    def set_targets(self, *, left_mm: float | None = None, right_mm: float | None = None,
                    left_deg: float | None = None, right_deg: float | None = None) -> None:
        """Sends the targets if all given ones are allowed; otherwise sends none of them."""
        g, lim, op = self._guard, self._limits, "set_targets"
        targets = {"left_mm": left_mm, "right_mm": right_mm, "left_deg": left_deg,
                   "right_deg": right_deg}
        for axis, value in targets.items():
            if value is None:
                continue
            if axis.endswith("_mm"):
                g.within(op, "limits.fingers.stroke_mm", value, *lim.stroke_mm)
            else:
                g.within(op, "limits.fingers.angle_deg", value, *lim.angle_deg)
        given = {k: float(v) for k, v in targets.items() if v is not None}
        g.command(op, **given)
        self._inner.set_targets(**given)

    def state(self) -> FingerState:
        """Passes through."""
        return self._inner.state()

    def is_moving(self) -> bool:
        """Passes through."""
        return self._inner.is_moving()


def guard_devices(arm: Arm, gripper: ParallelGripper, fingers: FingerActuators,
                  limits: SafetyLimits,
                  emit: Callable[[dict[str, Any]], None]
                  ) -> tuple[SafeArm, SafeGripper, SafeFingers]:
    """Wraps the three commanded devices in the safety layer."""
    return (SafeArm(arm, limits.arm, emit), SafeGripper(gripper, limits.gripper, emit),
            SafeFingers(fingers, limits.fingers, emit))
