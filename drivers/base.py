"""Device layer API: the interfaces every backend implements and every skill codes against.

One abstract class per device family (:class:`Arm`, :class:`ParallelGripper`,
:class:`FingerActuators`, :class:`TactileSensor`), the value types they exchange, the
typed device exceptions, and the :class:`Robot` bundle that a backend factory returns.

Conventions:

- Units are in the names (``width_mm``, ``speed_mm_s``, ``angle_deg``, ``timestamp_s``).
- Every timestamp is tree time in seconds from the runner's clock (``now()``), never wall time.
- Motion commands are non-blocking: they start a motion (or replace the goal) and return.
  Progress is polled with ``is_moving()`` / ``state()``.
- Device faults surface as :class:`DeviceError` subclasses carrying the device name, both on
  the real cell and in the simulated one (fault injection raises the same types).
"""

from __future__ import annotations

import enum
import logging
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from bt_gripper.fields import DeviceError

log = logging.getLogger(__name__)

EventListener = Callable[[dict[str, Any]], None]
"""Receives device events: ``command``, ``refused`` and ``fault`` dicts (see :class:`Robot`)."""


# --------------------------------------------------------------------------- exceptions


class DeviceDisconnectedError(DeviceError):
    """The link to the device is gone (TCP reset, serial port vanished, camera unplugged)."""


class DeviceTimeoutError(DeviceError):
    """The device did not answer within its deadline."""


class ProtectiveStopError(DeviceError):
    """The arm is in a protective stop; it must be unlocked before it moves again."""


class EmergencyStopError(DeviceError):
    """An emergency stop is active."""


class StaleSensorError(DeviceError):
    """The sensor's newest sample is older than its allowed age (stalled stream)."""


class SafetyLimitError(DeviceError):
    """A command was refused by the safety layer; it never reached the device.

    Attributes:
        limit: dotted config key of the limit, e.g. ``"limits.gripper.width_mm"``.
        value: the offending value as commanded.
        allowed: the allowed range as text, e.g. ``"[0, 68]"``.
    """

    def __init__(self, device: str, limit: str, value: Any, allowed: str,
                 message: str | None = None) -> None:
        self.limit = limit
        self.value = value
        self.allowed = allowed
        text = message or f"{limit}: {value!r} is outside {allowed}"
        super().__init__(device, text)


