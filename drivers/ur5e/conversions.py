"""Poses and joints between our units (mm, degrees) and ur_rtde's (m, radians, rotation vectors).

Our :class:`drivers.base.Pose` carries UR's own orientation representation, a rotation vector,
with components in degrees; the conversion is therefore a pure scaling in both directions and
round-trips exactly, also near 180 deg where the same orientation has two vectors (``r`` and
``-r`` at exactly pi) and UR may report either. Compare orientations with
:func:`orientation_error_deg`, never component by component.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from scipy.spatial.transform import Rotation

from drivers.base import Pose


def pose_to_rtde(pose: Pose) -> list[float]:
    """``[x, y, z]`` in m and the rotation vector in rad, as ur_rtde's moveL takes them."""
    return [pose.x_mm / 1000.0, pose.y_mm / 1000.0, pose.z_mm / 1000.0,
            math.radians(pose.rx_deg), math.radians(pose.ry_deg), math.radians(pose.rz_deg)]


def pose_from_rtde(values: Sequence[float]) -> Pose:
    """Our pose from ur_rtde's ``getActualTCPPose()`` (m, rotation vector in rad)."""
    if len(values) != 6:
        raise ValueError(f"expected 6 values from ur_rtde, got {len(values)}")
    x, y, z, rx, ry, rz = (float(v) for v in values)
    if not all(math.isfinite(v) for v in (x, y, z, rx, ry, rz)):
        raise ValueError(f"non-finite pose from ur_rtde: {list(values)}")
    return Pose(x * 1000.0, y * 1000.0, z * 1000.0,
                math.degrees(rx), math.degrees(ry), math.degrees(rz))


def joints_to_rtde(q_deg: Sequence[float]) -> list[float]:
    """Six joint angles from degrees to radians."""
    if len(q_deg) != 6:
        raise ValueError(f"expected 6 joint angles, got {len(q_deg)}")
    return [math.radians(float(q)) for q in q_deg]


def joints_from_rtde(q_rad: Sequence[float]) -> list[float]:
    """Six joint angles from radians to degrees."""
    if len(q_rad) != 6:
        raise ValueError(f"expected 6 joint angles from ur_rtde, got {len(q_rad)}")
    return [math.degrees(float(q)) for q in q_rad]


def orientation_error_deg(a: Pose, b: Pose) -> float:
    """Angle of the rotation between the orientations of ``a`` and ``b`` (0..180 deg)."""
    ra = Rotation.from_rotvec([a.rx_deg, a.ry_deg, a.rz_deg], degrees=True)
    rb = Rotation.from_rotvec([b.rx_deg, b.ry_deg, b.rz_deg], degrees=True)
    return float(math.degrees((ra.inv() * rb).magnitude()))


def position_error_mm(a: Pose, b: Pose) -> float:
    """Euclidean distance between the positions of ``a`` and ``b``."""
    return math.dist((a.x_mm, a.y_mm, a.z_mm), (b.x_mm, b.y_mm, b.z_mm))
