"""The ur_rtde control script, emulated: the register protocol between ur_rtde and the robot.

ur_rtde uploads a URScript program (``rtde_control``) whose main loop, once per controller
cycle, reads a command id from ``input_int_register_0`` and its arguments from the other input
registers, runs it, and answers through ``output_int_register_0`` (1 = ready, 2 = done),
``output_int_register_1`` / ``output_double_register_0..5`` (results) and
``output_int_register_2`` (the asynchronous-operation progress word). :class:`ControlScript`
is that loop, read from the script the 1.6.5 wheel uploads:

* realtime commands (servo, speed, some getters) run and answer "ready" at once;
* 0 clears the "executing" latch and answers ready; any other id runs once per latch;
* a synchronous move or stop blocks the loop until the arm is at rest, then answers done;
* an asynchronous move runs in a "move thread" (progress word: running, progress 0) and
  answers done at once; stopL / stopJ kill that thread and decelerate (sync or async);
* movePath (45) runs the waypoints ur_rtde injected into the uploaded script (moveL / moveJ
  with a path), reporting the waypoint index as progress;
* 255 ends the program without answering.

Commands not listed in ``_HANDLERS`` (force mode, jogging, freedrive, contact detection, the
dynamics getters, ...) are answered as done without effect, and logged.

Register indices are relative to the offset the script was uploaded with (0, or 24 with
ur_rtde's upper-range flag).
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from drivers.emulators.ur import kinematics as kin
from drivers.emulators.ur.arm_model import (
    JOINT_LIMITS_RAD,
    ArmCommand,
    ArmModel,
    MotionRejectedError,
    MoveJ,
    MoveL,
    ServoJ,
    ServoL,
    SetTcp,
    SpeedJ,
    SpeedL,
    Stop,
)
from drivers.emulators.ur.rtde_fields import REGISTER_COUNT

log = logging.getLogger(__name__)

READY = 1
DONE = 2


class Cmd:
    """Command ids of ur_rtde 1.6.5 (``rtde.h``) that the emulated script acts on."""

    NONE = 0
    MOVEJ = 1
    MOVEJ_IK = 2
    MOVEL = 3
    MOVEL_FK = 4
    SPEEDJ = 9
    SPEEDL = 10
    SERVOJ = 11
    SPEED_STOP = 15
    SERVO_STOP = 16
    SET_PAYLOAD = 17
    SERVOL = 24
    GET_STEPTIME = 26
    GET_JOINT_POSITION_HISTORY = 27
    GET_TARGET_WAYPOINT = 28
    SET_TCP = 29
    GET_INVERSE_KINEMATICS_ARGS = 30
    PROTECTIVE_STOP = 31
    STOPL = 33
    STOPJ = 34
    SET_WATCHDOG = 35
    IS_POSE_WITHIN_SAFETY_LIMITS = 36
    IS_JOINTS_WITHIN_SAFETY_LIMITS = 37
    GET_JOINT_TORQUES = 38
    POSE_TRANS = 39
    GET_TCP_OFFSET = 40
    GET_FORWARD_KINEMATICS_DEFAULT = 43
    GET_FORWARD_KINEMATICS_ARGS = 44
    MOVE_PATH = 45
    GET_INVERSE_KINEMATICS_DEFAULT = 46
    IS_STEADY = 47
    GET_ACTUAL_TOOL_FLANGE_POSE = 58
    GET_INVERSE_KINEMATICS_HAS_SOLUTION_DEFAULT = 60
    GET_INVERSE_KINEMATICS_HAS_SOLUTION_ARGS = 61
    SET_TARGET_PAYLOAD = 65
    STOP_SCRIPT = 255


# Processed and answered "ready" in the same cycle, without the latch (the script's list).
REALTIME_COMMANDS = frozenset({24, 11, 9, 10, 6, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71})
STEP_TIME_S = 0.002

_ASYNC_RUNNING_BIT = 1 << 15
_PROGRESS_MASK = 0x7FFF


class ScriptExit(Exception):  # noqa: N818 - a normal end, not an error
    """The script left its loop (stopScript, command 255)."""


class ScriptRuntimeError(RuntimeError):
    """What would be a URScript runtime error: the program stops."""


# A step of a job: ("move", ArmCommand), ("progress", int) or ("fail", message).
Step = tuple[str, Any]


@dataclass
class _Job:
    """Motion the script waits for, in the main loop (sync) or in a move/stop thread: its
    remaining steps, and the motion it waits on while the arm's mode is one of ``modes``."""

    steps: list[Step]
    modes: tuple[str, ...]
    motion_id: int | None = None


