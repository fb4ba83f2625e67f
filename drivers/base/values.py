"""The values devices exchange: poses, safety and grasp states, readings, tactile frames.

Units are in the names; every timestamp is tree time in seconds from the runner's clock.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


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


class SafetyState(enum.Enum):
    """The arm controller's safety state."""

    NORMAL = "normal"
    PROTECTIVE_STOP = "protective_stop"
    EMERGENCY_STOP = "emergency_stop"
    FAULT = "fault"
    """A safety violation or fault, or the robot no longer running (power off, idle ...)."""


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
