"""Configuration of the UR5e driver (``real.arm`` in configs/hardware.yaml)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from drivers.base import ConfigFieldError, FieldReader

# ur_rtde 1.6.5 RTDEControlInterface flags, by the names used in the config.
CONTROL_FLAGS = {
    "UPLOAD_SCRIPT": 1,
    "USE_EXT_UR_CAP": 2,
    "VERBOSE": 4,
    "UPPER_RANGE_REGISTERS": 8,
    "NO_WAIT": 16,
    "CUSTOM_SCRIPT": 32,
    "NO_EXT_FT": 64,
    "DISABLE_REMOTE_CONTROL_CHECK": 128,
}
# What the driver reads; an explicit subscription keeps the RTDE recipe small.
DEFAULT_RECEIVE_VARIABLES = (
    "timestamp", "actual_q", "actual_TCP_pose", "actual_TCP_speed", "actual_TCP_force",
    "robot_mode", "safety_mode", "safety_status_bits", "runtime_state",
)


@dataclass(frozen=True)
class UR5eConfig:
    """Everything the arm driver needs; see configs/hardware.yaml for each field."""

    host: str
    rtde: str = "ur_rtde"  # "ur_rtde" (the real library) or "standin" (drivers.fakes)
    frequency_hz: float = -1.0
    control_flags: tuple[str, ...] = ("UPLOAD_SCRIPT",)
    receive_variables: tuple[str, ...] = DEFAULT_RECEIVE_VARIABLES
    connect_timeout_s: float = 10.0
    stale_after_s: float = 0.1
    reconnect_attempts: int = 3
    reconnect_interval_s: float = 1.0
    stop_decel_mm_s2: float = 1000.0
    stop_decel_deg_s2: float = 120.0
    moving_speed_mm_s: float = 1.0

    FIELDS = ("host", "rtde", "frequency_hz", "control_flags", "receive_variables",
              "connect_timeout_s", "stale_after_s", "reconnect_attempts",
              "reconnect_interval_s", "stop_decel_mm_s2", "stop_decel_deg_s2",
              "moving_speed_mm_s")

    @property
    def flags_value(self) -> int:
        """The control flags as ur_rtde's bit mask."""
        value = 0
        for name in self.control_flags:
            value |= CONTROL_FLAGS[name]
        return value

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any] | None,
                     key: str = "real.arm") -> UR5eConfig:
        """Parses the section; raises ConfigFieldError naming the dotted key on bad values."""
        s = FieldReader(mapping, key)
        s.reject_unknown(cls.FIELDS)
        d = cls(host="")
        frequency = s.number("frequency_hz", d.frequency_hz)
        if frequency != -1.0 and not 0 < frequency <= 500:
            raise ConfigFieldError(s.key("frequency_hz"),
                                    f"expected -1 (auto) or a rate in (0, 500], got {frequency}")
        return cls(
            host=s.string("host"),
            rtde=s.choice("rtde", ("ur_rtde", "standin"), d.rtde),
            frequency_hz=frequency,
            control_flags=_names(s, "control_flags", d.control_flags, CONTROL_FLAGS),
            receive_variables=_names(s, "receive_variables", d.receive_variables, None),
            connect_timeout_s=s.number("connect_timeout_s", d.connect_timeout_s, gt=0),
            stale_after_s=s.number("stale_after_s", d.stale_after_s, gt=0),
            reconnect_attempts=s.integer("reconnect_attempts", d.reconnect_attempts, ge=0,
                                         le=100),
            reconnect_interval_s=s.number("reconnect_interval_s", d.reconnect_interval_s, gt=0),
            stop_decel_mm_s2=s.number("stop_decel_mm_s2", d.stop_decel_mm_s2, gt=0,
                                      le=150_000),
            stop_decel_deg_s2=s.number("stop_decel_deg_s2", d.stop_decel_deg_s2, gt=0,
                                       le=2291),
            moving_speed_mm_s=s.number("moving_speed_mm_s", d.moving_speed_mm_s, gt=0),
        )


def _names(s: FieldReader, name: str, default: tuple[str, ...],
           allowed: Mapping[str, int] | None) -> tuple[str, ...]:
    value = s.mapping.get(name)
    if value is None:
        return default
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigFieldError(s.key(name), f"expected a list of names, got {value!r}")
    for i, item in enumerate(value):
        if allowed is not None and item not in allowed:
            raise ConfigFieldError(f"{s.key(name)}[{i}]",
                                    f"expected one of {', '.join(allowed)}, got {item!r}")
    return tuple(value)
