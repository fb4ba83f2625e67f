"""Typed errors of the WSG driver (all are drivers.base.DeviceError subclasses)."""

from __future__ import annotations

from drivers.base import DeviceError
from drivers.wsg.protocol import command_name, status_name


class WsgStatusError(DeviceError):
    """The gripper answered a command with an error status (e.g. E_AXIS_BLOCKED)."""

    def __init__(self, device: str, command_id: int, status: int, detail: str = "") -> None:
        self.command_id = command_id
        self.status = status
        text = f"{command_name(command_id)} answered {status_name(status)} ({status})"
        super().__init__(device, f"{text}: {detail}" if detail else text)


class WsgProtocolError(DeviceError):
    """A frame from the gripper was corrupt (bad CRC) or its payload was malformed."""
