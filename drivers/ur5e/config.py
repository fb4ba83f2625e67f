"""Configuration of the UR5e driver (``real.arm`` in configs/hardware.yaml)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator

from bt_gripper.sections import Field, Integer, Number, Section, Text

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


def _rate(value: float) -> float:
    if value != -1.0 and not 0 < value <= 500:
        raise ValueError(f"expected -1 (auto) or a rate in (0, 500], got {value:g}")
    return value


ControlFlag = Literal["UPLOAD_SCRIPT", "USE_EXT_UR_CAP", "VERBOSE", "UPPER_RANGE_REGISTERS", "NO_WAIT",
                      "CUSTOM_SCRIPT", "NO_EXT_FT", "DISABLE_REMOTE_CONTROL_CHECK"]


class UR5eConfig(Section):
    """Everything the arm driver needs (``real.arm``; configs/hardware.yaml has the cell's)."""

    host: Text = Field(description="the UR controller's address (PolyScope: Settings > Network); "
                       "no default, so a missing key never reaches a cell")
    rtde: Literal["ur_rtde", "standin"] = Field("ur_rtde", description="`ur_rtde` (the library) "
                                                "or `standin` (the drivers.fakes stand-in)")
    frequency_hz: Annotated[Number, AfterValidator(_rate)] = Field(
        -1.0, description="RTDE rate; `-1` lets the controller choose (500 Hz on e-Series)")
    control_flags: tuple[ControlFlag, ...] = Field(("UPLOAD_SCRIPT",), description="flags of the "
                                                   "RTDE control interface, e.g. `[UPLOAD_SCRIPT]`")
    receive_variables: tuple[Text, ...] = Field(DEFAULT_RECEIVE_VARIABLES, description="RTDE "
                                                "outputs subscribed by the receive interface "
                                                "(`[]` = all)")
    connect_timeout_s: Number = Field(10.0, gt=0, description="each interface must connect (and "
                                      "start its script) by then")
    stale_after_s: Number = Field(0.1, gt=0, description="readings fail (StaleSensorError) when "
                                  "RTDE data stops changing for this long")
    reconnect_attempts: Integer = Field(3, ge=0, le=100, description="reconnect tries after a "
                                        "lost link before giving up")
    reconnect_interval_s: Number = Field(1.0, gt=0, description="at most one reconnect try per "
                                         "this interval")
    stop_decel_mm_s2: Number = Field(1000.0, gt=0, le=150_000, description="deceleration of a "
                                     "stop, or of a move replaced by another")
    stop_decel_deg_s2: Number = Field(120.0, gt=0, le=2291, description="deceleration of joint "
                                      "stops")
    moving_speed_mm_s: Number = Field(1.0, gt=0, description="is_moving() is also true while the "
                                      "TCP moves faster")

    @property
    def flags_value(self) -> int:
        """The control flags as ur_rtde's bit mask."""
        value = 0
        for name in self.control_flags:
            value |= CONTROL_FLAGS[name]
        return value
