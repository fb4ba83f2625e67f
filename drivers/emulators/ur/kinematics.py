"""UR5e kinematics in ur_rtde's units (m, rad, rotation vectors): forward, Jacobian, numerical IK.

The nominal Denavit-Hartenberg parameters are the ones of :mod:`drivers.sim.kinematics` (which
works in mm/deg for the simulated cell); here everything is SI because the emulator speaks the
controller's units. A TCP offset (``setTcp``) is a pose of the TCP in the flange frame.

Inverse kinematics is damped least squares from a start configuration (``q_near``), so a
solution is the one closest to where the arm is, as UR's ``get_inverse_kin`` with ``qnear``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

# Nominal UR5e DH parameters (Universal Robots' published values), in m and rad.
DH_D_M = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
DH_A_M = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
DH_ALPHA_RAD = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)

IK_POSITION_TOL_M = 1e-9
IK_ROTATION_TOL_RAD = 1e-9
IK_MAX_ITERATIONS = 60
_DAMPING = 1e-3


class IKError(ValueError):
    """No joint solution was found for a pose (unreachable, or too far from ``q_near``)."""


def rotvec_to_matrix(rotvec: Sequence[float]) -> np.ndarray:
    """3x3 rotation matrix of an axis-angle rotation vector (rad), by Rodrigues' formula."""
    r = np.asarray(rotvec, dtype=float)
    angle = float(np.linalg.norm(r))
    if angle < 1e-12:
        return np.eye(3)
    k = r / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


def matrix_to_rotvec(matrix: np.ndarray) -> np.ndarray:
    """Rotation vector (rad, angle in [0, pi]) of a 3x3 rotation matrix.

    The closed form is used away from pi (it is fast, and the IK calls it every iteration);
    near pi, where it loses precision, scipy's quaternion route."""
    m = matrix
    cos_angle = (m[0, 0] + m[1, 1] + m[2, 2] - 1.0) / 2.0
    skew = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    if cos_angle > 1.0 - 1e-12:
        return 0.5 * skew
    if cos_angle > -0.99:
        angle = math.acos(cos_angle)
        return skew * (angle / (2.0 * math.sin(angle)))
    return Rotation.from_matrix(m).as_rotvec()


def pose_to_matrix(pose: Sequence[float]) -> np.ndarray:
    """4x4 transform of a UR pose ``[x, y, z, rx, ry, rz]`` (m, rotation vector in rad)."""
    t = np.eye(4)
    t[:3, :3] = rotvec_to_matrix(pose[3:6])
    t[:3, 3] = np.asarray(pose[:3], dtype=float)
    return t


def matrix_to_pose(t: np.ndarray) -> list[float]:
    """UR pose ``[x, y, z, rx, ry, rz]`` of a 4x4 transform."""
    return [float(v) for v in t[:3, 3]] + [float(v) for v in matrix_to_rotvec(t[:3, :3])]


_COS_ALPHA = tuple(math.cos(a) for a in DH_ALPHA_RAD)
_SIN_ALPHA = tuple(math.sin(a) for a in DH_ALPHA_RAD)


def _joint_frames(q_rad: Sequence[float]) -> list[np.ndarray]:
    """The base-frame transforms of frames 0 (base) .. 6 (flange)."""
    frames = [np.eye(4)]
    t = frames[0]
    for i, q in enumerate(q_rad):
        ct, st, ca, sa, a = math.cos(q), math.sin(q), _COS_ALPHA[i], _SIN_ALPHA[i], DH_A_M[i]
        t = t @ np.array([[ct, -st * ca, st * sa, a * ct],
                          [st, ct * ca, -ct * sa, a * st],
                          [0.0, sa, ca, DH_D_M[i]],
                          [0.0, 0.0, 0.0, 1.0]])
        frames.append(t)
    return frames


def forward(q_rad: Sequence[float], tcp_offset: np.ndarray | None = None) -> np.ndarray:
    """4x4 base-frame transform of the TCP (the flange times ``tcp_offset``, a 4x4)."""
    flange = _joint_frames(q_rad)[-1]
    return flange if tcp_offset is None else flange @ tcp_offset