class DeviceConfigError(ValueError):
    """A device configuration value is missing or wrong.

    Args:
        key: dotted path from the config root, e.g. ``"limits.gripper.max_speed_mm_s"``.
        message: what is wrong, with the value, e.g. ``"expected a number > 0, got -3"``.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}")


# --------------------------------------------------------------------------- value types


class Pose(NamedTuple):
    """A TCP pose in the arm's base frame; the TCP is at the centre between the fingertips.

    The orientation ``(rx_deg, ry_deg, rz_deg)`` is a rotation vector (axis times angle, as
    UR's ``getActualTCPPose`` reports it) with its components given in degrees instead of
    radians, so a gripper pointing straight down is ``rx_deg=180, ry_deg=0, rz_deg=0``.
    """

    x_mm: float
    y_mm: float
    z_mm: float
    rx_deg: float
    ry_deg: float
    rz_deg: float

    def as_list(self) -> list[float]:
        """Returns ``[x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg]`` as plain floats."""
        return [float(v) for v in self]

    @classmethod
    def from_sequence(cls, values: Sequence[float], *, key: str = "pose") -> Pose:
        """Builds a pose from six numbers; raises DeviceConfigError (at ``key``) otherwise."""
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence):
            raise DeviceConfigError(key, f"expected a list of 6 numbers, got {values!r}")
        if len(values) != 6:
            raise DeviceConfigError(key, f"expected 6 numbers [x_mm, y_mm, z_mm, rx_deg, ry_deg, "
                                         f"rz_deg], got {len(values)}")
        out: list[float] = []
        for i, v in enumerate(values):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise DeviceConfigError(f"{key}[{i}]", f"expected a finite number, got {v!r}")
            out.append(float(v))
        return cls(*out)


class SafetyState(enum.Enum):
    """The arm controller's safety state."""

    NORMAL = "normal"
    PROTECTIVE_STOP = "protective_stop"
    EMERGENCY_STOP = "emergency_stop"


class GraspState(enum.IntEnum):
    """WSG grasping state; the values are the gripper's own codes (command 0x41)."""

    IDLE = 0
    GRASPING = 1
    NO_PART_FOUND = 2
    PART_LOST = 3
    HOLDING = 4
    RELEASING = 5
    POSITIONING = 6
    ERROR = 7


@dataclass(frozen=True)
class GripperState:
    """One reading of the parallel gripper.

    ``width_mm`` is the opening between the fingers, ``speed_mm_s`` is signed (positive opens),
    ``force_n`` the grasping force, ``timestamp_s`` the tree time of the reading.
    """

    width_mm: float
    speed_mm_s: float
    force_n: float
    grasp_state: GraspState
    timestamp_s: float


@dataclass(frozen=True)
class GripperLimits:
    """What the gripper can do (the safety layer's limits may be tighter)."""

    min_width_mm: float
    max_width_mm: float
    max_speed_mm_s: float
    min_speed_mm_s: float = 0.0
    max_accel_mm_s2: float = 5000.0
    max_force_n: float = 80.0


@dataclass(frozen=True)
class FingerReading:
    """One finger: linear extension (L12-R, 0-30 mm) and rotation (RDS3235, +-45 deg).

    ``measured`` is True only if ``extension_mm`` and ``angle_deg`` come from position
    sensors; the L12-R has no feedback and the servo is open loop, so on this gripper both
    are estimates from the commanded targets and the parts' speeds (``measured=False``).
    """

    extension_mm: float
    angle_deg: float
    target_extension_mm: float
    target_angle_deg: float
    measured: bool


@dataclass(frozen=True)
class FingerState:
    """Both fingers at tree time ``timestamp_s``."""

    left: FingerReading
    right: FingerReading
    timestamp_s: float

    @property
    def left_mm(self) -> float:
        """Left finger extension in mm."""
        return self.left.extension_mm

    @property
    def right_mm(self) -> float:
        """Right finger extension in mm."""
        return self.right.extension_mm

    @property
    def left_deg(self) -> float:
        """Left finger rotation in degrees."""
        return self.left.angle_deg

    @property
    def right_deg(self) -> float:
        """Right finger rotation in degrees."""
        return self.right.angle_deg


@dataclass(frozen=True, eq=False)
class TactileFrame:
    """One tactile image: ``image`` is (240, 320, 3) uint8 BGR; ``frame_number`` counts from 0.

    ``timestamp_s`` is the tree time at which the sensor produced the frame (not when it was
    read). Consumers must treat ``image`` as read-only.
    """

    image: np.ndarray
    timestamp_s: float
    frame_number: int


# --------------------------------------------------------------------------- interfaces


class Device(ABC):
    """Lifecycle shared by every device: constructed without I/O, then ``connect()``/``close()``."""

    name: str = "device"

    @abstractmethod
    def connect(self) -> None:
        """Opens the link; raises DeviceError (e.g. DeviceDisconnectedError) if it cannot."""

    @abstractmethod
    def close(self) -> None:
        """Closes the link; safe to call twice."""


class Arm(Device):
    """A 6-axis arm with Cartesian (TCP) and joint moves (UR5e)."""

    name = "arm"

    @abstractmethod
    def move_linear(self, pose: Pose, speed_mm_s: float, accel_mm_s2: float) -> None:
        """Starts a straight-line TCP move to ``pose``; replaces any running move; returns at once.

        Raises ProtectiveStopError / EmergencyStopError if the arm is stopped.
        """

    @abstractmethod
    def move_joint(self, q_deg: Sequence[float], speed_deg_s: float,
                   accel_deg_s2: float) -> None:
        """Starts a joint-space move to six joint angles in degrees; returns at once."""

    @abstractmethod
    def stop(self) -> None:
        """Decelerates and ends the current motion."""

    @abstractmethod
    def is_moving(self) -> bool:
        """True while a commanded motion has not finished."""

    @abstractmethod
    def tcp_pose(self) -> Pose:
        """The current TCP pose (base frame)."""

    @abstractmethod
    def safety_state(self) -> SafetyState:
        """The controller's safety state (normal, protective stop, emergency stop)."""


class ParallelGripper(Device):
    """A parallel-jaw gripper driven by position goals (WSG 32 in script mode)."""

    name = "gripper"

    @abstractmethod
    def move(self, width_mm: float, speed_mm_s: float) -> None:
        """Sets a new width goal at up to ``speed_mm_s``; returns at once.

        May be called at 20-60 Hz; the gripper applies the latest goal at its command rate.
        """

    @abstractmethod
    def stop(self) -> None:
        """Stops the fingers where they are."""

    @abstractmethod
    def home(self) -> None:
        """Starts a homing (reference) run; returns at once."""

    @abstractmethod
    def state(self) -> GripperState:
        """The latest width, speed, force and grasp state with their timestamp."""

    @abstractmethod
    def limits(self) -> GripperLimits:
        """The gripper's own range of width, speed, acceleration and force."""


class FingerActuators(Device):
    """Two fingers, each with a linear actuator (extension) and a servo (rotation)."""

    name = "fingers"

    @abstractmethod
    def set_targets(self, *, left_mm: float | None = None, right_mm: float | None = None,
                    left_deg: float | None = None, right_deg: float | None = None) -> None:
        """Sets new targets (None keeps a target unchanged); returns at once."""

    @abstractmethod
    def state(self) -> FingerState:
        """Extensions and angles (estimated unless ``measured``) with the commanded targets."""

    @abstractmethod
    def is_moving(self) -> bool:
        """True while any actuator has not reached its target (estimated on the L12-R)."""


class TactileSensor(Device):
    """A camera-based tactile sensor (GelSight Mini on the left fingertip)."""

    name = "tactile"

    @abstractmethod
    def latest(self) -> TactileFrame:
        """The newest frame.

        Calling it twice within one sensor period returns the same frame (same
        ``frame_number``). Raises StaleSensorError if the newest frame is older than the
        sensor's allowed age, DeviceDisconnectedError if the camera is gone.
        """

    @property
    @abstractmethod
    def resolution(self) -> tuple[int, int]:
        """``(width_px, height_px)`` of the delivered frames, e.g. ``(320, 240)``."""

    @property
    @abstractmethod
    def mm_per_px(self) -> float:
        """Size of one pixel on the gel in mm (0.0634 for the GelSight Mini at 320x240)."""

    @property
    @abstractmethod
    def fps(self) -> float:
        """Nominal frame rate in frames per second."""


# --------------------------------------------------------------------------- bundle


@dataclass
class Devices:
    """What a backend's ``build_devices(config, *, now)`` returns: raw (unchecked) devices.

    ``step`` advances the simulated world (None on hardware). ``subscribe`` lets the
    :class:`Robot` receive the backend's own events (faults); None if it has none.
    ``sim_world`` is the simulated world for tests and dry-run tools (None on hardware);
    skills never touch it.
    """

    arm: Arm
    gripper: ParallelGripper
    fingers: FingerActuators
    tactile: TactileSensor
    step: Callable[[float], None] | None = None
    subscribe: Callable[[EventListener], None] | None = None
    sim_world: Any | None = None


class Robot:
    """The bundle a skill sees: ``arm``, ``gripper``, ``fingers``, ``tactile``.

    Built by :func:`drivers.make_robot`, which wraps each device in the safety layer. Events
    go to the listeners added with :meth:`add_listener`:

    - ``{"kind": "command", "device", "op", "args": {...}}``: a command passed the limits;
    - ``{"kind": "refused", "device", "op", "limit", "value", "allowed"}``: it did not;
    - ``{"kind": "fault", "device", "fault", "detail"}``: a device fault (real or injected).
    """

    def __init__(self, arm: Arm, gripper: ParallelGripper, fingers: FingerActuators,
                 tactile: TactileSensor, *, step: Callable[[float], None] | None = None,
                 sim_world: Any | None = None) -> None:
        self.arm = arm
        self.gripper = gripper
        self.fingers = fingers
        self.tactile = tactile
        self.sim_world = sim_world
        self._step = step
        self._listeners: list[EventListener] = []
        self._connected: list[Device] = []

    @property
    def devices(self) -> tuple[Device, ...]:
        """The four devices in connect order."""
        return (self.arm, self.gripper, self.fingers, self.tactile)

    def add_listener(self, fn: EventListener) -> None:
        """Adds a receiver of device events (called synchronously, in order of adding)."""
        self._listeners.append(fn)

    def remove_listener(self, fn: EventListener) -> None:
        """Removes a listener added before; unknown listeners are ignored."""
        if fn in self._listeners:
            self._listeners.remove(fn)

    def emit(self, event: dict[str, Any]) -> None:
        """Delivers ``event`` to every listener; a failing listener is logged, not raised."""
        for fn in list(self._listeners):
            try:
                fn(event)
            except Exception:
                log.exception("device event listener %r failed on %r", fn, event.get("kind"))

    def connect(self) -> None:
        """Connects every device; if one fails, closes those already open and re-raises."""
        for device in self.devices:
            if device in self._connected:
                continue
            try:
                device.connect()
            except Exception:
                self.close()
                raise
            self._connected.append(device)

    def close(self) -> None:
        """Closes every device (last connected first); raises the first error after trying all."""
        first: BaseException | None = None
        for device in reversed(self.devices):
            try:
                device.close()
            except Exception as exc:
                log.warning("closing %s failed: %s", device.name, exc)
                first = first or exc
        self._connected.clear()
        if first is not None:
            raise first

    def safe_stop(self) -> None:
        """Stops every motion (arm, gripper, fingers hold where they are); never raises."""
        for device, stop in ((self.arm, self.arm.stop), (self.gripper, self.gripper.stop)):
            try:
                stop()
            except Exception as exc:
                log.warning("safe_stop: %s.stop() failed: %s", device.name, exc)
        try:
            state = self.fingers.state()
            self.fingers.set_targets(left_mm=state.left_mm, right_mm=state.right_mm,
                                     left_deg=state.left_deg, right_deg=state.right_deg)
        except Exception as exc:
            log.warning("safe_stop: holding the fingers failed: %s", exc)

    def step(self, dt_s: float) -> None:
        """Advances the simulated world by ``dt_s`` seconds; a no-op on the real backend."""
        if self._step is not None:
            self._step(dt_s)


# --------------------------------------------------------------------------- config reading

_MISSING: Any = object()


class ConfigReader:
    """Reads one mapping of the config, raising DeviceConfigError with dotted key paths.

    ``ConfigReader(config["limits"], "limits").child("gripper").number("max_speed_mm_s", gt=0)``
    returns the number or raises ``DeviceConfigError("limits.gripper.max_speed_mm_s", ...)``.
    Call :meth:`finish` to reject keys that no reader asked for (typos).
    """

    def __init__(self, mapping: Any, path: str) -> None:
        if not isinstance(mapping, Mapping):
            raise DeviceConfigError(path or "<root>",
                                    f"expected a mapping, got {type(mapping).__name__} "
                                    f"{mapping!r}")
        self.mapping = mapping
        self.path = path
        self._seen: set[str] = set()

    def key(self, name: str) -> str:
        """The dotted path of ``name`` below this mapping."""
        return f"{self.path}.{name}" if self.path else name

    def has(self, name: str) -> bool:
        """True if ``name`` is present (and marks it as read)."""
        self._seen.add(name)
        return name in self.mapping

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        """The value at ``name`` as given; raises if missing and no default is given."""
        self._seen.add(name)
        if name not in self.mapping:
            if default is _MISSING:
                raise DeviceConfigError(self.key(name), "missing required key")
            return default
        return self.mapping[name]

    def child(self, name: str, *, optional: bool = False) -> ConfigReader:
        """A reader for the sub-mapping ``name`` (an empty one if ``optional`` and missing)."""
        value = self.raw(name, {} if optional else _MISSING)
        if value is None and optional:
            value = {}
        return ConfigReader(value, self.key(name))

    def number(self, name: str, default: Any = _MISSING, *, gt: float | None = None,
               ge: float | None = None, le: float | None = None,
               integer: bool = False) -> float:
        """A finite number (an int if ``integer``) within the given bounds."""
        return check_number(self.raw(name, default), self.key(name), gt=gt, ge=ge, le=le,
                            integer=integer)

    def integer(self, name: str, default: Any = _MISSING, *, ge: int | None = None,
                le: int | None = None) -> int:
        """An integer within the given bounds."""
        return int(self.number(name, default, ge=ge, le=le, integer=True))

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        """``true`` or ``false``."""
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise DeviceConfigError(self.key(name), f"expected true or false, got {value!r}")
        return value

    def numbers(self, name: str, length: int, default: Any = _MISSING, *,
                gt: float | None = None, ge: float | None = None) -> tuple[float, ...]:
        """A list of exactly ``length`` finite numbers."""
        value = self.raw(name, default)
        key = self.key(name)
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) \
                or len(value) != length:
            raise DeviceConfigError(key, f"expected a list of {length} numbers, got {value!r}")
        return tuple(check_number(v, f"{key}[{i}]", gt=gt, ge=ge) for i, v in enumerate(value))

    def interval(self, name: str, default: Any = _MISSING) -> tuple[float, float]:
        """``[low, high]`` with ``low <= high``."""
        low, high = self.numbers(name, 2, default)
        if low > high:
            raise DeviceConfigError(self.key(name), f"expected [low, high] with low <= high, "
                                                    f"got [{low:g}, {high:g}]")
        return low, high

    def pose(self, name: str, default: Any = _MISSING) -> Pose:
        """A pose list ``[x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg]``."""
        return Pose.from_sequence(self.raw(name, default), key=self.key(name))

    def choice(self, name: str, options: Sequence[str], default: Any = _MISSING) -> str:
        """One of ``options``."""
        value = self.raw(name, default)
        if value not in options:
            raise DeviceConfigError(self.key(name), f"expected one of {', '.join(options)}, "
                                                    f"got {value!r}")
        return str(value)

    def finish(self) -> None:
        """Raises DeviceConfigError for the first key that no reader method asked for."""
        for name in self.mapping:
            if name not in self._seen:
                known = ", ".join(sorted(self._seen)) or "none"
                raise DeviceConfigError(self.key(str(name)),
                                        f"unknown key (known keys here: {known})")


def check_number(value: Any, key: str, *, gt: float | None = None, ge: float | None = None,
                 le: float | None = None, integer: bool = False) -> float:
    """Returns ``value`` as a number if it is finite and within the bounds, else raises."""
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or (integer and not float(value).is_integer()):
        raise DeviceConfigError(key, f"expected {kind}, got {value!r}")
    if not math.isfinite(value):
        raise DeviceConfigError(key, f"expected a finite number, got {value!r}")
    for ok, text in ((gt is None or value > gt, f"> {gt:g}" if gt is not None else ""),
                     (ge is None or value >= ge, f">= {ge:g}" if ge is not None else ""),
                     (le is None or value <= le, f"<= {le:g}" if le is not None else "")):
        if not ok:
            raise DeviceConfigError(key, f"expected {kind} {text}, got {value!r}")
    return int(value) if integer else float(value)


def named_poses(config: Any) -> dict[str, Pose]:
    """The named poses under ``poses:`` of the whole config, validated (key ``poses.NAME``)."""
    root = ConfigReader(config, "")
    if not root.has("poses"):
        return {}
    reader = root.child("poses")
    return {str(name): reader.pose(str(name)) for name in reader.mapping}
