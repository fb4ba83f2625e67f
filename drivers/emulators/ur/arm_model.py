"""The emulated arm: joint state moved over explicit time by the commands a UR controller runs.

The emulator talks to the arm only through :class:`ArmModel` (``state()``, ``command(...)``,
``step(dt_s)`` plus the kinematics the control script needs), so a later step can hand it an
arm whose state lives in the simulated world. :class:`UR5eArmModel` is the stand-alone one:

* moveJ: every joint moves on the straight line in joint space; the joint with the largest
  travel follows a trapezoid-like profile at the commanded speed and acceleration (rad/s,
  rad/s^2) and the others are scaled to arrive together, as URScript's ``movej``.
* moveL: the TCP moves on the straight line (orientation interpolated on the shortest arc)
  with the profile in m/s and m/s^2 (in rad/s and rad/s^2 for a pure rotation); joints follow
  by numerical IK from the current configuration. Joint speeds above the UR5e's maximum slow
  the path down instead of exceeding it.
* speedJ / speedL: joint or TCP velocities ramped at the given acceleration.
* servoJ / servoL: the joints head for the latest target so as to reach it within ``time``.
* Stop(decel): the running motion decelerates to rest at ``decel`` in its own units.

The profile is computed per step: speed rises by ``accel * dt`` and never exceeds the speed
from which braking at ``accel`` still stops on the target, so motion is monotone along the
path and ends exactly on the target. A step that would leave a joint's range, or an IK failure
mid-path, halts the arm and sets ``fault`` (the controller turns it into a protective stop).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from drivers.emulators.ur import kinematics as kin

Vector6 = tuple[float, float, float, float, float, float]

# UR5e joint ranges (all +-360 deg; the elbow is limited to +-180 deg by the arm's own links,
# as ros-industrial's ur5e joint_limits.yaml) and the maximum speed of every joint (180 deg/s).
JOINT_LIMITS_RAD: tuple[tuple[float, float], ...] = (
    (-2 * math.pi, 2 * math.pi), (-2 * math.pi, 2 * math.pi), (-math.pi, math.pi),
    (-2 * math.pi, 2 * math.pi), (-2 * math.pi, 2 * math.pi), (-2 * math.pi, 2 * math.pi))
MAX_JOINT_SPEED_RAD_S = math.pi
# Deceleration of a safety halt (protective or emergency stop), per motion kind.
HALT_DECEL_RAD_S2 = 20.0
HALT_DECEL_M_S2 = 5.0
# A joint-space "home" with the tool pointing down, clear of singularities.
DEFAULT_START_Q_RAD: Vector6 = (0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0)
_STILL_RAD_S = 1e-6
_EPS = 1e-12


def _vec6(values: Sequence[float], what: str) -> np.ndarray:
    arr = np.asarray([float(v) for v in values], dtype=float)
    if arr.shape != (6,) or not np.all(np.isfinite(arr)):
        raise MotionRejectedError(f"{what}: expected 6 finite numbers, got {list(values)!r}")
    return arr


class MotionRejectedError(ValueError):
    """A command the arm cannot run (target out of reach or outside the joint ranges)."""


@dataclass(frozen=True)
class ArmState:
    """One sample of the arm, in ur_rtde's units (m, rad, rotation vectors; base frame).

    ``mode`` is what moves the arm: ``idle``, ``move`` (moveJ/moveL path), ``stop``
    (decelerating), ``speed`` or ``servo``; ``motion_id`` identifies the command behind it.
    """

    q_rad: Vector6
    qd_rad_s: Vector6
    tcp_pose: Vector6
    tcp_speed: Vector6
    tcp_offset: Vector6
    mode: str
    motion_id: int
    fault: str = ""

    @property
    def moving(self) -> bool:
        """True while any joint turns."""
        return max(abs(v) for v in self.qd_rad_s) > _STILL_RAD_S


# ----------------------------------------------------------------------------- commands


@dataclass(frozen=True)
class MoveJ:
    """Joint move to ``q_rad`` (leading joint at ``speed_rad_s``, ``accel_rad_s2``)."""

    q_rad: Sequence[float]
    speed_rad_s: float
    accel_rad_s2: float


@dataclass(frozen=True)
class MoveL:
    """Straight TCP move to ``pose`` (m, rotation vector) at ``speed_m_s``, ``accel_m_s2``."""

    pose: Sequence[float]
    speed_m_s: float
    accel_m_s2: float


@dataclass(frozen=True)
class SpeedJ:
    """Joint velocities ``qd_rad_s``, reached at ``accel_rad_s2``; run until replaced."""

    qd_rad_s: Sequence[float]
    accel_rad_s2: float


@dataclass(frozen=True)
class SpeedL:
    """TCP twist ``twist`` (m/s, rad/s; base frame), reached at ``accel_m_s2``."""

    twist: Sequence[float]
    accel_m_s2: float


@dataclass(frozen=True)
class ServoJ:
    """Track joint target ``q_rad``, reaching it within ``time_s``."""

    q_rad: Sequence[float]
    time_s: float


@dataclass(frozen=True)
class ServoL:
    """Track TCP target ``pose`` (IK from the current joints), reaching it within ``time_s``."""

    pose: Sequence[float]
    time_s: float


@dataclass(frozen=True)
class Stop:
    """Decelerate whatever moves to rest at ``decel`` (the motion's own units per s^2)."""

    decel: float


@dataclass(frozen=True)
class Halt:
    """Safety stop: decelerate at the arm's halt rate and drop any motion."""


@dataclass(frozen=True)
class SetTcp:
    """Set the TCP as a pose in the flange frame (m, rotation vector)."""

    offset: Sequence[float]


ArmCommand = MoveJ | MoveL | SpeedJ | SpeedL | ServoJ | ServoL | Stop | Halt | SetTcp


class ArmModel(Protocol):
    """What the emulated controller needs from an arm."""

    def state(self) -> ArmState:
        """The current sample."""
        ...

    def command(self, cmd: ArmCommand) -> int:
        """Starts ``cmd`` (replacing the current motion); returns its motion id.
        Raises MotionRejectedError for a target the arm cannot reach."""
        ...

    def step(self, dt_s: float) -> None:
        """Advances the arm by ``dt_s`` seconds."""
        ...

    def clear_fault(self) -> None:
        """Forgets the fault that halted the arm (after the safety stop is released)."""
        ...

    def inverse_kinematics(self, pose: Sequence[float], q_near: Sequence[float] | None = None,
                           ) -> Vector6:
        """Joint angles for TCP ``pose`` near ``q_near`` (the current joints by default)."""
        ...

    def forward_kinematics(self, q_rad: Sequence[float]) -> Vector6:
        """TCP pose for joint angles ``q_rad``."""
        ...


# ----------------------------------------------------------------------------- motions


def _profile_speed(speed: float, remaining: float, v_max: float, accel: float,
                   dt_s: float) -> float:
    """Next path speed: up by at most ``accel*dt`` toward ``v_max``, never above the speed
    from which braking by ``accel*dt`` per step still stops within ``remaining``."""
    a_dt = accel * dt_s
    brake = a_dt * (math.sqrt(0.25 + 2.0 * remaining / max(a_dt * dt_s, _EPS)) - 0.5)
    return max(0.0, min(v_max, brake, speed + a_dt))


@dataclass
class _Path:
    """Progress along a path of ``length`` (rad or m) with a trapezoid-like profile."""

    length: float
    v_max: float
    accel: float
    s: float = 0.0
    speed: float = 0.0
    stop_decel: float | None = None

    def next_s(self, dt_s: float) -> tuple[float, float, bool]:
        """(s, speed, finished) after one step, not yet committed."""
        if self.stop_decel is not None:
            speed = max(0.0, self.speed - self.stop_decel * dt_s)
            s = min(self.length, self.s + speed * dt_s)
            return s, speed, speed == 0.0 or s >= self.length
        remaining = self.length - self.s
        speed = _profile_speed(self.speed, remaining, self.v_max, self.accel, dt_s)
        if speed * dt_s >= remaining - 1e-12:
            return self.length, speed, True
        return self.s + speed * dt_s, speed, False


@dataclass
class _JointPath:
    start: np.ndarray
    delta: np.ndarray
    path: _Path

    def q_at(self, s: float) -> np.ndarray:
        return self.start + self.delta * (s / self.path.length)


@dataclass
class _LinearPath:
    start: np.ndarray  # 4x4
    target: np.ndarray  # 4x4
    slerp: Slerp
    path: _Path

    def pose_at(self, s: float) -> np.ndarray:
        f = min(1.0, s / self.path.length)
        t = np.eye(4)
        t[:3, 3] = self.start[:3, 3] + f * (self.target[:3, 3] - self.start[:3, 3])
        t[:3, :3] = self.slerp([f]).as_matrix()[0]
        return t


@dataclass
class _Velocity:
    """speedJ / speedL (space ``joint`` or ``tcp``) and the stop of a speed or servo motion."""

    space: str
    velocity: np.ndarray
    target: np.ndarray
    accel: float
    ends_at_rest: bool = False

    def advance(self, dt_s: float) -> np.ndarray:
        dv = self.target - self.velocity
        if self.space == "joint":
            size = float(np.max(np.abs(dv)))
        else:
            size = max(float(np.linalg.norm(dv[:3])), float(np.linalg.norm(dv[3:])))
        limit = self.accel * dt_s
        if size > limit:
            dv = dv * (limit / size)
        self.velocity = self.velocity + dv
        return self.velocity


@dataclass
class _Servo:
    """servoj(q, t): reach ``target`` in ``time_s`` at constant speed, then hold it."""

    target: np.ndarray
    velocity: np.ndarray


@dataclass
class _Active:
    kind: str  # mode reported in ArmState
    motion_id: int
    joint: _JointPath | None = None
    linear: _LinearPath | None = None
    velocity: _Velocity | None = None
    servo: _Servo | None = None


@dataclass
class UR5eArmModel:
    """A UR5e with the nominal kinematics, perfect tracking, and the limits above."""

    start_q_rad: Sequence[float] = DEFAULT_START_Q_RAD
    tcp_offset: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    _q: np.ndarray = field(init=False, repr=False)
    _qd: np.ndarray = field(init=False, repr=False)
    _offset: np.ndarray = field(init=False, repr=False)
    _active: _Active | None = field(init=False, default=None, repr=False)
    _next_id: int = field(init=False, default=1, repr=False)
    _fault: str = field(init=False, default="", repr=False)
    _cached: ArmState | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        self._q = _vec6(self.start_q_rad, "start_q_rad")
        _check_limits(self._q, "start_q_rad")
        self._qd = np.zeros(6)
        self._offset = kin.pose_to_matrix(_vec6(self.tcp_offset, "tcp_offset"))

    # ------------------------------------------------------------------ ArmModel

    def state(self) -> ArmState:
        if self._cached is None:  # computed once per change (FK and Jacobian)
            self._cached = self._compute_state()
        return self._cached

    def _compute_state(self) -> ArmState:
        tip, jac = kin.forward_and_jacobian(self._q, self._offset)
        active = self._active
        return ArmState(
            q_rad=_tuple6(self._q), qd_rad_s=_tuple6(self._qd),
            tcp_pose=_tuple6(kin.matrix_to_pose(tip)), tcp_speed=_tuple6(jac @ self._qd),
            tcp_offset=_tuple6(kin.matrix_to_pose(self._offset)),
            mode=active.kind if active else "idle", motion_id=active.motion_id if active else 0,
            fault=self._fault)

    def command(self, cmd: ArmCommand) -> int:
        self._cached = None
        if isinstance(cmd, SetTcp):
            self._offset = kin.pose_to_matrix(_vec6(cmd.offset, "tcp offset"))
            return self._active.motion_id if self._active else 0
        if isinstance(cmd, (Stop, Halt)):
            self._stop(cmd)
            return self._active.motion_id if self._active else 0
        active = self._build(cmd)
        self._active = active
        return active.motion_id

    def step(self, dt_s: float) -> None:
        if dt_s <= 0:
            return
        self._cached = None
        active = self._active
        if active is None:
            self._qd = np.zeros(6)
            return
        try:
            q_new, finished = self._advance(active, dt_s)
        except kin.IKError as exc:
            self._halt_on_fault(f"inverse kinematics failed on the path: {exc}")
            return
        if not _within_limits(q_new):
            self._halt_on_fault("joint limit reached: " + _limit_detail(q_new))
            return
        self._qd = (q_new - self._q) / dt_s
        self._q = q_new
        if finished:
            self._active = None
            self._qd = np.zeros(6)

    def clear_fault(self) -> None:
        self._fault = ""
        self._cached = None

    def inverse_kinematics(self, pose: Sequence[float], q_near: Sequence[float] | None = None,
                           ) -> Vector6:
        near = self._q if q_near is None else _vec6(q_near, "qnear")
        try:
            q = kin.inverse(kin.pose_to_matrix(_vec6(pose, "pose")), near, self._offset)
        except kin.IKError as exc:
            raise MotionRejectedError(str(exc)) from exc
        return _tuple6(q)

    def forward_kinematics(self, q_rad: Sequence[float]) -> Vector6:
        return _tuple6(kin.forward_pose(_vec6(q_rad, "q"), self._offset))

    # ------------------------------------------------------------------ internals

    def _new_id(self) -> int:
        motion_id = self._next_id
        self._next_id += 1
        return motion_id

    def _build(self, cmd: ArmCommand) -> _Active:
        if isinstance(cmd, MoveJ):
            target = _vec6(cmd.q_rad, "moveJ target")
            _check_limits(target, "moveJ target")
            delta = target - self._q
            length = float(np.max(np.abs(delta)))
            path = _Path(max(length, _EPS), _positive(cmd.speed_rad_s, "speed"),
                         _positive(cmd.accel_rad_s2, "acceleration"))
            if length < _EPS:
                path.s = path.length
            return _Active("move", self._new_id(), joint=_JointPath(self._q.copy(), delta, path))
        if isinstance(cmd, MoveL):
            target = kin.pose_to_matrix(_vec6(cmd.pose, "moveL target"))
            q_end = np.asarray(self.inverse_kinematics(cmd.pose))
            _check_limits(q_end, "moveL target")
            start = kin.forward(self._q, self._offset)
            dist = float(np.linalg.norm(target[:3, 3] - start[:3, 3]))
            angle = float(np.linalg.norm(kin.pose_error(target, start)[3:]))
            length = dist if dist > 1e-7 else angle
            rotations = Rotation.from_matrix(np.stack([start[:3, :3], target[:3, :3]]))
            path = _Path(max(length, _EPS), _positive(cmd.speed_m_s, "speed"),
                         _positive(cmd.accel_m_s2, "acceleration"))
            if length < _EPS:
                path.s = path.length
            return _Active("move", self._new_id(),
                           linear=_LinearPath(start, target, Slerp([0.0, 1.0], rotations), path))
        if isinstance(cmd, (SpeedJ, SpeedL)):
            space = "joint" if isinstance(cmd, SpeedJ) else "tcp"
            target = _vec6(cmd.qd_rad_s if isinstance(cmd, SpeedJ) else cmd.twist, "speed")
            accel = _positive(cmd.accel_rad_s2 if isinstance(cmd, SpeedJ) else cmd.accel_m_s2,
                              "acceleration")
            active = self._active
            if active and active.velocity and active.velocity.space == space:
                current = active.velocity.velocity  # a new speed command continues smoothly
            elif space == "joint":
                current = self._qd.copy()
            else:
                current = kin.jacobian(self._q, self._offset) @ self._qd
            return _Active("speed", self._new_id(), velocity=_Velocity(space, current, target, accel))
        if isinstance(cmd, (ServoJ, ServoL)):
            target = (_vec6(cmd.q_rad, "servo target") if isinstance(cmd, ServoJ)
                      else np.asarray(self.inverse_kinematics(cmd.pose)))
            _check_limits(target, "servo target")
            active = self._active
            motion_id = active.motion_id if active and active.kind == "servo" else self._new_id()
            time_s = max(float(cmd.time_s), 1e-3) if math.isfinite(cmd.time_s) else 1e-3
            velocity = _cap_speed((target - self._q) / time_s)
            return _Active("servo", motion_id, servo=_Servo(target, velocity))
        raise MotionRejectedError(f"unknown arm command {cmd!r}")

    def _stop(self, cmd: Stop | Halt) -> None:
        active = self._active
        if active is None:
            return
        if isinstance(cmd, Halt):
            decel_joint, decel_tcp = HALT_DECEL_RAD_S2, HALT_DECEL_M_S2
        else:
            decel_joint = decel_tcp = _positive(cmd.decel, "deceleration")
        if active.joint is not None:
            active.joint.path.stop_decel = decel_joint
            active.kind = "stop"
            return
        if active.linear is not None:
            active.linear.path.stop_decel = decel_tcp
            active.kind = "stop"
            return
        # Speed and servo motions: keep the current velocity and ramp it down.
        if active.velocity and active.velocity.space == "tcp":
            velocity = _Velocity("tcp", active.velocity.velocity, np.zeros(6), decel_tcp, True)
        else:
            velocity = _Velocity("joint", self._qd.copy(), np.zeros(6), decel_joint, True)
        self._active = _Active("stop", active.motion_id, velocity=velocity)

    def _advance(self, active: _Active, dt_s: float) -> tuple[np.ndarray, bool]:
        if active.joint is not None:
            jp = active.joint
            s, speed, finished = jp.path.next_s(dt_s)
            jp.path.s, jp.path.speed = s, speed
            return jp.q_at(s), finished
        if active.linear is not None:
            return self._advance_linear(active.linear, dt_s)
        if active.velocity is not None:
            vel = active.velocity
            v = vel.advance(dt_s)
            qd = v if vel.space == "joint" else kin.joint_velocities(self._q, v, self._offset)
            qd = _cap_speed(qd)
            finished = vel.ends_at_rest and not np.any(vel.velocity)
            return self._q + qd * dt_s, finished
        servo = active.servo
        assert servo is not None
        delta = servo.target - self._q
        if np.all(np.abs(delta) <= np.abs(servo.velocity) * dt_s + 1e-12):
            return servo.target.copy(), False
        return self._q + servo.velocity * dt_s, False

    def _advance_linear(self, lp: _LinearPath, dt_s: float) -> tuple[np.ndarray, bool]:
        s, speed, finished = lp.path.next_s(dt_s)
        q_new = kin.inverse(lp.pose_at(s), self._q, self._offset, max_step_rad=0.05)
        fastest = float(np.max(np.abs(q_new - self._q))) / dt_s
        if fastest > MAX_JOINT_SPEED_RAD_S:
            # The TCP speed asks too much of a joint: slow the path down for this step.
            speed *= MAX_JOINT_SPEED_RAD_S / fastest
            s = min(lp.path.length, lp.path.s + speed * dt_s)
            finished = finished and s >= lp.path.length
            q_new = kin.inverse(lp.pose_at(s), self._q, self._offset, max_step_rad=0.05)
        lp.path.s, lp.path.speed = s, speed
        return q_new, finished

    def _halt_on_fault(self, reason: str) -> None:
        self._fault = reason
        self._active = None
        self._qd = np.zeros(6)


def _positive(value: float, what: str) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise MotionRejectedError(f"{what} must be a positive number, got {value!r}")
    return value


def _cap_speed(qd: np.ndarray) -> np.ndarray:
    fastest = float(np.max(np.abs(qd)))
    return qd * (MAX_JOINT_SPEED_RAD_S / fastest) if fastest > MAX_JOINT_SPEED_RAD_S else qd


def _within_limits(q: np.ndarray) -> bool:
    return all(lo <= v <= hi for v, (lo, hi) in zip(q, JOINT_LIMITS_RAD, strict=True))


def _limit_detail(q: np.ndarray) -> str:
    out = [f"joint {i} at {math.degrees(v):.1f} deg (range {math.degrees(lo):.0f}.."
           f"{math.degrees(hi):.0f})"
           for i, (v, (lo, hi)) in enumerate(zip(q, JOINT_LIMITS_RAD, strict=True))
           if not lo <= v <= hi]
    return ", ".join(out)


def _check_limits(q: np.ndarray, what: str) -> None:
    if not _within_limits(q):
        raise MotionRejectedError(f"{what} outside the joint ranges: {_limit_detail(q)}")


def _tuple6(values: Sequence[float] | np.ndarray) -> Vector6:
    a, b, c, d, e, f = (float(v) for v in values)
    return (a, b, c, d, e, f)
