"""Command-level API of the WSG: one method per command, status checked, values decoded.

Blocking calls with deadlines (each waits at most the link's I/O timeout, motions their
motion timeout); the non-blocking gripper driver (drivers.wsg.driver) runs them on its own
thread.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import TypeVar

from drivers.wsg import protocol as p
from drivers.wsg.errors import WsgProtocolError, WsgStatusError
from drivers.wsg.link import WsgLink
from drivers.wsg.protocol import CommandId, Frame, Status

T = TypeVar("T")


class WsgClient:
    """Wraps a :class:`WsgLink` with the command set of the WSG 32 / WSG 50."""

    def __init__(self, link: WsgLink, *, motion_timeout_s: float = 10.0) -> None:
        self.link = link
        self.motion_timeout_s = motion_timeout_s

    @property
    def device(self) -> str:
        """Device name used in errors."""
        return self.link.device

    # ------------------------------------------------------------------ helpers

    def checked(self, frame: Frame, *, allow: frozenset[int] = frozenset()) -> Frame:
        """Returns ``frame`` if its status is E_SUCCESS (or in ``allow``), else raises."""
        try:
            status = frame.status
        except ValueError as exc:
            raise WsgProtocolError(self.device, str(exc)) from exc
        if status != Status.E_SUCCESS and status not in allow:
            raise WsgStatusError(self.device, frame.command_id, status)
        return frame

    def command(self, command_id: int, payload: bytes = b"") -> bytes:
        """Sends a one-answer command; returns its values after a successful status."""
        return self.checked(self.link.request(command_id, payload)).values

    def _value(self, command_id: int, payload: bytes, parse: Callable[[bytes], T],
               what: str) -> T:
        values = self.command(command_id, payload)
        try:
            return parse(values)
        except (ValueError, struct.error) as exc:
            raise WsgProtocolError(self.device, f"{what}: {exc}") from exc

    # ------------------------------------------------------------------ motions (two-stage)

    def start_motion(self, command_id: int, payload: bytes) -> bool:
        """Sends a motion command and reads its first answer.

        Returns True if the motion is running (E_CMD_PENDING: the final answer follows), False
        if the gripper answered with a final E_SUCCESS straight away. Raises WsgStatusError
        otherwise (E_ALREADY_RUNNING, E_ACCESS_DENIED in FAST STOP, ...).
        """
        frame = self.checked(self.link.request(command_id, payload),
                             allow=frozenset({Status.E_CMD_PENDING}))
        return frame.status == Status.E_CMD_PENDING

    def wait_motion(self, command_id: int, *, timeout_s: float | None = None) -> Status | int:
        """Waits for a motion's final answer and returns its status (not raised: E_AXIS_BLOCKED
        or E_CMD_ABORTED are outcomes the caller interprets)."""
        deadline_s = self.motion_timeout_s if timeout_s is None else timeout_s
        while True:
            frame = self.link.wait(command_id, timeout_s=deadline_s)
            try:
                status = frame.status
            except ValueError as exc:
                raise WsgProtocolError(self.device, str(exc)) from exc
            if status != Status.E_CMD_PENDING:
                try:
                    return Status(status)
                except ValueError:
                    return status

    def run_motion(self, command_id: int, payload: bytes) -> Status | int:
        """Starts a motion and waits for its end; returns the final status."""
        if not self.start_motion(command_id, payload):
            return Status.E_SUCCESS
        return self.wait_motion(command_id)

    def homing(self, direction: p.HomingDirection = p.HomingDirection.DEFAULT) -> Status | int:
        """Runs a homing (blocking) and returns the final status."""
        return self.run_motion(CommandId.HOMING, p.homing_payload(direction))

    def move(self, width_mm: float, speed_mm_s: float, *,
             stop_on_block: bool = True) -> Status | int:
        """Moves to an absolute width (blocking) and returns the final status."""
        return self.run_motion(CommandId.MOVE,
                               p.move_payload(width_mm, speed_mm_s, stop_on_block=stop_on_block))

    def grasp(self, width_mm: float, speed_mm_s: float) -> Status | int:
        """Grasps a part of nominal width (blocking); E_CMD_FAILED means no part was found."""
        return self.run_motion(CommandId.GRASP, p.grasp_payload(width_mm, speed_mm_s))

    def release(self, width_mm: float, speed_mm_s: float) -> Status | int:
        """Releases to an opening width (blocking) and returns the final status."""
        return self.run_motion(CommandId.RELEASE, p.release_payload(width_mm, speed_mm_s))

    # ------------------------------------------------------------------ one-answer commands

    def loop(self, data: bytes) -> bytes:
        """Echo test: returns what the gripper sent back."""
        return self.command(CommandId.LOOP, data)

    def stop(self) -> None:
        """Stops the current motion (its final answer becomes E_CMD_ABORTED)."""
        self.command(CommandId.STOP)

    def fast_stop(self) -> None:
        """Issues a FAST STOP: motions are refused until :meth:`ack_fast_stop`."""
        self.command(CommandId.FAST_STOP)

    def ack_fast_stop(self) -> None:
        """Acknowledges a FAST STOP or fault state."""
        self.command(CommandId.ACK_FAST_STOP, p.ACK_FAST_STOP_PAYLOAD)

    def announce_disconnect(self) -> None:
        """Tells the gripper the link will close, so it does not enter FAST STOP."""
        self.command(CommandId.DISCONNECT)

    def set_acceleration(self, accel_mm_s2: float) -> None:
        """Sets the motion acceleration."""
        self.command(CommandId.SET_ACCELERATION, p.f32(accel_mm_s2))

    def get_acceleration(self) -> float:
        """Reads the motion acceleration in mm/s^2."""
        return self._value(CommandId.GET_ACCELERATION, b"", p.parse_f32, "acceleration")

    def set_force_limit(self, force_n: float) -> None:
        """Sets the grasping force limit."""
        self.command(CommandId.SET_FORCE_LIMIT, p.f32(force_n))

    def get_force_limit(self) -> float:
        """Reads the grasping force limit in N."""
        return self._value(CommandId.GET_FORCE_LIMIT, b"", p.parse_f32, "force limit")

    def set_soft_limits(self, minus_mm: float, plus_mm: float) -> None:
        """Sets software limits of the finger travel."""
        self.command(CommandId.SET_SOFT_LIMITS, struct.pack("<ff", minus_mm, plus_mm))

    def get_soft_limits(self) -> tuple[float, float]:
        """Reads the software limits (minus, plus) in mm."""
        def parse(values: bytes) -> tuple[float, float]:
            minus, plus = struct.unpack_from("<ff", values)
            return float(minus), float(plus)

        return self._value(CommandId.GET_SOFT_LIMITS, b"", parse, "soft limits")

    def clear_soft_limits(self) -> None:
        """Removes the software limits."""
        self.command(CommandId.CLEAR_SOFT_LIMITS)

    def set_overdrive(self, enabled: bool) -> None:
        """Switches overdrive mode (forces above the nominal force) on or off."""
        self.command(CommandId.OVERDRIVE_MODE, bytes([0x01 if enabled else 0x00]))

    def grasp_statistics(self, *, reset: bool = False) -> p.GraspStatistics:
        """Reads (and optionally resets) the grasping statistics."""
        return self._value(CommandId.GET_GRASP_STATISTICS, bytes([0x01 if reset else 0x00]),
                           p.parse_grasp_statistics, "grasp statistics")

    def set_device_tag(self, tag: str) -> None:
        """Stores an ASCII tag on the gripper."""
        self.command(CommandId.SET_DEVICE_TAG, tag.encode("ascii"))

    def get_device_tag(self) -> str:
        """Reads the ASCII device tag."""
        return self.command(CommandId.GET_DEVICE_TAG).decode("ascii", errors="replace")

    def tare_force(self) -> None:
        """Zeroes the force sensor."""
        self.command(CommandId.TARE_FORCE)

    def get_system_state(self) -> p.SystemFlag:
        """Reads the system-state flags once."""
        return self._value(CommandId.GET_SYSTEM_STATE, p.getter_payload(0),
                           p.parse_system_state, "system state")

    def get_grasp_state(self) -> p.GraspState:
        """Reads the grasping state once."""
        return self._value(CommandId.GET_GRASP_STATE, p.getter_payload(0),
                           p.parse_grasp_state, "grasp state")

    def get_width(self) -> float:
        """Reads the opening width in mm once."""
        return self._value(CommandId.GET_WIDTH, p.getter_payload(0), p.parse_f32, "width")

    def get_speed(self) -> float:
        """Reads the finger speed in mm/s once."""
        return self._value(CommandId.GET_SPEED, p.getter_payload(0), p.parse_f32, "speed")

    def get_force(self) -> float:
        """Reads the grasping force in N once."""
        return self._value(CommandId.GET_FORCE, p.getter_payload(0), p.parse_f32, "force")

    def get_temperature_c(self) -> float:
        """Reads the temperature (int16 in 0.1 degC, unverified on hardware)."""
        values = self.command(CommandId.GET_TEMPERATURE)
        if len(values) < 2:
            raise WsgProtocolError(self.device, f"temperature: expected 2 bytes, got {len(values)}")
        return int.from_bytes(values[:2], "little", signed=True) / 10.0

    def system_info(self) -> p.SystemInfo:
        """Reads device type, hardware revision, firmware version and serial number."""
        return self._value(CommandId.GET_SYSTEM_INFO, b"", p.parse_system_info, "system info")

    def system_limits(self) -> p.SystemLimits:
        """Reads the physical limits (stroke, speeds, accelerations, forces)."""
        return self._value(CommandId.GET_SYSTEM_LIMITS, b"",
                           p.parse_system_limits, "system limits")

    def start_updates(self, command_id: int, period_ms: int) -> None:
        """Asks for a periodic update of a 0x40-0x45 getter every ``period_ms``."""
        if command_id not in p.AUTO_UPDATE_COMMANDS:
            raise ValueError(f"{p.command_name(command_id)} has no periodic updates")
        self.command(command_id, p.getter_payload(period_ms))

    def stop_updates(self, command_id: int) -> None:
        """Ends a periodic update (the answer to the request may interleave with pushes)."""
        self.link.send(command_id, p.getter_payload(0))

    # ------------------------------------------------------------------ gripper-side script

    def script_call(self, command_id: int, width_mm: float = 0.0,
                    speed_mm_s: float = 0.0) -> p.ScriptReading:
        """Calls a custom command of the gripper-side script and decodes its 23-byte reply.

        Raises WsgStatusError (E_CMD_UNKNOWN) if no script registered ``command_id``.
        """
        values = self.command(command_id, p.script_position_payload(width_mm, speed_mm_s))
        try:
            return p.parse_script_reply(values)
        except ValueError as exc:
            raise WsgProtocolError(self.device, str(exc)) from exc
