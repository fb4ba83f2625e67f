"""Wire encoding of the Weiss WSG binary command interface (pure: no sockets, no threads).

A frame in either direction is ``AA AA AA | id (u8) | length (u16 LE) | payload | CRC16 (u16 LE)``;
the CRC covers the preamble too. A response payload starts with a ``u16`` status code followed by
the command's return values. Every number is little-endian; floats are IEEE-754 float32.
Source of the facts: Weiss Robotics' "WSG Command Set Reference Manual" (frames, CRC, Appendix D).
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass

# The device layer's GraspState uses the gripper's own 0x41 codes; one table, not two.
from drivers.base import GraspState

PREAMBLE = b"\xaa\xaa\xaa"
HEADER_SIZE = 6  # preamble + id + u16 length
CRC_SIZE = 2
# No command of the set carries more than a few hundred bytes (loop echo <= 256); a larger
# length field means we locked onto garbage, so the decoder resyncs instead of waiting for it.
MAX_PAYLOAD_SIZE = 1024


class CommandId(enum.IntEnum):
    """Command ids of the WSG command set (responses carry the id of their request)."""

    LOOP = 0x06
    DISCONNECT = 0x07
    HOMING = 0x20
    MOVE = 0x21
    STOP = 0x22
    FAST_STOP = 0x23
    ACK_FAST_STOP = 0x24
    GRASP = 0x25
    RELEASE = 0x26
    SET_ACCELERATION = 0x30
    GET_ACCELERATION = 0x31
    SET_FORCE_LIMIT = 0x32
    GET_FORCE_LIMIT = 0x33
    SET_SOFT_LIMITS = 0x34
    GET_SOFT_LIMITS = 0x35
    CLEAR_SOFT_LIMITS = 0x36
    OVERDRIVE_MODE = 0x37
    TARE_FORCE = 0x38
    GET_SYSTEM_STATE = 0x40
    GET_GRASP_STATE = 0x41
    GET_GRASP_STATISTICS = 0x42
    GET_WIDTH = 0x43
    GET_SPEED = 0x44
    GET_FORCE = 0x45
    GET_TEMPERATURE = 0x46
    GET_SYSTEM_INFO = 0x50
    SET_DEVICE_TAG = 0x51
    GET_DEVICE_TAG = 0x52
    GET_SYSTEM_LIMITS = 0x53


# Motion commands answer twice: E_CMD_PENDING at once, then the final status when motion ends.
MOTION_COMMANDS: frozenset[int] = frozenset(
    {CommandId.HOMING, CommandId.MOVE, CommandId.GRASP, CommandId.RELEASE}
)
# Getters that accept the (flags, period_ms) payload and can push periodic updates.
AUTO_UPDATE_COMMANDS: frozenset[int] = frozenset(
    {
        CommandId.GET_SYSTEM_STATE,
        CommandId.GET_GRASP_STATE,
        CommandId.GET_WIDTH,
        CommandId.GET_SPEED,
        CommandId.GET_FORCE,
    }
)

# Default ids the gripper-side Lua script registers (nalt cmd_measure.lua); configurable.
DEFAULT_SCRIPT_MEASURE_ID = 0xB0
DEFAULT_SCRIPT_POSITION_ID = 0xB1


class Status(enum.IntEnum):
    """Status codes (u16) leading every response payload."""

    E_SUCCESS = 0
    E_NOT_AVAILABLE = 1
    E_NO_SENSOR = 2
    E_NOT_INITIALIZED = 3
    E_ALREADY_RUNNING = 4
    E_FEATURE_NOT_SUPPORTED = 5
    E_INCONSISTENT_DATA = 6
    E_TIMEOUT = 7
    E_READ_ERROR = 8
    E_WRITE_ERROR = 9
    E_INSUFFICIENT_RESOURCES = 10
    E_CHECKSUM_ERROR = 11
    E_NO_PARAM_EXPECTED = 12
    E_NOT_ENOUGH_PARAMS = 13
    E_CMD_UNKNOWN = 14
    E_CMD_FORMAT_ERROR = 15
    E_ACCESS_DENIED = 16
    E_ALREADY_OPEN = 17
    E_CMD_FAILED = 18
    E_CMD_ABORTED = 19
    E_INVALID_HANDLE = 20
    E_NOT_FOUND = 21
    E_NOT_OPEN = 22
    E_IO_ERROR = 23
    E_INVALID_PARAMETER = 24
    E_INDEX_OUT_OF_BOUNDS = 25
    E_CMD_PENDING = 26
    E_OVERRUN = 27
    E_RANGE_ERROR = 28
    E_AXIS_BLOCKED = 29
    E_FILE_EXISTS = 30


class SystemFlag(enum.IntFlag):
    """System-state flags (0x40, u32)."""

    REFERENCED = 1 << 0
    MOVING = 1 << 1
    BLOCKED_MINUS = 1 << 2
    BLOCKED_PLUS = 1 << 3
    SOFT_LIMIT_MINUS = 1 << 4
    SOFT_LIMIT_PLUS = 1 << 5
    AXIS_STOPPED = 1 << 6
    TARGET_POS_REACHED = 1 << 7
    OVERDRIVE_MODE = 1 << 8
    FAST_STOP = 1 << 12
    TEMP_WARNING = 1 << 13
    TEMP_FAULT = 1 << 14
    POWER_FAULT = 1 << 15
    CURRENT_FAULT = 1 << 16
    FINGER_FAULT = 1 << 17
    CMD_FAILURE = 1 << 18
    SCRIPT_RUNNING = 1 << 19
    SCRIPT_FAILURE = 1 << 20


def flag_names(flags: int) -> str:
    """The set system-state flags by name, e.g. ``"REFERENCED|AXIS_STOPPED"``."""
    names = [flag.name for flag in SystemFlag if flags & flag and flag.name]
    return "|".join(names) if names else "none"


class HomingDirection(enum.IntEnum):
    """Direction byte of the homing command."""

    DEFAULT = 0
    POSITIVE = 1
    NEGATIVE = 2


MOVE_FLAG_RELATIVE = 0x01
MOVE_FLAG_STOP_ON_BLOCK = 0x02
ACK_FAST_STOP_PAYLOAD = b"ack"


def command_name(command_id: int) -> str:
    """Readable name of a command id, also for ids outside the table (script ids)."""
    try:
        return CommandId(command_id).name
    except ValueError:
        return f"command 0x{command_id:02X}"


def status_name(code: int) -> str:
    """Readable name of a status code, also for codes outside the table."""
    try:
        return Status(code).name
    except ValueError:
        return f"status {code}"


# ---------------------------------------------------------------------------------------------
# CRC16: the CCITT MSB-first table for polynomial 0x1021, but applied with the reflected update
# rule, init 0xFFFF, no final xor. Weiss says it is "NOT according to CCITT standard", and it
# matches no catalogue preset, so it is written out here rather than taken from a CRC library.


def _make_crc_table() -> tuple[int, ...]:
    table = []
    for index in range(256):
        crc = index << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


CRC_TABLE = _make_crc_table()
CRC_INIT = 0xFFFF


def crc16(data: bytes | bytearray | memoryview, crc: int = CRC_INIT) -> int:
    """The WSG CRC16 of ``data``, continuing from ``crc``; over a frame with its CRC it is 0."""
    table = CRC_TABLE
    for byte in bytes(data):
        crc = table[(crc ^ byte) & 0xFF] ^ (crc >> 8)
    return crc


# ---------------------------------------------------------------------------------------------
# Frames


@dataclass(frozen=True)
class Frame:
    """One decoded frame: its command id and raw payload (for responses: status + values)."""

    command_id: int
    payload: bytes

    @property
    def status(self) -> int:
        """The leading u16 status of a response payload."""
        if len(self.payload) < 2:
            raise ValueError(
                f"response to 0x{self.command_id:02X} has {len(self.payload)} payload bytes, "
                "expected at least 2 (status)"
            )
        return int.from_bytes(self.payload[:2], "little")

    @property
    def values(self) -> bytes:
        """The return values after the status."""
        return self.payload[2:]


@dataclass(frozen=True)
class CorruptFrame:
    """A frame whose CRC did not match; ``command_id`` is the header's id (may itself be bad)."""

    command_id: int
    raw: bytes