def forward_pose(q_rad: Sequence[float], tcp_offset: np.ndarray | None = None) -> list[float]:
    """TCP pose ``[x, y, z, rx, ry, rz]`` (m, rad) for joint angles ``q_rad``."""
    return matrix_to_pose(forward(q_rad, tcp_offset))


def forward_and_jacobian(q_rad: Sequence[float], tcp_offset: np.ndarray | None = None,
                         ) -> tuple[np.ndarray, np.ndarray]:
    """The TCP transform (4x4) and the 6x6 geometric Jacobian of the TCP in the base frame
    (rows vx, vy, vz, wx, wy, wz), from one pass over the joint frames."""
    frames = _joint_frames(q_rad)
    tip = frames[-1] if tcp_offset is None else frames[-1] @ tcp_offset
    stacked = np.stack(frames[:6])
    z = stacked[:, :3, 2]
    r = tip[:3, 3] - stacked[:, :3, 3]
    linear = np.stack([z[:, 1] * r[:, 2] - z[:, 2] * r[:, 1],
                       z[:, 2] * r[:, 0] - z[:, 0] * r[:, 2],
                       z[:, 0] * r[:, 1] - z[:, 1] * r[:, 0]])
    return tip, np.vstack([linear, z.T])


def jacobian(q_rad: Sequence[float], tcp_offset: np.ndarray | None = None) -> np.ndarray:
    """6x6 geometric Jacobian of the TCP in the base frame: rows vx, vy, vz, wx, wy, wz."""
    return forward_and_jacobian(q_rad, tcp_offset)[1]


def pose_error(target: np.ndarray, actual: np.ndarray) -> np.ndarray:
    """6-vector from ``actual`` to ``target`` (4x4 each): position (m), then rotation (rad)."""
    dp = target[:3, 3] - actual[:3, 3]
    dr = matrix_to_rotvec(target[:3, :3] @ actual[:3, :3].T)
    return np.concatenate([dp, dr])


def joint_velocities(q_rad: Sequence[float], twist: Sequence[float],
                     tcp_offset: np.ndarray | None = None) -> np.ndarray:
    """Joint speeds (rad/s) giving the TCP ``twist`` (m/s, rad/s; base frame), damped near
    singularities."""
    jac = jacobian(q_rad, tcp_offset)
    return jac.T @ np.linalg.solve(jac @ jac.T + _DAMPING ** 2 * np.eye(6), np.asarray(twist))


def inverse(target: np.ndarray, q_near: Sequence[float], tcp_offset: np.ndarray | None = None,
            *, max_step_rad: float = 0.5) -> np.ndarray:
    """Joint angles reaching the 4x4 ``target`` from ``q_near``; raises IKError if it fails.

    Damped least squares, each iteration's joint change capped at ``max_step_rad`` so the
    solution stays on the branch of ``q_near``."""
    q = np.asarray(q_near, dtype=float).copy()
    for _ in range(IK_MAX_ITERATIONS):
        tip, jac = forward_and_jacobian(q, tcp_offset)
        err = pose_error(target, tip)
        if (np.linalg.norm(err[:3]) < IK_POSITION_TOL_M
                and np.linalg.norm(err[3:]) < IK_ROTATION_TOL_RAD):
            return q
        dq = jac.T @ np.linalg.solve(jac @ jac.T + _DAMPING ** 2 * np.eye(6), err)
        biggest = float(np.max(np.abs(dq)))
        if biggest > max_step_rad:
            dq *= max_step_rad / biggest
        q += dq
    err = pose_error(target, forward(q, tcp_offset))
    if np.linalg.norm(err[:3]) < 1e-6 and np.linalg.norm(err[3:]) < 1e-6:
        return q
    raise IKError(f"no joint solution near {np.round(q_near, 4).tolist()} "
                  f"(left {np.linalg.norm(err[:3]) * 1000:.3f} mm, "
                  f"{math.degrees(np.linalg.norm(err[3:])):.3f} deg)")