@dataclass
class RegisterBank:
    """The controller's RTDE general-purpose registers (absolute indices 0..47)."""

    input_int: list[int] = field(default_factory=lambda: [0] * REGISTER_COUNT)
    input_double: list[float] = field(default_factory=lambda: [0.0] * REGISTER_COUNT)
    output_int: list[int] = field(default_factory=lambda: [0] * REGISTER_COUNT)
    output_double: list[float] = field(default_factory=lambda: [0.0] * REGISTER_COUNT)


@dataclass
class ScriptHost:
    """What the script may ask of the controller beyond the arm and the registers."""

    protective_stop: Callable[[str], None]
    set_watchdog: Callable[[float], None]
    set_payload: Callable[[float, tuple[float, float, float]], None]


class ControlScript:
    """One run of the uploaded ``rtde_control`` program; :meth:`cycle` once per cycle."""

    def __init__(self, arm: ArmModel, registers: RegisterBank, host: ScriptHost,
                 register_offset: int = 0) -> None:
        self.arm = arm
        self.registers = registers
        self.host = host
        self.offset = register_offset
        self.path: list[Step] = []  # the moves ur_rtde injected for movePath (command 45)
        self._executing = False
        self._blocking: _Job | None = None  # a sync move/stop the main loop waits in
        self._move_thread: _Job | None = None  # the async move thread
        self._stop_thread: _Job | None = None  # the async stop thread
        self._async_count = 0
        self._async_op_id = 0
        self.write_async_progress(-1)  # reset_async_progress()
        self.write_int(0, READY)

    # ------------------------------------------------------------------ registers

    def read_int(self, index: int) -> int:
        """input_int_register_(offset + index)."""
        return self.registers.input_int[self.offset + index]

    def read_double(self, index: int) -> float:
        """input_double_register_(offset + index)."""
        return self.registers.input_double[self.offset + index]

    def read_vector(self, index: int) -> list[float]:
        """Six doubles from input_double_register_(offset + index)."""
        return [self.read_double(index + i) for i in range(6)]

    def write_int(self, index: int, value: int) -> None:
        """output_int_register_(offset + index)."""
        self.registers.output_int[self.offset + index] = int(value)

    def write_vector(self, index: int, values: tuple[float, ...] | list[float]) -> None:
        """Writes doubles from output_double_register_(offset + index)."""
        for i, v in enumerate(values):
            self.registers.output_double[self.offset + index + i] = float(v)

    def write_async_progress(self, value: int) -> None:
        """The progress word: change count (bits 16-23), op id (24-30), running bit 15, progress;
        a value of 0 starts a new operation, a negative one ends it."""
        self._async_count = (self._async_count + 1) % 128
        if value == 0:
            self._async_op_id = (self._async_op_id + 1) % 128
        word = (self._async_count << 16) + (self._async_op_id << 24)
        if value >= 0:
            word += min(value, _PROGRESS_MASK) + _ASYNC_RUNNING_BIT
        self.write_int(2, word)

    # ------------------------------------------------------------------ the loop

    @property
    def blocked(self) -> bool:
        """True while the main loop waits in a synchronous move or stop."""
        return self._blocking is not None

    def cycle(self) -> None:
        """One pass of the main loop (before the arm steps). Raises ScriptExit, or
        ScriptRuntimeError for what URScript would stop the program with."""
        if self._blocking is not None:
            return
        cmd = self.read_int(0)
        if cmd in REALTIME_COMMANDS:
            self._run(cmd)
            self.write_int(0, READY)
        elif cmd == Cmd.NONE:
            self._executing = False
            self.write_int(0, READY)
        elif not self._executing:
            self._executing = True
            self._run(cmd)

    def after_step(self) -> None:
        """Moves on what the arm's step finished: a blocking command answers done, a move or
        stop thread ends its operation, a path starts its next move. Raises
        ScriptRuntimeError for a path move the arm rejects."""
        if self._blocking is not None and self._poll(self._blocking):
            self._blocking = None
            self.write_int(0, DONE)
        if self._move_thread is not None and self._poll(self._move_thread):
            self._move_thread = None
            self.write_async_progress(-1)
        if self._stop_thread is not None and self._poll(self._stop_thread):
            self._stop_thread = None
            self.write_async_progress(-1)

    def abort_motion(self) -> None:
        """The arm was halted from outside (a safety stop): end threads and blocking waits
        as killed threads do, without answering done."""
        self._blocking = None
        if self._move_thread is not None or self._stop_thread is not None:
            self._move_thread = self._stop_thread = None
            self.write_async_progress(-1)

    def _poll(self, job: _Job) -> bool:
        """Runs ``job`` on: True once its last motion is over."""
        while True:
            if job.motion_id is not None:
                state = self.arm.state()
                if state.motion_id == job.motion_id and state.mode in job.modes:
                    return False
                job.motion_id = None
            if not job.steps:
                return True
            kind, value = job.steps.pop(0)
            if kind == "progress":
                self.write_async_progress(value)
            elif kind == "fail":
                raise ScriptRuntimeError(value)
            else:
                job.motion_id = self._command(value)

    def _run_job(self, steps: list[Step], asynchronous: bool,
                 modes: tuple[str, ...] = ("move", "stop")) -> None:
        # Like URScript: a sync job blocks the main loop, an async one runs in a thread
        # whose start (and end) the progress word shows.
        job = _Job(steps, modes)
        if not asynchronous:
            if not self._poll(job):
                self._blocking = job
            return
        self.write_async_progress(0)
        if modes == ("stop",):
            self._stop_thread = job
        else:
            self._move_thread = job
        self.after_step()

    # ------------------------------------------------------------------ commands

    def _command(self, cmd: ArmCommand) -> int:
        try:
            return self.arm.command(cmd)
        except MotionRejectedError as exc:
            raise ScriptRuntimeError(str(exc)) from exc

    def _run(self, cmd: int) -> None:
        handler = _HANDLERS.get(cmd)
        if cmd == Cmd.STOP_SCRIPT:
            raise ScriptExit("stopScript (255)")
        if handler is None:
            log.info("control script: command %d is not emulated; answering done", cmd)
        else:
            handler(self)
        if cmd not in REALTIME_COMMANDS and self._blocking is None:
            self.write_int(0, DONE)

    def _stop_async_move(self) -> None:
        if self._move_thread is not None:  # killed: it cannot signal its own end
            self._move_thread = None
            self.write_async_progress(-1)

    def _move(self, cmd: int) -> None:
        target = self.read_vector(0)
        speed, accel = self.read_double(6), self.read_double(7)
        asynchronous = self.read_int(1) == 1
        if cmd == Cmd.MOVEJ_IK:
            target = list(self._ik(target))
        elif cmd == Cmd.MOVEL_FK:
            target = list(self.arm.forward_kinematics(target))
        arm_cmd: ArmCommand = (MoveJ(target, speed, accel) if cmd in (Cmd.MOVEJ, Cmd.MOVEJ_IK)
                               else MoveL(target, speed, accel))
        self._stop_async_move()
        self._run_job([("move", arm_cmd)], asynchronous, ("move",) if asynchronous
                      else ("move", "stop"))

    def _move_path(self) -> None:
        self._stop_async_move()
        steps = list(self.path) or [("fail", "movePath: no path was injected in the script")]
        asynchronous = self.read_int(1) == 1
        self._run_job(steps, asynchronous, ("move",) if asynchronous else ("move", "stop"))

    def _stop(self) -> None:
        # exec_stopl_stopj: restart a running stop thread, or end the move thread; then stop.
        decel = self.read_double(0)
        asynchronous = self.read_int(1) == 1
        if self._stop_thread is not None:
            self._stop_thread = None
            self.write_async_progress(-1)
        else:
            self._stop_async_move()
        self._run_job([("move", Stop(decel))], asynchronous, ("stop",))

    def _speed_or_servo_stop(self) -> None:
        # The script kills its speed/servo thread, then stopl / stopj: whatever moves stops.
        if self.arm.state().mode != "idle":
            self._run_job([("move", Stop(self.read_double(0)))], False, ("stop",))

    def _ik(self, pose: list[float], q_near: list[float] | None = None) -> tuple[float, ...]:
        try:
            return self.arm.inverse_kinematics(pose, q_near)
        except MotionRejectedError as exc:
            raise ScriptRuntimeError(f"get_inverse_kin: {exc}") from exc

    def _has_ik(self, pose: list[float], q_near: list[float] | None = None) -> None:
        try:
            self.arm.inverse_kinematics(pose, q_near)
            self.write_int(1, 1)
        except MotionRejectedError:
            self.write_int(1, 0)

    def _pose_trans(self) -> None:
        pose = kin.pose_to_matrix(self.read_vector(0)) @ kin.pose_to_matrix(self.read_vector(6))
        self.write_vector(0, kin.matrix_to_pose(pose))

    def _is_steady(self) -> None:
        state = self.arm.state()
        self.write_int(1, 1 if state.mode == "idle" and not state.moving else 0)

    def _joints_within_limits(self) -> None:
        q = self.read_vector(0)
        ok = all(lo <= v <= hi for v, (lo, hi) in zip(q, JOINT_LIMITS_RAD, strict=True))
        self.write_int(1, 1 if ok else 0)

    def _payload(self) -> None:
        cog = (self.read_double(1), self.read_double(2), self.read_double(3))
        self.host.set_payload(self.read_double(0), cog)


