"""The one safety layer: every command passes these checks before any driver sees it.

Limits come from the config's ``limits:`` (see configs/default.yaml). A command outside them
is refused with :class:`drivers.base.SafetyLimitError` naming the limit's config key, the
value and the allowed range; it is never clamped and never reaches the device. Every command
that passes emits a ``command`` event, every refusal a ``refused`` event.

Checked: arm TCP goal inside the workspace box, TCP speed and acceleration, joint goals,
joint speed and acceleration; gripper width and speed; finger extension (actuator stroke)
and angle (servo range); the gripper's reading age (``limits.gripper.max_reading_age_s``).

The :class:`SafetyLatch` ends a run at its first safety event: a change of the arm's safety
state (protective stop, emergency stop, violation, fault: watched on every arm call) or any
device fault raised by a device. Once per tick, before the tree ticks, the Robot calls every
device's ``watch()`` (arm safety state, a gripper and a finger reading, the newest frame), so
a fault is found on the tick it appears, whether or not a skill uses that device. From then
on every call on every device, command or reading, raises that fault (a ``refused`` event
names it), except the commands of :meth:`drivers.base.Robot.safe_stop`, which run inside
:meth:`SafetyLatch.safe_stopping` and are recorded with ``"safe_stop": true``.

Every gripper and finger state and every tactile frame it passes to its caller also goes to the
``observe`` listener (:meth:`drivers.base.Robot.note_reading`; None when the read raised), so
that observers see what the run read (:meth:`drivers.base.Robot.observe`) without reading a
device themselves.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Annotated, Any, TypeVar

from pydantic import AfterValidator, WithJsonSchema

from bt_gripper.sections import Field, Interval, Number, Section, Words, shown
from drivers.base import (
    Arm,
    DeviceError,
    EmergencyStopError,
    EventListener,
    FingerActuators,
    FingerState,
    GripperLimits,
    GripperState,
    ParallelGripper,
    Pose,
    ProtectiveStopError,
    ReadingListener,
    SafetyLimitError,
    SafetyState,
    StaleSensorError,
    TactileFrame,
    TactileSensor,
    TactileSensorWrapper,
)

T = TypeVar("T")

Pose6 = tuple[Number, Number, Number, Number, Number, Number]
PoseList = Annotated[Pose6, AfterValidator(lambda values: Pose(*values)),
                     Words("[x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg]")]
"""``[x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg]`` in the config, a :class:`Pose` once read."""


def _pose_or_name(value: Any) -> str | Pose:
    if isinstance(value, str) and value:
        return value
    if isinstance(value, (list, tuple)) and len(value) == 6 and all(_is_number(v) for v in value):
        return Pose(*(float(v) for v in value))
    raise ValueError(f"expected a pose name or [x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg], got "
                     f"{shown(value)}")


PoseRef = Annotated[Any, AfterValidator(_pose_or_name), Words("a pose name or a pose list"),
                    WithJsonSchema({"anyOf": [{"type": "string"},
                                              {"type": "array", "items": {"type": "number"},
                                               "minItems": 6, "maxItems": 6}]})]
"""A named pose (under ``poses:``) or a pose list."""


class Workspace(Section):
    """The box, in mm of the base frame, that the TCP (the fingertips' centre) must stay in."""

    x: Interval = Field(description="[min, max] along the base x axis, mm")
    y: Interval = Field(description="[min, max] along the base y axis, mm")
    z: Interval = Field(description="[min, max] along the base z axis, mm; above the table plane")


class ArmLimits(Section):
    """Workspace box of the TCP (base frame) and motion limits of the arm."""

    workspace_mm: Workspace = Field(description="box the TCP (fingertip centre) must stay in, "
                                    "base frame")
    max_speed_mm_s: Number = Field(gt=0, description="fastest TCP speed of a linear move")
    max_accel_mm_s2: Number = Field(gt=0, description="highest TCP acceleration of a linear move")
    joint_deg: Interval = Field(description="[min, max] of every joint in a joint move")
    max_joint_speed_deg_s: Number = Field(gt=0, description="fastest joint speed of a joint move")
    max_joint_accel_deg_s2: Number = Field(gt=0, description="highest joint acceleration of a "
                                           "joint move")

    @property
    def x_mm(self) -> tuple[float, float]:
        return self.workspace_mm.x

    @property
    def y_mm(self) -> tuple[float, float]:
        return self.workspace_mm.y

    @property
    def z_mm(self) -> tuple[float, float]:
        return self.workspace_mm.z


class GripperSafetyLimits(Section):
    """Allowed opening and finger speed of the parallel gripper."""

    width_mm: Interval = Field(description="[min, max] WSG 32 opening (its stroke is 68 mm)")
    max_speed_mm_s: Number = Field(gt=0, description="fastest WSG finger speed")
    max_reading_age_s: Number = Field(gt=0, description="a gripper reading older than this is a "
                                      "silent gripper: a device fault that ends the run. Ages are "
                                      "measured on the clock the readings are stamped on (the "
                                      "simulated world's time, or the real driver's arrival "
                                      "stamps), so a late tick is an overrun, never a silent "
                                      "gripper")


class FingerSafetyLimits(Section):
    """Allowed extension of the linear actuators and angle of the servos."""

    stroke_mm: Interval = Field(description="[min, max] extension of the L12-R linear actuators "
                                "(30 mm stroke)")
    angle_deg: Interval = Field(description="[min, max] angle of the finger servos in contact work")


class SafetyLimits(Section):
    """All limits of the cell (``limits:``): every command passes them before a driver sees it."""

    arm: ArmLimits
    gripper: GripperSafetyLimits
    fingers: FingerSafetyLimits

    def pose_problems(self, poses: Mapping[str, Pose]) -> list[tuple[str, str]]:
        """``(poses.NAME, why)`` for every named pose outside the workspace."""
        out = []
        box = self.arm.workspace_mm
        for name, pose in poses.items():
            for axis, value, (lo, hi) in (("x", pose.x_mm, box.x), ("y", pose.y_mm, box.y),
                                          ("z", pose.z_mm, box.z)):
                if not lo <= value <= hi:
                    out.append((f"poses.{name}", f"{axis}_mm={value:g} is outside "
                                                 f"limits.arm.workspace_mm.{axis} {_closed(lo, hi)}"))
                    break
        return out


def _closed(lo: float, hi: float) -> str:
    return f"[{lo:g}, {hi:g}]"


def _half_open(hi: float) -> str:
    return f"(0, {hi:g}]"


def _is_number(value: Any) -> bool:
    return (not isinstance(value, bool) and isinstance(value, (int, float))
            and math.isfinite(value))


_STOP_KINDS: dict[SafetyState, tuple[type[DeviceError], str]] = {
    SafetyState.PROTECTIVE_STOP: (ProtectiveStopError, "protective stop"),
    SafetyState.EMERGENCY_STOP: (EmergencyStopError, "emergency stop"),
    SafetyState.FAULT: (EmergencyStopError, "safety fault"),
}


class SafetyLatch:
    """The run's first safety event, latched: afterwards only the safe stop drives a device.

    :meth:`trip` latches a device fault (the first one wins) and emits one ``fault`` event with
    ``"latched": true``; :meth:`check` raises the latched fault for any later device call;
    :meth:`watch` turns an arm safety state other than NORMAL into a latched fault.
    """

    def __init__(self, emit: EventListener) -> None:
        self.emit = emit
        self.fault: DeviceError | None = None
        self.safe_stop_active = False

    def trip(self, exc: DeviceError) -> None:
        """Latches ``exc`` unless a fault is latched already."""
        if self.fault is not None:
            return
        self.fault = exc
        self.emit({"kind": "fault", "device": exc.device, "fault": type(exc).__name__,
                   "detail": exc.message, "latched": True})

    def check(self, device: str, op: str) -> None:
        """Raises the latched fault for a call ``device.op`` (no-op in the safe stop)."""
        fault = self.fault
        if fault is None or self.safe_stop_active:
            return
        self.emit({"kind": "refused", "device": device, "op": op, "limit": "safety_latch",
                   "value": None, "allowed": f"nothing after {fault}"})
        raise _like(fault, f"{device}.{op} refused: the run is stopped by {fault.device}: "
                           f"{fault.message}")

    def watch(self, arm_state: SafetyState, device: str = "arm", detail: str = "") -> None:
        """Latches and raises a fault if ``arm_state`` is not NORMAL."""
        if arm_state is SafetyState.NORMAL:
            return
        cls, what = _STOP_KINDS.get(arm_state, (EmergencyStopError, arm_state.value))
        exc = cls(device, f"{what}{': ' + detail if detail else ''}")
        self.trip(exc)
        if not self.safe_stop_active:
            raise exc

    def call(self, device: str, op: str, fn: Callable[[], T]) -> T:
        """Runs one device call behind the latch; a device fault it raises is latched."""
        self.check(device, op)
        try:
            return fn()
        except DeviceError as exc:
            self.trip(exc)
            raise

    @contextmanager
    def safe_stopping(self) -> Iterator[None]:
        """Lets the safe stop's commands through (they are recorded as ``safe_stop``)."""
        previous, self.safe_stop_active = self.safe_stop_active, True
        try:
            yield
        finally:
            self.safe_stop_active = previous


def _like(fault: DeviceError, message: str) -> DeviceError:
    """A fault of the same type as ``fault`` (same device) with another message."""
    cls = type(fault)
    if cls.__init__ is DeviceError.__init__:
        return cls(fault.device, message)
    return DeviceError(fault.device, message)


class _Guard:
    """Checks values for one device and reports commands and refusals."""

    def __init__(self, device: str, emit: EventListener, latch: SafetyLatch) -> None:
        self.device = device
        self.emit = emit
        self.latch = latch

    def refuse(self, op: str, limit: str, value: Any, allowed: str) -> SafetyLimitError:
        self.emit({"kind": "refused", "device": self.device, "op": op, "limit": limit,
                   "value": value, "allowed": allowed})
        # Not latched: the command never reached the device (the run ends on it all the same).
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
        event: dict[str, Any] = {"kind": "command", "device": self.device, "op": op,
                                 "args": args}
        if self.latch.safe_stop_active:
            event["safe_stop"] = True
        self.emit(event)


def _not_observed(device: str, reading: Any) -> None:
    """The ``observe`` listener of a device nobody observes."""


def _observing(device: str, observe: ReadingListener, read: Callable[[], T]) -> T:
    """``read()``, its result (or None, if it raised) passed to ``observe`` first."""
    try:
        reading = read()
    except BaseException:
        observe(device, None)
        raise
    observe(device, reading)
    return reading


class _Checked:
    """What the checked devices share: the wrapped device, its limits, the guard, the latch,
    and where its readings are observed."""

    def __init__(self, inner: Any, limits: Any, emit: EventListener,
                 latch: SafetyLatch | None = None, *,
                 observe: ReadingListener = _not_observed) -> None:
        self._inner = inner
        self._limits = limits
        self.name = inner.name
        self._latch = latch or SafetyLatch(emit)
        self._guard = _Guard(inner.name, emit, self._latch)
        self._observe = observe

    def _call(self, op: str, fn: Callable[[], T]) -> T:
        return self._latch.call(self.name, op, fn)

    def connect(self) -> None:
        """Connects the wrapped device."""
        self._call("connect", self._inner.connect)

    def close(self) -> None:
        """Closes the wrapped device (always allowed)."""
        self._inner.close()


class SafeArm(_Checked, Arm):
    """An :class:`Arm` whose commands are checked against :class:`ArmLimits` first.

    Every call also reads the arm's safety state: a protective or emergency stop latches.
    """

    _inner: Arm
    _limits: ArmLimits

    def _watch(self) -> None:
        if self._latch.fault is None:
            self._latch.watch(self._call("safety_state", self._inner.safety_state), self.name,
                              self._stop_detail())

    def _stop_detail(self) -> str:
        return str(getattr(self._inner, "stop_detail", lambda: "")() or "")

    def watch(self) -> None:
        """Raises (and latches) if the arm is not in its normal safety state, or if a fault is
        latched already; called once per tick by :meth:`drivers.base.Robot.step`."""
        self._latch.check(self.name, "watch")
        self._watch()

    def move_linear(self, pose: Pose, speed_mm_s: float, accel_mm_s2: float) -> None:
        """Starts a linear move if the goal lies in the workspace and speed/accel are allowed."""
        g, lim, op = self._guard, self._limits, "move_linear"
        self._latch.check(self.name, op)
        self._watch()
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
        self._call(op, lambda: self._inner.move_linear(goal, float(speed_mm_s),
                                                       float(accel_mm_s2)))

    def move_joint(self, q_deg: Sequence[float], speed_deg_s: float,
                   accel_deg_s2: float) -> None:
        """Starts a joint move if every joint goal, the speed and the accel are allowed.

        The workspace box applies to linear moves: a joint goal's TCP depends on the arm's
        kinematics and calibration, which this layer does not model.
        """
        g, lim, op = self._guard, self._limits, "move_joint"
        self._latch.check(self.name, op)
        self._watch()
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
        self._call(op, lambda: self._inner.move_joint(q, float(speed_deg_s),
                                                      float(accel_deg_s2)))

    def stop(self) -> None:
        """Stops the arm (allowed whatever the limits; after a latched fault only in the safe
        stop)."""
        self._latch.check(self.name, "stop")
        self._guard.command("stop")
        self._call("stop", self._inner.stop)

    def is_moving(self) -> bool:
        """Passes through (after checking the safety state)."""
        moving = self._call("is_moving", self._inner.is_moving)
        self._watch()
        return moving

    def tcp_pose(self) -> Pose:
        """Passes through (after checking the safety state)."""
        pose = self._call("tcp_pose", self._inner.tcp_pose)
        self._watch()
        return pose

    def safety_state(self) -> SafetyState:
        """Passes through (a stop reported here is not latched: :meth:`watch` does that)."""
        return self._call("safety_state", self._inner.safety_state)


class SafeGripper(_Checked, ParallelGripper):
    """A :class:`ParallelGripper` whose goals are checked against the gripper limits first,
    and whose readings must be fresh (``limits.gripper.max_reading_age_s``)."""

    _inner: ParallelGripper
    _limits: GripperSafetyLimits

    def __init__(self, inner: Any, limits: Any, emit: EventListener,
                 latch: SafetyLatch | None = None, *,
                 now: Callable[[], float] | None = None,
                 observe: ReadingListener = _not_observed) -> None:
        super().__init__(inner, limits, emit, latch, observe=observe)
        self._now = now

    def move(self, width_mm: float, speed_mm_s: float) -> None:
        """Sends the goal if width and speed are allowed (speed 0 is allowed: hold)."""
        g, lim = self._guard, self._limits
        self._latch.check(self.name, "move")
        g.within("move", "limits.gripper.width_mm", width_mm, *lim.width_mm)
        g.positive("move", "limits.gripper.max_speed_mm_s", speed_mm_s, lim.max_speed_mm_s,
                   zero_ok=True)
        g.command("move", width_mm=float(width_mm), speed_mm_s=float(speed_mm_s))
        self._call("move", lambda: self._inner.move(float(width_mm), float(speed_mm_s)))

    def stop(self) -> None:
        """Stops the gripper (allowed whatever the limits)."""
        self._latch.check(self.name, "stop")
        self._guard.command("stop")
        self._call("stop", self._inner.stop)

    def home(self) -> None:
        """Homes the gripper (allowed whatever the limits)."""
        self._latch.check(self.name, "home")
        self._guard.command("home")
        self._call("home", self._inner.home)

    def state(self) -> GripperState:
        """The device's reading; raises StaleSensorError if it is older than allowed."""
        return _observing(self.name, self._observe, self._fresh_state)

    def _fresh_state(self) -> GripperState:
        state = self._call("state", self._inner.state)
        if self._now is not None:
            age_s = self._now() - state.timestamp_s
            limit_s = self._limits.max_reading_age_s
            if age_s > limit_s:
                exc = StaleSensorError(self.name, f"newest reading is {age_s:.3f} s old "
                                                  f"(limits.gripper.max_reading_age_s "
                                                  f"{limit_s:g} s)")
                self._latch.trip(exc)
                raise exc
        return state

    def limits(self) -> GripperLimits:
        """The device's own limits (the safety limits are in ``SafetyLimits.gripper``)."""
        return self._call("limits", self._inner.limits)

    def watch(self) -> None:
        """Reads the gripper once (a silent, lost or implausible gripper raises here)."""
        self.state()


class SafeFingers(_Checked, FingerActuators):
    """A :class:`FingerActuators` whose targets are checked against stroke and angle first."""

    _inner: FingerActuators
    _limits: FingerSafetyLimits

    def set_targets(self, *, left_mm: float | None = None, right_mm: float | None = None,
                    left_deg: float | None = None, right_deg: float | None = None) -> None:
        """Sends the targets if all given ones are allowed; otherwise sends none of them."""
        g, lim, op = self._guard, self._limits, "set_targets"
        self._latch.check(self.name, op)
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
        self._call(op, lambda: self._inner.set_targets(**given))

    def state(self) -> FingerState:
        """Passes through."""
        return _observing(self.name, self._observe, lambda: self._call("state", self._inner.state))

    def is_moving(self) -> bool:
        """Passes through."""
        return self._call("is_moving", self._inner.is_moving)

    def watch(self) -> None:
        """Reads the fingers once (a controller that stopped answering raises here)."""
        self.state()


class SafeTactile(TactileSensorWrapper):
    """A :class:`TactileSensor` behind the latch (frames are checked by the backend's
    :mod:`drivers.frame_health` guard; a fault it raises is latched here)."""

    def __init__(self, inner: TactileSensor, latch: SafetyLatch, *,
                 observe: ReadingListener = _not_observed) -> None:
        super().__init__(inner)
        self._latch = latch
        self._observe = observe

    def connect(self) -> None:
        """Connects the wrapped sensor."""
        self._latch.call(self.name, "connect", self._inner.connect)

    def latest(self) -> TactileFrame:
        """Passes through behind the latch."""
        return _observing(self.name, self._observe,
                          lambda: self._latch.call(self.name, "latest", self._inner.latest))

    def watch(self) -> None:
        """Lets the frame-health checks see the stream even while no skill uses the camera (a
        frozen or black camera raises here): the guard's own ``watch()``, else a read."""
        watch = getattr(self._inner, "watch", None)
        self._latch.call(self.name, "watch", watch if watch is not None else self._inner.latest)


def guard_devices(arm: Arm, gripper: ParallelGripper, fingers: FingerActuators,
                  limits: SafetyLimits,
                  emit: Callable[[dict[str, Any]], None], *,
                  latch: SafetyLatch | None = None, now: Callable[[], float] | None = None,
                  observe: ReadingListener = _not_observed,
                  ) -> tuple[SafeArm, SafeGripper, SafeFingers]:
    """Wraps the three commanded devices in the safety layer, behind one latch; their readings go
    to ``observe``."""
    latch = latch or SafetyLatch(emit)
    return (SafeArm(arm, limits.arm, emit, latch),
            SafeGripper(gripper, limits.gripper, emit, latch, now=now, observe=observe),
            SafeFingers(fingers, limits.fingers, emit, latch, observe=observe))
