"""Configuration of the WSG driver (``real.gripper`` in configs/hardware.yaml)."""

from __future__ import annotations

from typing import Literal

from bt_gripper.sections import Field, Flag, Integer, Number, Section, Text
from drivers.wsg.protocol import DEFAULT_SCRIPT_MEASURE_ID, DEFAULT_SCRIPT_POSITION_ID


class WsgConfig(Section):
    """Everything the WSG driver needs (``real.gripper``; configs/hardware.yaml has the cell's)."""

    host: Text = Field(description="the gripper's address (factory default 192.168.1.20); no "
                       "default, so a missing key never reaches a cell")
    port: Integer = Field(1000, ge=1, le=65535, description="its command port")
    connect_timeout_s: Number = Field(2.0, gt=0, description="TCP connect deadline")
    io_timeout_s: Number = Field(0.5, gt=0, description="deadline of every write and of every "
                                 "one-answer command")
    motion_timeout_s: Number = Field(10.0, gt=0, description="a motion's final answer must arrive "
                                     "by then")
    command_mode: Literal["script", "move"] = Field("script", description="`script`: width goals "
                                                    "through the gripper-side script's custom "
                                                    "commands (20-30 Hz), falling back to `move` "
                                                    "when no script answers; `move`: plain moves "
                                                    "(coalesced)")
    script_measure_id: Integer = Field(DEFAULT_SCRIPT_MEASURE_ID, ge=0x60, le=0xFF,
                                       description="custom command id the script registers for "
                                       "measuring")
    script_position_id: Integer = Field(DEFAULT_SCRIPT_POSITION_ID, ge=0x60, le=0xFF,
                                        description="custom command id the script registers for "
                                        "goals")
    goal_rate_hz: Number = Field(20.0, gt=0, le=200, description="most width goals sent per second")
    goal_tolerance_mm: Number = Field(0.1, ge=0, description="a goal closer than this to the last "
                                      "one is not sent again")
    stop_on_block: Flag = Field(True, description="moves end when the fingers are blocked "
                                "(false: they clamp)")
    update_mode: Literal["auto", "poll"] = Field("auto", description="`auto`: the gripper pushes "
                                                 "its state periodically; `poll`: the driver asks "
                                                 "at poll_hz")
    update_period_ms: Integer = Field(10, ge=1, le=65535, description="auto: period of the width, "
                                      "speed and force pushes (state: 4x this)")
    poll_hz: Number = Field(15.0, gt=0, le=200, description="poll: rate of the getters")
    stale_after_s: Number = Field(0.5, gt=0, description="reading age beyond which state() fails "
                                  "(StaleSensorError)")
    acceleration_mm_s2: Number | None = Field(None, gt=0, description="acceleration set at connect "
                                              "(`null`: leave the gripper's)")
    force_limit_n: Number | None = Field(None, gt=0, description="grasping force limit set at "
                                         "connect (`null`: leave it)")
    acknowledge_fast_stop_on_connect: Flag = Field(True, description="clear a FAST STOP left by a "
                                                   "crashed run (false: refuse to connect)")
    home_on_connect: Flag = Field(False, description="home the gripper when connecting")
