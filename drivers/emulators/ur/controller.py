"""The emulated UR controller's state and logic, with no I/O and no clock of its own.

Everything advances through :meth:`URController.step` (or :meth:`advance_to`), one controller
cycle at a time: a staged script starts, the RTDE watchdog is checked, the control script's
loop runs, the arm moves, and a fresh :class:`OutputSample` is published for the RTDE streams.
The network servers call the other methods (inputs, script upload, dashboard actions) from
their own threads; one lock serialises them with the step.

Safety behaviour (what ur_rtde can observe):

* protective stop: ``safety_mode`` 3, safety bit 2, the arm halts, the program pauses
  (``runtime_state`` 4; with ``protective_stop_pauses=False`` it keeps playing). The dashboard's
  ``unlock protective stop`` clears it (not before ``unlock_delay_s``); a paused program then
  resumes on ``play`` or is replaced by a new upload.
* emergency stop: ``safety_mode`` 7, bits 6 and 7, the arm halts, the program stops and the
  arm powers off; after :meth:`release_emergency_stop`, ``power on`` and ``brake release``.
* a script is started only while the arm runs (robot mode 7) and no safety stop is active.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Sequence
from typing import Any

from drivers.emulators.ur.arm_model import ArmModel, Halt, UR5eArmModel
from drivers.emulators.ur.codes import (
    RobotMode,
    RobotStatusBit,
    RuntimeState,
    SafetyMode,
    safety_status_bits,
)
from drivers.emulators.ur.control_script import (
    ControlScript,
    RegisterBank,
    ScriptExit,
    ScriptHost,
    ScriptRuntimeError,
    parse_move_path,
    register_offset_of,
)
from drivers.emulators.ur.rtde_fields import OutputSample

log = logging.getLogger(__name__)

CYCLE_S = 0.002  # the e-Series controller's 500 Hz cycle
MAX_CATCH_UP_CYCLES = 250  # advance_to never runs more than this many cycles at once

_STOPPED_SAFETY = (SafetyMode.PROTECTIVE_STOP, SafetyMode.SAFEGUARD_STOP,
                   SafetyMode.SYSTEM_EMERGENCY_STOP, SafetyMode.ROBOT_EMERGENCY_STOP,
                   SafetyMode.VIOLATION, SafetyMode.FAULT)
_EMERGENCY = (SafetyMode.SYSTEM_EMERGENCY_STOP, SafetyMode.ROBOT_EMERGENCY_STOP)


class URController:
    """One emulated controller: arm, safety, program, registers. Thread-safe."""

    def __init__(self, arm: ArmModel | None = None, *, unlock_delay_s: float = 5.0,
                 protective_stop_pauses: bool = True) -> None:
        self.arm: ArmModel = arm if arm is not None else UR5eArmModel()
        self.unlock_delay_s = float(unlock_delay_s)
        self.protective_stop_pauses = protective_stop_pauses
        self.lock = threading.RLock()
        self.time_s = 0.0
        self.robot_mode = RobotMode.RUNNING
        self.safety_mode = SafetyMode.NORMAL
        self.runtime_state = RuntimeState.STOPPED
        self.registers = RegisterBank()
        self.input_bits = 0
        self.payload_kg = 0.0
        self.payload_cog_m = (0.0, 0.0, 0.0)
        self.stop_reason = ""
        self.loaded_program = ""  # the dashboard's "load" (name only)
        self._script: ControlScript | None = None
        self._staged_script: str | None = None
        self._safety_stop_at_s = -math.inf
        self._watchdog_hz = 0.0
        self._watchdog_fed_at_s = 0.0
        self._sample = self._build_sample()

    # ------------------------------------------------------------------ clock

    def step(self, dt_s: float = CYCLE_S) -> None:
        """Runs one controller cycle of ``dt_s`` seconds."""
        with self.lock:
            self.time_s += dt_s
            if self._staged_script is not None:
                self._start_script(self._staged_script)
            self._check_watchdog()
            self._run_script(ControlScript.cycle)
            self.arm.step(dt_s)
            fault = self.arm.state().fault
            if fault and self.safety_mode == SafetyMode.NORMAL:
                self._safety_stop(SafetyMode.PROTECTIVE_STOP, fault)
            self._run_script(ControlScript.after_step)
            self._sample = self._build_sample()

    def _run_script(self, phase: Callable[[ControlScript], None]) -> None:
        """One phase of the playing script; its end or a runtime error stops the program."""
        script = self._script
        if script is None or self.runtime_state != RuntimeState.PLAYING:
            return
        try:
            phase(script)
        except ScriptExit:
            self._end_program("the control script ended (stopScript)", log.info)
        except ScriptRuntimeError as exc:
            self._end_program(f"runtime error in the control script: {exc}", log.warning)

    def advance_to(self, t_s: float) -> None:
        """Runs whole cycles until controller time reaches ``t_s`` (at most
        MAX_CATCH_UP_CYCLES; a clock further ahead is followed by a jump)."""
        with self.lock:
            cycles = int((t_s - self.time_s) / CYCLE_S + 1e-9)
            if cycles > MAX_CATCH_UP_CYCLES:
                self.time_s = t_s - MAX_CATCH_UP_CYCLES * CYCLE_S
                cycles = MAX_CATCH_UP_CYCLES
            for _ in range(max(0, cycles)):
                self.step(CYCLE_S)

    def sample(self) -> OutputSample:
        """The outputs as of the last cycle (an immutable snapshot; no lock needed)."""
        return self._sample

    # ------------------------------------------------------------------ RTDE inputs, script

    def write_inputs(self, names: Sequence[str], values: Sequence[Any]) -> None:
        """Applies one input data package."""
        with self.lock:
            regs = self.registers
            for name, value in zip(names, values, strict=True):
                if name.startswith("input_int_register_"):
                    index = int(name.rsplit("_", 1)[1])
                    regs.input_int[index] = int(value)
                    if self._script is not None and index == self._script.offset:
                        self._watchdog_fed_at_s = self.time_s
                elif name.startswith("input_double_register_"):
                    regs.input_double[int(name.rsplit("_", 1)[1])] = float(value)
                elif name.startswith("input_bit_register_"):
                    bit = int(name.rsplit("_", 1)[1])
                    self.input_bits = (self.input_bits & ~(1 << bit)) | (int(bool(value)) << bit)
                elif name == "input_bit_registers0_to_31":
                    self.input_bits = (self.input_bits & ~0xFFFFFFFF) | int(value)
                elif name == "input_bit_registers32_to_63":
                    self.input_bits = (self.input_bits & ~(0xFFFFFFFF << 32)) | int(value) << 32
                # Digital/analog outputs, the speed slider and external F/T are accepted
                # and not modelled.

    def upload_script(self, text: str) -> None:
        """A complete program arrived on the script port; it starts at the next cycle."""
        with self.lock:
            self._staged_script = text

    def _start_script(self, text: str) -> None:
        self._staged_script = None
        if not _is_rtde_control(text):
            log.warning("ignoring an uploaded program that is not ur_rtde's rtde_control "
                        "(%d bytes); only that program is emulated", len(text))
            return
        if self.robot_mode != RobotMode.RUNNING or self.safety_mode != SafetyMode.NORMAL:
            log.warning("program not started: robot mode %s, safety mode %s",
                        self.robot_mode.name, self.safety_mode.name)
            return
        if self._script is not None:
            self.arm.command(Halt())
        host = ScriptHost(protective_stop=self.protective_stop, set_watchdog=self._set_watchdog,
                          set_payload=self._set_payload)
        self._script = ControlScript(self.arm, self.registers, host, register_offset_of(text))
        self._script.path = parse_move_path(text, self.arm)
        self._watchdog_hz = 0.0
        self.runtime_state = RuntimeState.PLAYING
        self.stop_reason = ""
        log.info("control script started (register offset %d)", self._script.offset)

    def _end_program(self, reason: str, report: Any = log.info) -> None:
        if self._script is None and self.runtime_state == RuntimeState.STOPPED:
            return
        report("program stopped: %s", reason)
        self._script = None
        self._watchdog_hz = 0.0
        self.runtime_state = RuntimeState.STOPPED
        self.stop_reason = reason
        self.arm.command(Halt())

    def _set_watchdog(self, min_frequency_hz: float) -> None:
        self._watchdog_hz = max(0.0, float(min_frequency_hz))
        self._watchdog_fed_at_s = self.time_s

    def _check_watchdog(self) -> None:
        if (self._watchdog_hz > 0 and self.runtime_state == RuntimeState.PLAYING
                and self.time_s - self._watchdog_fed_at_s > 1.0 / self._watchdog_hz):
            self._end_program(f"RTDE watchdog: input_int_register not updated at "
                              f"{self._watchdog_hz:g} Hz", log.warning)

    def _set_payload(self, mass_kg: float, cog_m: tuple[float, float, float]) -> None:
        self.payload_kg = float(mass_kg)
        if any(cog_m):
            self.payload_cog_m = cog_m

    # ------------------------------------------------------------------ program (dashboard)

    def play(self) -> bool:
        """Resumes a paused program; False when there is nothing to resume."""
        with self.lock:
            if self.safety_mode != SafetyMode.NORMAL or self.robot_mode != RobotMode.RUNNING:
                return False
            if self.runtime_state == RuntimeState.PAUSED and self._script is not None:
                self.runtime_state = RuntimeState.PLAYING
                return True
            return self.runtime_state == RuntimeState.PLAYING

    def pause(self) -> bool:
        """Pauses a playing program."""
        with self.lock:
            if self.runtime_state != RuntimeState.PLAYING:
                return False
            self._pause("paused from the dashboard")
            return True

    def _pause(self, reason: str) -> None:
        self.runtime_state = RuntimeState.PAUSED
        self.stop_reason = reason
        self.arm.command(Halt())
        if self._script is not None:
            self._script.abort_motion()

    def stop_program(self, reason: str = "stopped from the dashboard") -> None:
        """Stops the program (the fault "script stopped": ``runtime_state`` leaves 2)."""
        with self.lock:
            self._end_program(reason)

    # ------------------------------------------------------------------ safety

    def protective_stop(self, reason: str = "protective stop") -> None:
        """Raises a protective stop: the arm halts, the program pauses."""
        with self.lock:
            self._safety_stop(SafetyMode.PROTECTIVE_STOP, reason)

    def emergency_stop(self, reason: str = "emergency stop button") -> None:
        """Raises a robot emergency stop: the arm halts, the program stops, power goes off."""
        with self.lock:
            self._safety_stop(SafetyMode.ROBOT_EMERGENCY_STOP, reason)

    def _safety_stop(self, mode: SafetyMode, reason: str) -> None:
        if self.safety_mode in _EMERGENCY and mode not in _EMERGENCY:
            return  # an emergency stop is not downgraded
        log.warning("safety stop (%s): %s", mode.name, reason)
        self.safety_mode = mode
        self._safety_stop_at_s = self.time_s
        self.arm.command(Halt())
        if self._script is not None:
            self._script.abort_motion()
        if mode in _EMERGENCY:
            self._end_program(reason)
            self.robot_mode = RobotMode.POWER_OFF
        elif self.runtime_state == RuntimeState.PLAYING and self.protective_stop_pauses:
            self._pause(reason)
        self.stop_reason = reason

    def unlock_protective_stop(self) -> bool:
        """The dashboard's unlock; False while the stop is younger than ``unlock_delay_s``."""
        with self.lock:
            if self.safety_mode not in (SafetyMode.PROTECTIVE_STOP, SafetyMode.SAFEGUARD_STOP):
                return True
            if self.time_s - self._safety_stop_at_s < self.unlock_delay_s:
                return False
            self._clear_safety()
            return True

    def release_emergency_stop(self) -> None:
        """The e-stop button released: safety normal, the arm stays powered off."""
        with self.lock:
            if self.safety_mode in _EMERGENCY:
                self._clear_safety()

    def restart_safety(self) -> None:
        """Clears a violation or fault; the arm powers off, as after a safety restart."""
        with self.lock:
            if self.safety_mode in (SafetyMode.VIOLATION, SafetyMode.FAULT):
                self._clear_safety()
                self.robot_mode = RobotMode.POWER_OFF

    def _clear_safety(self) -> None:
        self.safety_mode = SafetyMode.NORMAL
        self.arm.clear_fault()
        log.info("safety stop cleared")

    def power_on(self) -> None:
        """Dashboard ``power on``: POWER_OFF -> IDLE (brakes still engaged)."""
        with self.lock:
            if self.robot_mode == RobotMode.POWER_OFF and self.safety_mode not in _EMERGENCY:
                self.robot_mode = RobotMode.IDLE

    def power_off(self) -> None:
        """Dashboard ``power off``: the program stops and the arm powers down."""
        with self.lock:
            self._end_program("power off")
            self.robot_mode = RobotMode.POWER_OFF

    def brake_release(self) -> None:
        """Dashboard ``brake release``: IDLE (or POWER_OFF) -> RUNNING."""
        with self.lock:
            if (self.robot_mode in (RobotMode.IDLE, RobotMode.POWER_OFF)
                    and self.safety_mode not in _EMERGENCY):
                self.robot_mode = RobotMode.RUNNING

    # ------------------------------------------------------------------ outputs

    def robot_status_bits(self) -> int:
        """``robot_status_bits``: power on, program running."""
        bits = 0
        if self.robot_mode in (RobotMode.POWER_ON, RobotMode.IDLE, RobotMode.RUNNING):
            bits |= 1 << RobotStatusBit.POWER_ON
        if self.runtime_state == RuntimeState.PLAYING:
            bits |= 1 << RobotStatusBit.PROGRAM_RUNNING
        return bits

    def _build_sample(self) -> OutputSample:
        regs = self.registers
        return OutputSample(
            timestamp_s=self.time_s, arm=self.arm.state(), robot_mode=int(self.robot_mode),
            safety_mode=int(self.safety_mode),
            safety_status_bits=safety_status_bits(self.safety_mode),
            runtime_state=int(self.runtime_state), robot_status_bits=self.robot_status_bits(),
            output_int=tuple(regs.output_int), output_double=tuple(regs.output_double),
            output_bits=0, input_int=tuple(regs.input_int),
            input_double=tuple(regs.input_double), input_bits=self.input_bits,
            payload_kg=self.payload_kg, payload_cog_m=self.payload_cog_m, speed_scaling=1.0)


def _is_rtde_control(text: str) -> bool:
    return text.lstrip().startswith("def rtde_control():")
