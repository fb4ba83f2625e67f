"""Configuration of the WSG driver (``real.gripper`` in configs/hardware.yaml)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from drivers.base import FieldReader
from drivers.wsg.protocol import DEFAULT_SCRIPT_MEASURE_ID, DEFAULT_SCRIPT_POSITION_ID


@dataclass(frozen=True)
class WsgConfig:
    """Everything the WSG driver needs; see configs/hardware.yaml for what each field means."""

    host: str  # required: no default address, so a missing key never reaches the cell
    port: int = 1000
    connect_timeout_s: float = 2.0
    io_timeout_s: float = 0.5
    motion_timeout_s: float = 10.0
    command_mode: str = "script"  # "script" (custom ids, falls back to "move") or "move"
    script_measure_id: int = DEFAULT_SCRIPT_MEASURE_ID
    script_position_id: int = DEFAULT_SCRIPT_POSITION_ID
    goal_rate_hz: float = 20.0
    goal_tolerance_mm: float = 0.1
    stop_on_block: bool = True
    update_mode: str = "auto"  # "auto" (periodic pushes) or "poll"
    update_period_ms: int = 10
    poll_hz: float = 15.0
    stale_after_s: float = 0.5
    acceleration_mm_s2: float | None = None
    force_limit_n: float | None = None
    acknowledge_fast_stop_on_connect: bool = True
    home_on_connect: bool = False

    FIELDS = (
        "host", "port", "connect_timeout_s", "io_timeout_s", "motion_timeout_s", "command_mode",
        "script_measure_id", "script_position_id", "goal_rate_hz", "goal_tolerance_mm",
        "stop_on_block", "update_mode", "update_period_ms", "poll_hz", "stale_after_s",
        "acceleration_mm_s2", "force_limit_n", "acknowledge_fast_stop_on_connect",
        "home_on_connect",
    )

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any] | None,
                     key: str = "real.gripper") -> WsgConfig:
        """Parses the section; raises ConfigFieldError naming the dotted key on bad values."""
        s = FieldReader(mapping, key)
        s.reject_unknown(cls.FIELDS)
        d = cls(host="")
        return cls(
            host=s.string("host"),
            port=s.integer("port", d.port, ge=1, le=65535),
            connect_timeout_s=s.number("connect_timeout_s", d.connect_timeout_s, gt=0),
            io_timeout_s=s.number("io_timeout_s", d.io_timeout_s, gt=0),
            motion_timeout_s=s.number("motion_timeout_s", d.motion_timeout_s, gt=0),
            command_mode=s.choice("command_mode", ("script", "move"), d.command_mode),
            script_measure_id=s.integer("script_measure_id", d.script_measure_id, ge=0x60,
                                        le=0xFF),
            script_position_id=s.integer("script_position_id", d.script_position_id,
                                         ge=0x60, le=0xFF),
            goal_rate_hz=s.number("goal_rate_hz", d.goal_rate_hz, gt=0, le=200),
            goal_tolerance_mm=s.number("goal_tolerance_mm", d.goal_tolerance_mm, ge=0),
            stop_on_block=s.boolean("stop_on_block", d.stop_on_block),
            update_mode=s.choice("update_mode", ("auto", "poll"), d.update_mode),
            update_period_ms=s.integer("update_period_ms", d.update_period_ms, ge=1, le=65535),
            poll_hz=s.number("poll_hz", d.poll_hz, gt=0, le=200),
            stale_after_s=s.number("stale_after_s", d.stale_after_s, gt=0),
            acceleration_mm_s2=s.optional_number("acceleration_mm_s2", gt=0),
            force_limit_n=s.optional_number("force_limit_n", gt=0),
            acknowledge_fast_stop_on_connect=s.boolean(
                "acknowledge_fast_stop_on_connect", d.acknowledge_fast_stop_on_connect),
            home_on_connect=s.boolean("home_on_connect", d.home_on_connect),
        )
