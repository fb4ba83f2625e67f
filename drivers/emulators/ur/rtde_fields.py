"""The RTDE variables the emulated controller knows: names, RTDE types, and where values come from.

Names and types follow UR's RTDE guide (e-Series 5.x). ur_rtde decodes data packages with its
own type table (``robot_state.cpp``), not with the types we reply, so these must match it:
VECTOR3D only for the accelerometer, ``payload_cog`` and the elbow; VECTOR6INT32 for
``joint_mode``; UINT64 for the digital I/O bits. A name outside these tables is answered
``NOT_FOUND``, as a real controller does.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from drivers.emulators.ur.arm_model import ArmState

REGISTER_COUNT = 48  # int and double registers 0..47 (24..47 are the "upper range")
BIT_REGISTER_COUNT = 128

JOINT_MODE_RUNNING = 253
MAIN_VOLTAGE_V = 48.0
JOINT_TEMPERATURE_C = 32.0


@dataclass(frozen=True)
class OutputSample:
    """Everything an output recipe can ask for, sampled at one controller cycle."""

    timestamp_s: float
    arm: ArmState
    robot_mode: int
    safety_mode: int
    safety_status_bits: int
    runtime_state: int
    robot_status_bits: int
    output_int: tuple[int, ...]
    output_double: tuple[float, ...]
    output_bits: int
    input_int: tuple[int, ...]
    input_double: tuple[float, ...]
    input_bits: int
    payload_kg: float
    payload_cog_m: tuple[float, float, float]
    speed_scaling: float


Getter = Callable[[OutputSample], Any]
_ZERO6 = (0.0,) * 6
_ZERO3 = (0.0,) * 3


def _const(value: Any) -> Getter:
    return lambda _s: value


def _output_table() -> dict[str, tuple[str, Getter]]:
    v6, d = "VECTOR6D", "DOUBLE"
    table: dict[str, tuple[str, Getter]] = {
        "timestamp": (d, lambda s: s.timestamp_s),
        "target_q": (v6, lambda s: s.arm.q_rad),
        "target_qd": (v6, lambda s: s.arm.qd_rad_s),
        "target_qdd": (v6, _const(_ZERO6)),
        "target_current": (v6, _const(_ZERO6)),
        "target_moment": (v6, _const(_ZERO6)),
        "actual_q": (v6, lambda s: s.arm.q_rad),
        "actual_qd": (v6, lambda s: s.arm.qd_rad_s),
        "actual_current": (v6, _const(_ZERO6)),
        "actual_current_window": (v6, _const(_ZERO6)),
        "joint_control_output": (v6, _const(_ZERO6)),
        "actual_TCP_pose": (v6, lambda s: s.arm.tcp_pose),
        "actual_TCP_speed": (v6, lambda s: s.arm.tcp_speed),
        "actual_TCP_force": (v6, _const(_ZERO6)),
        "target_TCP_pose": (v6, lambda s: s.arm.tcp_pose),
        "target_TCP_speed": (v6, lambda s: s.arm.tcp_speed),
        "actual_digital_input_bits": ("UINT64", _const(0)),
        "joint_temperatures": (v6, _const((JOINT_TEMPERATURE_C,) * 6)),
        "actual_execution_time": (d, _const(0.2)),
        "robot_mode": ("INT32", lambda s: s.robot_mode),
        "joint_mode": ("VECTOR6INT32", _const((JOINT_MODE_RUNNING,) * 6)),
        "safety_mode": ("INT32", lambda s: s.safety_mode),
        "safety_status": ("INT32", lambda s: s.safety_mode),
        "actual_tool_accelerometer": ("VECTOR3D", _const((0.0, 0.0, 9.81))),
        "speed_scaling": (d, lambda s: s.speed_scaling),
        "target_speed_fraction": (d, lambda s: s.speed_scaling),
        "actual_momentum": (d, _const(0.0)),
        "actual_main_voltage": (d, _const(MAIN_VOLTAGE_V)),
        "actual_robot_voltage": (d, _const(MAIN_VOLTAGE_V)),
        "actual_robot_current": (d, _const(0.5)),
        "actual_joint_voltage": (v6, _const((MAIN_VOLTAGE_V,) * 6)),
        "actual_digital_output_bits": ("UINT64", _const(0)),
        "runtime_state": ("UINT32", lambda s: s.runtime_state),
        "elbow_position": ("VECTOR3D", _const(_ZERO3)),
        "elbow_velocity": ("VECTOR3D", _const(_ZERO3)),
        "robot_status_bits": ("UINT32", lambda s: s.robot_status_bits),
        "safety_status_bits": ("UINT32", lambda s: s.safety_status_bits),
        "analog_io_types": ("UINT32", _const(0)),
        "standard_analog_input0": (d, _const(0.0)),
        "standard_analog_input1": (d, _const(0.0)),
        "standard_analog_output0": (d, _const(0.0)),
        "standard_analog_output1": (d, _const(0.0)),
        "io_current": (d, _const(0.0)),
        "euromap67_input_bits": ("UINT32", _const(0)),
        "euromap67_output_bits": ("UINT32", _const(0)),
        "euromap67_24V_voltage": (d, _const(0.0)),
        "euromap67_24V_current": (d, _const(0.0)),
        "tool_mode": ("UINT32", _const(0)),
        "tool_analog_input_types": ("UINT32", _const(0)),
        "tool_analog_input0": (d, _const(0.0)),
        "tool_analog_input1": (d, _const(0.0)),
        "tool_output_voltage": ("INT32", _const(0)),
        "tool_output_current": (d, _const(0.0)),
        "tool_temperature": (d, _const(JOINT_TEMPERATURE_C)),
        "tcp_force_scalar": (d, _const(0.0)),
        "output_bit_registers0_to_31": ("UINT32", lambda s: s.output_bits & 0xFFFFFFFF),
        "output_bit_registers32_to_63": ("UINT32", lambda s: (s.output_bits >> 32) & 0xFFFFFFFF),
        "input_bit_registers0_to_31": ("UINT32", lambda s: s.input_bits & 0xFFFFFFFF),
        "input_bit_registers32_to_63": ("UINT32", lambda s: (s.input_bits >> 32) & 0xFFFFFFFF),
        "tool_output_mode": ("UINT8", _const(0)),
        "tool_digital_output0_mode": ("UINT8", _const(0)),
        "tool_digital_output1_mode": ("UINT8", _const(0)),
        "payload": (d, lambda s: s.payload_kg),
        "payload_cog": ("VECTOR3D", lambda s: s.payload_cog_m),
        "payload_inertia": (v6, _const(_ZERO6)),
        "script_control_line": ("UINT32", _const(0)),
        "ft_raw_wrench": (v6, _const(_ZERO6)),
        "joint_position_deviation_ratio": (d, _const(0.0)),
        "collision_detection_ratio": (d, _const(0.0)),
    }
    for i in range(REGISTER_COUNT):
        table[f"output_int_register_{i}"] = ("INT32", lambda s, i=i: s.output_int[i])
        table[f"output_double_register_{i}"] = (d, lambda s, i=i: s.output_double[i])
        table[f"input_int_register_{i}"] = ("INT32", lambda s, i=i: s.input_int[i])
        table[f"input_double_register_{i}"] = (d, lambda s, i=i: s.input_double[i])
    for i in range(64, BIT_REGISTER_COUNT):
        table[f"output_bit_register_{i}"] = ("BOOL", lambda s, i=i: bool(s.output_bits >> i & 1))
        table[f"input_bit_register_{i}"] = ("BOOL", lambda s, i=i: bool(s.input_bits >> i & 1))
    return table


OUTPUTS: dict[str, tuple[str, Getter]] = _output_table()


def _input_table() -> dict[str, str]:
    table = {
        "speed_slider_mask": "UINT32", "speed_slider_fraction": "DOUBLE",
        "standard_digital_output_mask": "UINT8", "standard_digital_output": "UINT8",
        "configurable_digital_output_mask": "UINT8", "configurable_digital_output": "UINT8",
        "tool_digital_output_mask": "UINT8", "tool_digital_output": "UINT8",
        "standard_analog_output_mask": "UINT8", "standard_analog_output_type": "UINT8",
        "standard_analog_output_0": "DOUBLE", "standard_analog_output_1": "DOUBLE",
        "input_bit_registers0_to_31": "UINT32", "input_bit_registers32_to_63": "UINT32",
        "external_force_torque": "VECTOR6D",
    }
    for i in range(REGISTER_COUNT):
        table[f"input_int_register_{i}"] = "INT32"
        table[f"input_double_register_{i}"] = "DOUBLE"
    for i in range(64, BIT_REGISTER_COUNT):
        table[f"input_bit_register_{i}"] = "BOOL"
    return table


INPUTS: dict[str, str] = _input_table()


def output_type(name: str) -> str | None:
    """The RTDE type of output ``name``, None when the controller does not know it."""
    entry = OUTPUTS.get(name)
    return entry[0] if entry else None


def input_type(name: str) -> str | None:
    """The RTDE type of input ``name``, None when the controller does not know it."""
    return INPUTS.get(name)


def getters(names: tuple[str, ...]) -> list[Getter]:
    """The value getters of an output recipe, in its order."""
    return [OUTPUTS[name][1] for name in names]