def _flange_pose(script: ControlScript) -> None:
    state = script.arm.state()
    flange = kin.forward(state.q_rad)
    script.write_vector(0, kin.matrix_to_pose(flange))


_HANDLERS: dict[int, Callable[[ControlScript], None]] = {
    Cmd.MOVEJ: lambda s: s._move(Cmd.MOVEJ),
    Cmd.MOVEJ_IK: lambda s: s._move(Cmd.MOVEJ_IK),
    Cmd.MOVEL: lambda s: s._move(Cmd.MOVEL),
    Cmd.MOVEL_FK: lambda s: s._move(Cmd.MOVEL_FK),
    Cmd.SPEEDJ: lambda s: s._command(SpeedJ(s.read_vector(0), s.read_double(6))),
    Cmd.SPEEDL: lambda s: s._command(SpeedL(s.read_vector(0), s.read_double(6))),
    Cmd.SERVOJ: lambda s: s._command(ServoJ(s.read_vector(0), s.read_double(8))),
    Cmd.SERVOL: lambda s: s._command(ServoL(s.read_vector(0), s.read_double(8))),
    Cmd.SPEED_STOP: ControlScript._speed_or_servo_stop,
    Cmd.SERVO_STOP: ControlScript._speed_or_servo_stop,
    Cmd.MOVE_PATH: ControlScript._move_path,
    Cmd.STOPL: ControlScript._stop,
    Cmd.STOPJ: ControlScript._stop,
    Cmd.SET_TCP: lambda s: s._command(SetTcp(s.read_vector(0))),
    Cmd.GET_TCP_OFFSET: lambda s: s.write_vector(0, s.arm.state().tcp_offset),
    Cmd.SET_PAYLOAD: ControlScript._payload,
    Cmd.SET_TARGET_PAYLOAD: ControlScript._payload,
    Cmd.GET_STEPTIME: lambda s: s.write_vector(0, [STEP_TIME_S]),
    Cmd.GET_JOINT_TORQUES: lambda s: s.write_vector(0, [0.0] * 6),
    Cmd.GET_JOINT_POSITION_HISTORY: lambda s: s.write_vector(0, s.arm.state().q_rad),
    Cmd.GET_TARGET_WAYPOINT: lambda s: s.write_vector(0, s.arm.state().tcp_pose),
    Cmd.GET_ACTUAL_TOOL_FLANGE_POSE: _flange_pose,
    Cmd.GET_FORWARD_KINEMATICS_DEFAULT: lambda s: s.write_vector(0, s.arm.state().tcp_pose),
    Cmd.GET_FORWARD_KINEMATICS_ARGS: lambda s: s.write_vector(0, kin.matrix_to_pose(
        kin.forward(s.read_vector(0), kin.pose_to_matrix(s.read_vector(6))))),
    Cmd.GET_INVERSE_KINEMATICS_DEFAULT: lambda s: s.write_vector(0, s._ik(s.read_vector(0))),
    Cmd.GET_INVERSE_KINEMATICS_ARGS: lambda s: s.write_vector(
        0, s._ik(s.read_vector(0), s.read_vector(6))),
    Cmd.GET_INVERSE_KINEMATICS_HAS_SOLUTION_DEFAULT: lambda s: s._has_ik(s.read_vector(0)),
    Cmd.GET_INVERSE_KINEMATICS_HAS_SOLUTION_ARGS: lambda s: s._has_ik(s.read_vector(0),
                                                                     s.read_vector(6)),
    Cmd.IS_POSE_WITHIN_SAFETY_LIMITS: lambda s: s._has_ik(s.read_vector(0)),
    Cmd.IS_JOINTS_WITHIN_SAFETY_LIMITS: ControlScript._joints_within_limits,
    Cmd.POSE_TRANS: ControlScript._pose_trans,
    Cmd.IS_STEADY: ControlScript._is_steady,
    Cmd.PROTECTIVE_STOP: lambda s: s.host.protective_stop("triggerProtectiveStop (command 31)"),
    Cmd.SET_WATCHDOG: lambda s: s.host.set_watchdog(s.read_double(0)),
}


