"""UR5e forward kinematics (nominal DH parameters) for the simulated arm's joint moves."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from drivers.base import Pose

# Nominal UR5e Denavit-Hartenberg parameters (Universal Robots' published values), in mm/rad.
_D = (162.5, 0.0, 0.0, 133.3, 99.7, 99.6)
_A = (0.0, -425.0, -392.2, 0.0, 0.0, 0.0)
_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)


def ur5e_tcp_pose(q_deg: Sequence[float], tool_length_mm: float = 0.0) -> Pose:
    """TCP pose in the base frame for joint angles ``q_deg``; the TCP lies ``tool_length_mm``
    along the flange's z axis."""
    if len(q_deg) != 6:
        raise ValueError(f"expected 6 joint angles, got {len(q_deg)}")
    t = np.eye(4)
    for q, d, a, alpha in zip(q_deg, _D, _A, _ALPHA, strict=True):
        th = math.radians(q)
        ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(alpha), math.sin(alpha)
        t = t @ np.array([[ct, -st * ca, st * sa, a * ct],
                          [st, ct * ca, -ct * sa, a * st],
                          [0.0, sa, ca, d],
                          [0.0, 0.0, 0.0, 1.0]])
    from scipy.spatial.transform import Rotation  # slow to import; joint moves are rare

    tip = t @ np.array([0.0, 0.0, tool_length_mm, 1.0])
    rotvec = Rotation.from_matrix(t[:3, :3]).as_rotvec(degrees=True)
    return Pose(float(tip[0]), float(tip[1]), float(tip[2]), *(float(v) for v in rotvec))
