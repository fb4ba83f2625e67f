"""UR controller codes the emulator reports: modes, status bits, versions, ports.

Values from UR's RTDE guide and ur_rtde's docstrings (robot_mode, safety_mode,
safety_status_bits, robot_status_bits, runtime_state); the version is one ur_rtde 1.6.5
handles fully (see /work/shared/reference/ur_rtde_wire.md 2.5: 5.11-5.22 give the 13-name
control recipe and the 58-name receive recipe).
"""

from __future__ import annotations

import enum

RTDE_PORT = 30004
DASHBOARD_PORT = 29999
SCRIPT_PORT = 30003
PORTS = (RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT)

CONTROLLER_VERSION = (5, 15, 0, 0)  # major, minor, bugfix, build ('v' reply)
POLYSCOPE_VERSION = "5.15.0.0"
SERIAL_NUMBER = "20235500001"
ROBOT_MODEL = "UR5"


class RuntimeState(enum.IntEnum):
    """``runtime_state``: the program's state."""

    STOPPING = 0
    STOPPED = 1
    PLAYING = 2
    PAUSING = 3
    PAUSED = 4
    RESUMING = 5


class RobotMode(enum.IntEnum):
    """``robot_mode``."""

    NO_CONTROLLER = -1
    DISCONNECTED = 0
    CONFIRM_SAFETY = 1
    BOOTING = 2
    POWER_OFF = 3
    POWER_ON = 4
    IDLE = 5
    BACKDRIVE = 6
    RUNNING = 7
    UPDATING_FIRMWARE = 8


class SafetyMode(enum.IntEnum):
    """``safety_mode``."""

    NORMAL = 1
    REDUCED = 2
    PROTECTIVE_STOP = 3
    RECOVERY = 4
    SAFEGUARD_STOP = 5
    SYSTEM_EMERGENCY_STOP = 6
    ROBOT_EMERGENCY_STOP = 7
    VIOLATION = 8
    FAULT = 9


class SafetyStatusBit(enum.IntEnum):
    """Bit numbers of ``safety_status_bits``; ur_rtde aborts a command on bits 2 and 7."""

    NORMAL_MODE = 0
    REDUCED_MODE = 1
    PROTECTIVE_STOPPED = 2
    RECOVERY_MODE = 3
    SAFEGUARD_STOPPED = 4
    SYSTEM_EMERGENCY_STOPPED = 5
    ROBOT_EMERGENCY_STOPPED = 6
    EMERGENCY_STOPPED = 7
    VIOLATION = 8
    FAULT = 9
    STOPPED_DUE_TO_SAFETY = 10


class RobotStatusBit(enum.IntEnum):
    """Bit numbers of ``robot_status_bits``."""

    POWER_ON = 0
    PROGRAM_RUNNING = 1
    TEACH_BUTTON_PRESSED = 2
    POWER_BUTTON_PRESSED = 3


def safety_status_bits(mode: SafetyMode) -> int:
    """The ``safety_status_bits`` a controller reports in safety ``mode``."""
    bits = {
        SafetyMode.NORMAL: [SafetyStatusBit.NORMAL_MODE],
        SafetyMode.REDUCED: [SafetyStatusBit.REDUCED_MODE],
        SafetyMode.PROTECTIVE_STOP: [SafetyStatusBit.PROTECTIVE_STOPPED],
        SafetyMode.RECOVERY: [SafetyStatusBit.RECOVERY_MODE],
        SafetyMode.SAFEGUARD_STOP: [SafetyStatusBit.SAFEGUARD_STOPPED],
        SafetyMode.SYSTEM_EMERGENCY_STOP: [SafetyStatusBit.SYSTEM_EMERGENCY_STOPPED,
                                           SafetyStatusBit.EMERGENCY_STOPPED],
        SafetyMode.ROBOT_EMERGENCY_STOP: [SafetyStatusBit.ROBOT_EMERGENCY_STOPPED,
                                          SafetyStatusBit.EMERGENCY_STOPPED],
        SafetyMode.VIOLATION: [SafetyStatusBit.VIOLATION, SafetyStatusBit.STOPPED_DUE_TO_SAFETY],
        SafetyMode.FAULT: [SafetyStatusBit.FAULT, SafetyStatusBit.STOPPED_DUE_TO_SAFETY],
    }[mode]
    value = 0
    for bit in bits:
        value |= 1 << bit
    return value
