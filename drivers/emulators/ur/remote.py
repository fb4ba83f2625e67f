"""The emulator in its own process, driven through a line protocol on stdin/stdout.

ur_rtde's constructors hold Python's GIL while they wait for the controller, so the emulator
can never share a process with the ur_rtde client it serves: its server threads would not run
and the constructor would block forever. :class:`EmulatorProcess` therefore starts
``python -m drivers.emulators ur --host H --control`` and talks to it:

* the child prints ``ready <host> ...`` once it listens;
* each command line (``state``, a fault name, ``step DT_S`` / ``advance_to T_S`` for a
  manually clocked child, ``free_run`` / ``hold`` to let it run on the wall clock meanwhile,
  ``quit``) gets one JSON line back:
  ``{"ok": true, ...}`` or ``{"ok": false, "error": "..."}``;
* end of stdin ends the child, so it cannot outlive its parent.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import queue
import subprocess
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from drivers.emulators.ur.emulator import UREmulator

log = logging.getLogger(__name__)

REPO_ROOT = Path(__file__).resolve().parents[3]
STARTUP_TIMEOUT_S = 15.0
REPLY_TIMEOUT_S = 5.0
MAX_COMMAND_CHARS = 256
MAX_STEP_S = 1.0

# Commands without arguments -> the emulator method they call.
FAULTS = {
    "protective_stop": UREmulator.protective_stop,
    "emergency_stop": UREmulator.emergency_stop,
    "release_emergency_stop": UREmulator.release_emergency_stop,
    "stop_script": UREmulator.stop_script,
    "lose_connection": UREmulator.lose_connection,
    "restore_connection": UREmulator.restore_connection,
    "freeze_data": UREmulator.freeze_data,
    "unfreeze_data": UREmulator.unfreeze_data,
}


def state_of(emulator: UREmulator) -> dict[str, Any]:
    """What ``state`` answers: the last cycle's arm and controller state (ur_rtde units)."""
    sample = emulator.sample()
    arm = sample.arm
    return {"time_s": sample.timestamp_s, "q_rad": list(arm.q_rad),
            "qd_rad_s": list(arm.qd_rad_s), "tcp_pose": list(arm.tcp_pose),
            "tcp_speed": list(arm.tcp_speed), "mode": arm.mode,
            "runtime_state": sample.runtime_state, "safety_mode": sample.safety_mode,
            "safety_status_bits": sample.safety_status_bits, "robot_mode": sample.robot_mode,
            "connections": emulator.connection_count()}


def handle_command(emulator: UREmulator, line: str) -> dict[str, Any]:
    """The JSON reply to one command line."""
    command = line.strip()
    if len(command) > MAX_COMMAND_CHARS:
        return {"ok": False, "error": "command too long"}
    if command == "state":
        return {"ok": True, **state_of(emulator)}
    word, _, arg = command.partition(" ")
    if word in ("step", "advance_to"):
        return _clock_command(emulator, word, arg)
    if command in ("free_run", "hold"):
        getattr(emulator, command)()
        return {"ok": True, **state_of(emulator)}
    fault = FAULTS.get(command)
    if fault is None:
        return {"ok": False, "error": f"unknown command {command[:40]!r}; expected state, "
                                      f"step DT_S, advance_to T_S, free_run, hold, quit or one of "
                                      f"{', '.join(FAULTS)}"}
    fault(emulator)
    return {"ok": True}


def _clock_command(emulator: UREmulator, word: str, arg: str) -> dict[str, Any]:
    # For a manually clocked emulator (--clock manual): the caller's world owns time.
    try:
        value = float(arg)
    except ValueError:
        return {"ok": False, "error": f"{word} needs a number of seconds, got {arg!r}"}
    if not math.isfinite(value) or value < 0:
        return {"ok": False, "error": f"{word}: {value!r} is not a time"}
    if word == "step":
        if value > MAX_STEP_S:
            return {"ok": False, "error": f"step: at most {MAX_STEP_S} s at once"}
        emulator.advance_to(emulator.sample().timestamp_s + value)
    else:
        emulator.advance_to(value)
    return {"ok": True, **state_of(emulator)}