def encode_frame(command_id: int, payload: bytes = b"") -> bytes:
    """Encode one frame (request or response) with preamble, LE length and CRC."""
    if not 0 <= command_id <= 0xFF:
        raise ValueError(f"command id must be 0..255, got {command_id}")
    if len(payload) > 0xFFFF:
        raise ValueError(f"payload of {len(payload)} bytes exceeds the u16 length field")
    body = PREAMBLE + bytes([command_id]) + struct.pack("<H", len(payload)) + bytes(payload)
    return body + struct.pack("<H", crc16(body))


def encode_response(command_id: int, status: int, values: bytes = b"") -> bytes:
    """Encode a response frame (``status`` then ``values``), as the gripper sends it."""
    return encode_frame(command_id, struct.pack("<H", status) + values)


class FrameDecoder:
    """Incremental decoder for a byte stream: feed bytes, get complete frames.

    It hunts for the preamble, so garbage before a frame is skipped. A frame with a bad CRC (or an
    implausible length) is reported once and decoding resumes one byte after its start, which
    resynchronises on the next real preamble even if the corrupt header lied about the length.
    """

    def __init__(self, max_payload_size: int = MAX_PAYLOAD_SIZE) -> None:
        self._buffer = bytearray()
        self._max_payload_size = max_payload_size
        self.discarded_bytes = 0

    def feed(self, data: bytes) -> list[Frame | CorruptFrame]:
        """Append ``data``; return every frame (good or corrupt) completed by it, in order."""
        self._buffer += data
        out: list[Frame | CorruptFrame] = []
        buf = self._buffer
        while True:
            start = buf.find(PREAMBLE)
            if start < 0:
                # Keep a possible partial preamble at the tail.
                keep = 2 if buf.endswith(b"\xaa\xaa") else 1 if buf.endswith(b"\xaa") else 0
                self._drop(len(buf) - keep)
                break
            if start:
                self._drop(start)
            if len(buf) < HEADER_SIZE:
                break
            if buf[3] == 0xAA:
                # A longer run of 0xAA: no command uses id 0xAA, so the preamble starts later.
                self._drop(1)
                continue
            length = int.from_bytes(buf[4:6], "little")
            if length > self._max_payload_size:
                out.append(CorruptFrame(buf[3], bytes(buf[:HEADER_SIZE])))
                self._drop(1)
                continue
            total = HEADER_SIZE + length + CRC_SIZE
            if len(buf) < total:
                break
            raw = bytes(buf[:total])
            if crc16(raw) != 0:
                out.append(CorruptFrame(raw[3], raw))
                self._drop(1)
                continue
            out.append(Frame(raw[3], raw[HEADER_SIZE : HEADER_SIZE + length]))
            del buf[:total]
        return out

    def _drop(self, count: int) -> None:
        if count > 0:
            del self._buffer[:count]
            self.discarded_bytes += count

    def reset(self) -> None:
        """Forget buffered bytes (after a reconnect)."""
        self._buffer.clear()