def register_offset_of(script_text: str) -> int:
    """The register offset ur_rtde wrote after ``# int register offset`` (0 if absent)."""
    marker = "# int register offset\n"
    at = script_text.find(marker)
    if at < 0:
        return 0
    digits = ""
    for ch in script_text[at + len(marker):at + len(marker) + 4]:
        if not ch.isdigit():
            break
        digits += ch
    offset = int(digits) if digits else 0
    return offset if offset in (0, 24) else 0


_PATH_MOVE = re.compile(r"^\s*(movel|movej)\((p?)\[([^\]]*)\]\s*,\s*a=([^,]+),\s*v=([^,]+),"
                        r"\s*r=([^)]+)\)\s*$")
_PATH_PROGRESS = re.compile(r"^\s*signal_async_progress\((\d+)\)\s*$")


def parse_move_path(script_text: str, arm: ArmModel) -> list[Step]:
    """The moves ur_rtde injected after ``# inject move path`` (moveL / moveJ with a path):
    ``signal_async_progress(i)`` then ``movel(p[..], a=, v=, r=)`` or ``movej([..], ...)``.
    Blend radii are ignored (the arm stops at each waypoint); a line that cannot be read
    becomes a step that stops the program when reached."""
    marker = "# inject move path\n"
    at = script_text.find(marker)
    if at < 0:
        return []
    steps: list[Step] = []
    for line in script_text[at + len(marker):].splitlines():
        if not line.strip():
            continue
        progress = _PATH_PROGRESS.match(line)
        move = _PATH_MOVE.match(line)
        if progress:
            steps.append(("progress", int(progress.group(1))))
        elif move:
            steps.append(_path_move(move, arm))
        else:
            break  # the end of exec_move_path
    return steps


def _path_move(match: re.Match[str], arm: ArmModel) -> Step:
    kind, is_pose, values, accel, speed = match.group(1, 2, 3, 4, 5)
    try:
        target = [float(v) for v in values.split(",")]
        a, v = float(accel), float(speed)
        if kind == "movel":
            pose = target if is_pose else list(arm.forward_kinematics(target))
            return ("move", MoveL(pose, v, a))
        q = list(arm.inverse_kinematics(target)) if is_pose else target
        return ("move", MoveJ(q, v, a))
    except (ValueError, MotionRejectedError) as exc:
        return ("fail", f"movePath: cannot run {match.group(0).strip()!r}: {exc}")
