"""One abstract class per device family: what every backend implements and every skill codes against.

Motion commands are non-blocking: they start a motion (or replace the goal) and return; progress
is polled with ``is_moving()`` / ``state()``. Faults surface as :class:`DeviceError` subclasses.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

from .values import FingerState, GripperLimits, GripperState, Pose, SafetyState, TactileFrame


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


class TactileSensorWrapper(TactileSensor):
    """A tactile sensor that wraps another and passes through what it does not change.

    The frame size, scale, rate and ``close()`` are the wrapped sensor's; any other attribute
    (``describe()``, the sim sensor's renderer and counters, which tools and tests reach) is
    looked up on it too. Subclasses define ``connect()`` and ``latest()``.
    """

    def __init__(self, inner: TactileSensor) -> None:
        self._inner = inner
        self.name = inner.name

    def close(self) -> None:
        """Closes the wrapped sensor (always allowed)."""
        self._inner.close()

    @property
    def resolution(self) -> tuple[int, int]:
        """The wrapped sensor's frame size."""
        return self._inner.resolution

    @property
    def mm_per_px(self) -> float:
        """The wrapped sensor's scale."""
        return self._inner.mm_per_px

    @property
    def fps(self) -> float:
        """The wrapped sensor's frame rate."""
        return self._inner.fps

    def __getattr__(self, name: str) -> object:
        if name.startswith("_"):  # private state of the wrapper itself, never the sensor's
            raise AttributeError(name)
        return getattr(self._inner, name)