# ---------------------------------------------------------------------------------------------
# Request payloads


def f32(value: float) -> bytes:
    """One little-endian float32."""
    return struct.pack("<f", value)


def homing_payload(direction: HomingDirection = HomingDirection.DEFAULT) -> bytes:
    """Payload of 0x20 homing."""
    return bytes([int(direction)])


def move_payload(
    width_mm: float, speed_mm_s: float, *, relative: bool = False, stop_on_block: bool = True
) -> bytes:
    """Payload of 0x21 pre-position: flags, width, speed (9 bytes)."""
    flags = (MOVE_FLAG_RELATIVE if relative else 0) | (
        MOVE_FLAG_STOP_ON_BLOCK if stop_on_block else 0
    )
    return bytes([flags]) + struct.pack("<ff", width_mm, speed_mm_s)


def grasp_payload(width_mm: float, speed_mm_s: float) -> bytes:
    """Payload of 0x25 grasp (nominal part width, speed); force comes from 0x32."""
    return struct.pack("<ff", width_mm, speed_mm_s)


def release_payload(width_mm: float, speed_mm_s: float) -> bytes:
    """Payload of 0x26 release (opening width, speed)."""
    return struct.pack("<ff", width_mm, speed_mm_s)


def getter_payload(period_ms: int = 0, *, on_change_only: bool = False) -> bytes:
    """Payload of the 0x40-0x45 getters: period 0 answers once, > 0 pushes every period."""
    if not 0 <= period_ms <= 0xFFFF:
        raise ValueError(f"update period must be 0..65535 ms, got {period_ms}")
    flags = (0x01 if period_ms else 0) | (0x02 if on_change_only and period_ms else 0)
    return bytes([flags]) + struct.pack("<H", period_ms)


def script_position_payload(width_mm: float, speed_mm_s: float) -> bytes:
    """Payload of the script's position goal / measure commands: u8 0, f32 width, f32 speed."""
    return b"\x00" + struct.pack("<ff", width_mm, speed_mm_s)


# ---------------------------------------------------------------------------------------------
# Response values


def parse_f32(values: bytes, *, what: str = "value") -> float:
    """The single float32 of a getter's response."""
    if len(values) < 4:
        raise ValueError(f"{what}: expected 4 bytes, got {len(values)}")
    return struct.unpack_from("<f", values)[0]


def parse_system_state(values: bytes) -> SystemFlag:
    """The u32 flags of 0x40."""
    if len(values) < 4:
        raise ValueError(f"system state: expected 4 bytes, got {len(values)}")
    return SystemFlag(int.from_bytes(values[:4], "little"))


def parse_grasp_state(values: bytes) -> GraspState:
    """The u8 state of 0x41 (unknown codes map to ERROR rather than crashing the reader)."""
    if len(values) < 1:
        raise ValueError("grasp state: expected 1 byte, got 0")
    try:
        return GraspState(values[0])
    except ValueError:
        return GraspState.ERROR


