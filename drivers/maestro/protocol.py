"""Byte codec of the Pololu Maestro compact protocol (pure: no serial port).

A command byte has its MSB set, data bytes are 7-bit. Targets are in quarter-microseconds,
sent low 7 bits first. Replies (Get Position, Get Errors) are plain 8-bit little-endian.
Source of the facts: the Pololu Maestro User's Guide (0J40), section 5 (serial interface).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

MAX_CHANNEL = 23  # Mini Maestro 24; smaller boards simply have fewer channels
MAX_14BIT = 0x3FFF
QUARTER_US_PER_US = 4


class Command(enum.IntEnum):
    """Compact-protocol command bytes."""

    SET_TARGET = 0x84
    SET_SPEED = 0x87
    SET_ACCELERATION = 0x89
    SET_MULTIPLE_TARGETS = 0x9F
    GET_POSITION = 0x90
    GET_MOVING_STATE = 0x93
    GET_ERRORS = 0xA1
    GO_HOME = 0xA2


# Data bytes that follow each command byte; replies are 2 bytes (position, errors) or 1 (moving).
DATA_BYTES: dict[int, int] = {
    Command.SET_TARGET: 3,
    Command.SET_SPEED: 3,
    Command.SET_ACCELERATION: 3,
    Command.GET_POSITION: 1,
    Command.GET_MOVING_STATE: 0,
    Command.GET_ERRORS: 0,
    Command.GO_HOME: 0,
}
REPLY_BYTES: dict[int, int] = {
    Command.GET_POSITION: 2,
    Command.GET_MOVING_STATE: 1,
    Command.GET_ERRORS: 2,
}


class ErrorBit(enum.IntFlag):
    """Bits of the Maestro's error register (Get Errors reads and clears it)."""

    SERIAL_SIGNAL = 1 << 0
    SERIAL_OVERRUN = 1 << 1
    SERIAL_RX_BUFFER_FULL = 1 << 2
    SERIAL_CRC = 1 << 3
    SERIAL_PROTOCOL = 1 << 4
    SERIAL_TIMEOUT = 1 << 5
    SCRIPT_STACK = 1 << 6
    SCRIPT_CALL_STACK = 1 << 7
    SCRIPT_PROGRAM_COUNTER = 1 << 8


def error_names(bits: int) -> str:
    """The set bits of the error register by name, e.g. ``"SERIAL_PROTOCOL|SERIAL_CRC"``."""
    names = [bit.name for bit in ErrorBit if bits & bit and bit.name]
    return "|".join(names) if names else "none"


def _check_channel(channel: int) -> None:
    if not 0 <= channel <= MAX_CHANNEL:
        raise ValueError(f"Maestro channel must be 0..{MAX_CHANNEL}, got {channel}")


def _split14(value: int, what: str) -> bytes:
    if not 0 <= value <= MAX_14BIT:
        raise ValueError(f"{what} must be 0..{MAX_14BIT}, got {value}")
    return bytes([value & 0x7F, (value >> 7) & 0x7F])


def set_target(channel: int, target_qus: int) -> bytes:
    """Set Target: pulse width in quarter-microseconds (0 stops the pulses)."""
    _check_channel(channel)
    return bytes([Command.SET_TARGET, channel]) + _split14(target_qus, "target (quarter-us)")


def set_speed(channel: int, speed: int) -> bytes:
    """Set Speed in (0.25 us)/(10 ms); 0 = unlimited."""
    _check_channel(channel)
    return bytes([Command.SET_SPEED, channel]) + _split14(speed, "speed")


def set_acceleration(channel: int, acceleration: int) -> bytes:
    """Set Acceleration in (0.25 us)/(10 ms)/(80 ms), 0..255; 0 = unlimited."""
    _check_channel(channel)
    if not 0 <= acceleration <= 255:
        raise ValueError(f"acceleration must be 0..255, got {acceleration}")
    return bytes([Command.SET_ACCELERATION, channel]) + _split14(acceleration, "acceleration")


def get_position(channel: int) -> bytes:
    """Get Position: the reply is the current (ramped) commanded pulse, 2 bytes LE."""
    _check_channel(channel)
    return bytes([Command.GET_POSITION, channel])


def get_moving_state() -> bytes:
    """Get Moving State: reply 1 byte (1 while any output ramps towards its target)."""
    return bytes([Command.GET_MOVING_STATE])


def get_errors() -> bytes:
    """Get Errors: reply 2 bytes LE; reading clears the register."""
    return bytes([Command.GET_ERRORS])


def go_home() -> bytes:
    """Go Home: every channel goes to its configured home (or off) setting."""
    return bytes([Command.GO_HOME])


def decode_u16(reply: bytes) -> int:
    """A 2-byte little-endian reply (position or error register)."""
    if len(reply) != 2:
        raise ValueError(f"expected a 2-byte reply, got {len(reply)} bytes")
    return reply[0] | (reply[1] << 8)


def join14(low: int, high: int) -> int:
    """Inverse of the 7-bit split of a data value."""
    return (low & 0x7F) | ((high & 0x7F) << 7)


@dataclass(frozen=True)
class Decoded:
    """One command parsed from a byte stream (for fake peers): command byte and data bytes."""

    command: int
    data: bytes

    @property
    def channel(self) -> int:
        """The channel byte of channel commands."""
        return self.data[0]

    @property
    def value(self) -> int:
        """The 14-bit value of Set Target / Speed / Acceleration."""
        return join14(self.data[1], self.data[2])


class CommandDecoder:
    """Incremental parser of compact-protocol commands (what a Maestro does with its input).

    ``feed`` returns complete commands; bytes that break the protocol (a data byte where a
    command is expected, an unknown command, a command byte inside data) are counted in
    ``protocol_errors`` as the Maestro's serial-protocol error bit would be set.
    """

    def __init__(self) -> None:
        self._command: int | None = None
        self._data = bytearray()
        self.protocol_errors = 0

    def feed(self, data: bytes) -> list[Decoded]:
        """Parses ``data``; returns the commands it completes."""
        out: list[Decoded] = []
        for byte in data:
            if self._command is None:
                if byte not in DATA_BYTES:
                    self.protocol_errors += 1
                    continue
                self._command = byte
                self._data.clear()
            elif byte & 0x80:
                self.protocol_errors += 1
                self._command = byte if byte in DATA_BYTES else None
                self._data.clear()
                if self._command is None:
                    continue
            else:
                self._data.append(byte)
            if self._command is not None and len(self._data) == DATA_BYTES[self._command]:
                out.append(Decoded(self._command, bytes(self._data)))
                self._command = None
        return out
