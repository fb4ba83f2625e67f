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

from bt_gripper.fields import ConfigFieldError

from .errors import (
    DeviceDisconnectedError,
    DeviceError,
    DeviceTimeoutError,
    EmergencyStopError,
    ImplausibleReadingError,
    ProtectiveStopError,
    SafetyLimitError,
    StaleSensorError,
)
from .faults import FaultReporter
from .interfaces import Arm, Device, FingerActuators, ParallelGripper, TactileSensor, TactileSensorWrapper
from .robot import Devices, EventListener, Observation, ReadingListener, Robot
from .values import (
    FingerReading,
    FingerState,
    GraspState,
    GripperLimits,
    GripperState,
    Pose,
    SafetyState,
    TactileFrame,
)

__all__ = [
    "Arm",
    "ConfigFieldError",
    "Device",
    "DeviceDisconnectedError",
    "DeviceError",
    "DeviceTimeoutError",
    "Devices",
    "EmergencyStopError",
    "EventListener",
    "FaultReporter",
    "FingerActuators",
    "FingerReading",
    "FingerState",
    "GraspState",
    "GripperLimits",
    "GripperState",
    "ImplausibleReadingError",
    "Observation",
    "ParallelGripper",
    "Pose",
    "ProtectiveStopError",
    "ReadingListener",
    "Robot",
    "SafetyLimitError",
    "SafetyState",
    "StaleSensorError",
    "TactileFrame",
    "TactileSensor",
    "TactileSensorWrapper",
]