def serve_control(emulator: UREmulator, stdin: IO[str], stdout: IO[str],
                  done: threading.Event) -> None:
    """Answers commands from ``stdin`` until ``quit`` or end of input, then sets ``done``."""
    try:
        for line in stdin:
            if line.strip() == "quit":
                break
            try:
                reply = handle_command(emulator, line)
            except Exception as exc:  # report, keep serving
                reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
            stdout.write(json.dumps(reply) + "\n")
            stdout.flush()
    finally:
        done.set()


class EmulatorProcess:
    """``python -m drivers.emulators ur --control`` as a child process, with its API."""

    def __init__(self, host: str, *, unlock_delay_s: float = 5.0, clock: str = "realtime",
                 python: str = sys.executable, tcp_offset: Sequence[float] | None = None,
                 start_pose: Sequence[float] | None = None) -> None:
        self.host = host
        self.command = [python, "-m", "drivers.emulators", "ur", "--host", host, "--control",
                        "--unlock-delay-s", str(unlock_delay_s), "--clock", clock]
        for option, values in (("--tcp-offset", tcp_offset), ("--start-pose", start_pose)):
            if values is not None:
                self.command.append(f"{option}={','.join(repr(float(v)) for v in values)}")
        self.ready_line = ""
        self._last_error = ""
        self._proc: subprocess.Popen[str] | None = None
        self._lines: queue.Queue[str | None] = queue.Queue()
        self._lock = threading.Lock()

    def start(self, timeout_s: float = STARTUP_TIMEOUT_S) -> EmulatorProcess:
        """Starts the child and waits for its ``ready`` line; RuntimeError if it fails."""
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), env.get("PYTHONPATH"))
                                            if p)
        self._proc = subprocess.Popen(self.command, cwd=REPO_ROOT, env=env, text=True,
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, bufsize=1)
        threading.Thread(target=self._read_stdout, name=f"ur-emu-remote-{self.host}",
                         daemon=True).start()
        threading.Thread(target=self._read_stderr, args=(self._proc.stderr,),
                         name=f"ur-emu-stderr-{self.host}", daemon=True).start()
        line = self._next_line(timeout_s)
        if line is None or not line.startswith("ready "):
            code = self.close()
            raise RuntimeError(f"UR emulator on {self.host} did not start "
                               f"(exit {code}: {self._last_error or line!r})")
        self.ready_line = line
        return self

    def _read_stdout(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        for line in self._proc.stdout:
            self._lines.put(line.rstrip("\n"))
        self._lines.put(None)

    def _read_stderr(self, stderr: IO[str]) -> None:
        # The child's log and its one-line errors reach the parent's log, not its terminal.
        for line in stderr:
            text = line.rstrip("\n")
            if text:
                self._last_error = text
                log.warning("UR emulator %s: %s", self.host, text)

    def _next_line(self, timeout_s: float) -> str | None:
        try:
            return self._lines.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def request(self, command: str) -> dict[str, Any]:
        """Sends one command; returns its JSON reply (RuntimeError on failure or timeout)."""
        with self._lock:
            proc = self._proc
            if proc is None or proc.stdin is None or proc.poll() is not None:
                raise RuntimeError(f"UR emulator on {self.host} is not running")
            proc.stdin.write(command + "\n")
            proc.stdin.flush()
            line = self._next_line(REPLY_TIMEOUT_S)
        if line is None:
            raise RuntimeError(f"UR emulator on {self.host}: no reply to {command!r}")
        reply: dict[str, Any] = json.loads(line)
        if not reply.get("ok"):
            raise RuntimeError(f"UR emulator on {self.host}: {reply.get('error')}")
        return reply

    def state(self) -> dict[str, Any]:
        """The child's ``state`` reply (see :func:`state_of`)."""
        return self.request("state")

    def advance_to(self, t_s: float) -> dict[str, Any]:
        """Runs the child's controller up to time ``t_s`` (``--clock manual``); its state."""
        return self.request(f"advance_to {t_s!r}")

    def fault(self, name: str) -> None:
        """Runs one of :data:`FAULTS` in the child."""
        self.request(name)

    def close(self, timeout_s: float = 3.0) -> int | None:
        """Ends the child (end of stdin, then SIGTERM, then SIGKILL); returns its exit code."""
        proc, self._proc = self._proc, None
        if proc is None:
            return None
        if proc.stdin is not None:
            with contextlib.suppress(OSError):
                proc.stdin.close()
        try:
            return proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.terminate()
        try:
            return proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait()

    def __enter__(self) -> EmulatorProcess:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
