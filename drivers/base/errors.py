"""The typed device faults; every one is a :class:`bt_gripper.fields.DeviceError`."""

from __future__ import annotations

from typing import Any

from bt_gripper.fields import DeviceError

__all__ = [
    "DeviceDisconnectedError",
    "DeviceError",
    "DeviceTimeoutError",
    "EmergencyStopError",
    "ImplausibleReadingError",
    "ProtectiveStopError",
    "SafetyLimitError",
    "StaleSensorError",
]


class DeviceDisconnectedError(DeviceError):
    """The link to the device is gone (TCP reset, serial port vanished, camera unplugged)."""


class DeviceTimeoutError(DeviceError):
    """The device did not answer within its deadline."""


class ProtectiveStopError(DeviceError):
    """The arm is in a protective stop; it must be unlocked before it moves again."""


class EmergencyStopError(DeviceError):
    """An emergency stop is active."""


class StaleSensorError(DeviceError):
    """The sensor's newest sample is older than its allowed age (stalled stream)."""


class ImplausibleReadingError(DeviceError):
    """The device reported a value that cannot be right (NaN, infinity, out of its range, or
    bytes that do not parse): never passed on as a reading."""


class SafetyLimitError(DeviceError):
    """A command was refused by the safety layer; it never reached the device.

    Attributes:
        limit: dotted config key of the limit, e.g. ``"limits.gripper.width_mm"``.
        value: the offending value as commanded.
        allowed: the allowed range as text, e.g. ``"[0, 68]"``.
    """

    def __init__(self, device: str, limit: str, value: Any, allowed: str,
                 message: str | None = None) -> None:
        self.limit = limit
        self.value = value
        self.allowed = allowed
        text = message or f"{limit}: {value!r} is outside {allowed}"
        super().__init__(device, text)