@dataclass(frozen=True)
class GraspStatistics:
    """0x42: grasps in total, with no part found, with the part lost (sizes unverified)."""

    total: int
    no_part: int
    lost_part: int


def parse_grasp_statistics(values: bytes) -> GraspStatistics:
    """Decode 0x42's return values (u32, u16, u16)."""
    if len(values) < 8:
        raise ValueError(f"grasp statistics: expected 8 bytes, got {len(values)}")
    return GraspStatistics(*struct.unpack_from("<IHH", values))


def encode_grasp_statistics(stats: GraspStatistics) -> bytes:
    """Return values of 0x42 (for the fake peer)."""
    return struct.pack("<IHH", stats.total, stats.no_part, stats.lost_part)


@dataclass(frozen=True)
class SystemInfo:
    """0x50: device type, hardware revision, firmware version (raw u16), serial number."""

    device_type: int
    hardware_revision: int
    firmware_version_raw: int
    serial_number: int

    @property
    def device_name(self) -> str:
        """Name of the device type (common.h: 2 = WSG50, 3 = WSG32)."""
        names = {0: "UNKNOWN", 1: "DSACON32", 2: "WSG50", 3: "WSG32", 4: "KMS40"}
        return names.get(self.device_type, f"type {self.device_type}")

    @property
    def firmware_version(self) -> str:
        """Firmware version, read as one nibble per part (unverified on hardware)."""
        raw = self.firmware_version_raw
        return f"{raw >> 12}.{(raw >> 8) & 0xF}.{(raw >> 4) & 0xF}.{raw & 0xF}"


def parse_system_info(values: bytes) -> SystemInfo:
    """Decode 0x50's return values (8 bytes)."""
    if len(values) < 8:
        raise ValueError(f"system info: expected 8 bytes, got {len(values)}")
    device_type, hw_rev, fw, serial = struct.unpack_from("<BBHI", values)
    return SystemInfo(device_type, hw_rev, fw, serial)


def encode_system_info(info: SystemInfo) -> bytes:
    """Return values of 0x50 (for the fake peer)."""
    return struct.pack(
        "<BBHI",
        info.device_type,
        info.hardware_revision,
        info.firmware_version_raw,
        info.serial_number,
    )


@dataclass(frozen=True)
class SystemLimits:
    """0x53: physical limits of the gripper, read at connect time."""

    stroke_mm: float
    min_speed_mm_s: float
    max_speed_mm_s: float
    min_accel_mm_s2: float
    max_accel_mm_s2: float
    min_force_n: float
    nominal_force_n: float
    overdrive_force_n: float


def parse_system_limits(values: bytes) -> SystemLimits:
    """Decode 0x53's eight float32."""
    if len(values) < 32:
        raise ValueError(f"system limits: expected 32 bytes, got {len(values)}")
    return SystemLimits(*struct.unpack_from("<8f", values))


def encode_system_limits(limits: SystemLimits) -> bytes:
    """Return values of 0x53 (for the fake peer)."""
    return struct.pack(
        "<8f",
        limits.stroke_mm,
        limits.min_speed_mm_s,
        limits.max_speed_mm_s,
        limits.min_accel_mm_s2,
        limits.max_accel_mm_s2,
        limits.min_force_n,
        limits.nominal_force_n,
        limits.overdrive_force_n,
    )


@dataclass(frozen=True)
class ScriptReading:
    """Reply of the gripper-side script: low byte of the state flags, then five float32."""

    state_low_byte: int
    width_mm: float
    speed_mm_s: float
    force_n: float
    finger0_force_n: float
    finger1_force_n: float

    @property
    def moving(self) -> bool:
        """The script reports motion in bit 1 of the flags byte."""
        return bool(self.state_low_byte & SystemFlag.MOVING)


SCRIPT_REPLY_SIZE = 21  # after the status: u8 + 5 x f32 (payload 23 bytes in total)


def parse_script_reply(values: bytes) -> ScriptReading:
    """Decode the script reply's values."""
    if len(values) != SCRIPT_REPLY_SIZE:
        raise ValueError(
            f"script reply: expected {SCRIPT_REPLY_SIZE} bytes after status, got {len(values)}"
        )
    return ScriptReading(values[0], *struct.unpack_from("<5f", values, 1))


def encode_script_reply(reading: ScriptReading) -> bytes:
    """Return values of a script reply (for the fake peer)."""
    return bytes([reading.state_low_byte & 0xFF]) + struct.pack(
        "<5f",
        reading.width_mm,
        reading.speed_mm_s,
        reading.force_n,
        reading.finger0_force_n,
        reading.finger1_force_n,
    )
