"""Backend "real" as a whole: configs/hardware.yaml, the Robot from make_robot against all four
fake peers (WSG server, Maestro pty, ur_rtde stand-in, recorded frames), and check-hardware."""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

import pytest
import yaml
from _configs import loopback_hardware
from peers import eventually

from bt_gripper.engine.config import config_of, load_config, settings_of
from bt_gripper.errors import InputError
from drivers import make_robot
from drivers.base import GraspState, Pose, SafetyLimitError
from drivers.fakes.cell import FakeCell
from drivers.real import build_devices
from drivers.wsg.protocol import CommandId

ROOT = Path(__file__).resolve().parent.parent
HARDWARE = ROOT / "configs" / "hardware.yaml"
DEFAULT = ROOT / "configs" / "default.yaml"


@pytest.fixture(scope="module")
def hardware_config():
    return yaml.safe_load(HARDWARE.read_text())


@pytest.fixture
def cell(tmp_path):
    with FakeCell(tmp_path, frames=10) as fake:
        yield fake


@pytest.fixture
def config(cell, hardware_config):
    config = cell.config(hardware_config)
    # Short deadlines: the fakes answer at once, and failures must show quickly.
    config["real"]["gripper"].update(io_timeout_s=0.2, command_mode="move")
    config["real"]["fingers"].update(io_timeout_s=0.2)
    config["real"]["tactile"].update(open_timeout_s=2.0)
    config["real"]["arm"].update(connect_timeout_s=2.0, stale_after_s=1.0)
    return config


# ----------------------------------------------------------------------------- config file


def _key_paths(tree, prefix=""):
    if not isinstance(tree, dict):
        return {prefix}
    out = set()
    for key, value in tree.items():
        out |= _key_paths(value, f"{prefix}.{key}" if prefix else str(key))
    return out


def test_hardware_yaml_mirrors_the_simulated_limits_and_poses(hardware_config):
    default = yaml.safe_load(DEFAULT.read_text())
    assert hardware_config["backend"] == "real"
    assert "include" not in hardware_config  # it is layered over default.yaml, which has the MPC
    for section in ("limits", "poses"):
        assert _key_paths(hardware_config[section]) == _key_paths(default[section]), section


def test_hardware_yaml_points_at_the_cell_and_parses(hardware_config):
    real = hardware_config["real"]
    assert real["gripper"]["host"].startswith("192.168.")
    assert real["arm"]["host"].startswith("192.168.")
    assert real["arm"]["rtde"] == "ur_rtde"
    devices = build_devices(settings_of(hardware_config), now=time.monotonic)  # parses, no I/O
    assert devices.step is None and devices.subscribe is not None
    assert devices.gripper.config.port == 1000 and devices.fingers.config.right.rotation.sign == -1


@pytest.mark.parametrize(("section", "key"), [("arm", "real.arm.host"),
                                            ("gripper", "real.gripper.host"),
                                            ("fingers", "real.fingers.port"),
                                            ("tactile", "real.tactile.source")])
def test_no_device_address_has_a_default(hardware_config, section, key):
    # An address missing from the config is an error, never a fallback to the cell's network.
    config = yaml.safe_load(HARDWARE.read_text())
    del config["real"][section][key.rsplit(".", 1)[1]]
    with pytest.raises(InputError) as err:
        settings_of(config)
    assert [d.message for d in err.value.diagnostics] == [f"{key}: missing required key"]


def test_every_hardware_field_is_commented():
    undocumented = []
    for number, line in enumerate(HARDWARE.read_text().splitlines(), 1):
        match = re.match(r"^\s*([A-Za-z_]\w*):\s*(\S.*)?$", line)
        if match is None or not match.group(2) or match.group(2).startswith("#"):
            continue  # comments, list continuations and section headers
        if "#" not in line:
            undocumented.append(f"{number}: {line.strip()}")
    assert not undocumented


def test_the_real_section_is_checked_when_the_config_loads_without_io(tmp_path):
    hardware = str(loopback_hardware(tmp_path))
    assert load_config([hardware]).settings.real.fingers.right.rotation.sign == -1
    with pytest.raises(InputError) as err:
        load_config([hardware], ["real.fingers.left.rotation.sign=0", "real.camera={}"])
    assert [d.message for d in err.value.diagnostics] == [
        "real.fingers.left.rotation.sign: expected one of 1, -1, got 0",
        "real.camera: unknown key (known: arm, gripper, fingers, tactile)"]
    assert load_config().settings.real is None  # the simulated cell needs no real: section


# ----------------------------------------------------------------------------- Robot bundle


def test_robot_against_all_four_fakes(cell, config):
    robot = make_robot(settings_of(config), now=time.monotonic)
    events = []
    robot.add_listener(events.append)
    robot.connect()
    try:
        # readings
        assert robot.arm.tcp_pose() == pytest.approx(Pose(-300.0, -400.0, 300.0, 180.0, 0, 0))
        assert robot.gripper.state().grasp_state == GraspState.IDLE
        assert robot.gripper.limits().max_width_mm == pytest.approx(68.0)
        assert robot.fingers.state().left.measured is False
        frame = robot.tactile.latest()
        assert frame.image.shape == (240, 320, 3)

        # commands through the safety layer reach the fakes
        robot.arm.move_linear(Pose(-300.0, -400.0, 290.0, 180.0, 0.0, 0.0), 50.0, 500.0)
        assert cell.ur.calls[-1][0] == "moveL"
        robot.gripper.move(30.0, 100.0)
        assert cell.wsg.wait_for_command(CommandId.MOVE)
        robot.fingers.set_targets(left_mm=6.0, right_deg=-20.0)
        assert eventually(lambda: cell.maestro.targets[0] == (1000 + 200) * 4)
        assert eventually(lambda: robot.gripper.state().width_mm == pytest.approx(30.0))
        assert [e["op"] for e in events if e["kind"] == "command"][:3] == [
            "move_linear", "move", "set_targets"]

        # a command outside the limits is refused and reaches no device
        calls = len(cell.ur.calls)
        with pytest.raises(SafetyLimitError) as err:
            robot.arm.move_linear(Pose(-300.0, -400.0, -5.0, 180.0, 0.0, 0.0), 50.0, 500.0)
        assert err.value.limit.startswith("limits.arm.workspace_mm")
        assert len(cell.ur.calls) == calls
        moves = cell.wsg.count(CommandId.MOVE)
        with pytest.raises(SafetyLimitError):
            robot.gripper.move(70.0, 100.0)
        time.sleep(0.05)
        assert cell.wsg.count(CommandId.MOVE) == moves
        assert any(e["kind"] == "refused" for e in events)

        # device faults reach the robot's listeners
        cell.wsg.corrupt_next_replies(1)
        assert eventually(lambda: any(e["kind"] == "fault" and e["device"] == "gripper"
                                      for e in events))

        # safe_stop stops the arm and gripper and holds the fingers; it never raises
        stops = cell.wsg.count(CommandId.STOP)
        robot.safe_stop()
        assert cell.ur.calls[-1][0] == "stopL"
        assert cell.wsg.wait_for_command(CommandId.STOP, stops + 1)
        robot.step(0.1)  # a no-op on hardware
    finally:
        robot.close()
    assert cell.wsg.wait_for(lambda: cell.wsg.announced_disconnects == 1, 1.0)
    assert cell.wsg.unannounced_disconnects == 0 and not cell.wsg.fast_stop
    assert not cell.ur.script_running


def test_safe_stop_never_raises_when_devices_are_gone(cell, config):
    robot = make_robot(settings_of(config), now=time.monotonic)
    robot.connect()
    try:
        cell.wsg.drop_connection()
        cell.maestro.disconnect()
        cell.ur.drop_connection()
        time.sleep(0.3)
        robot.safe_stop()
    finally:
        robot.close()


def test_connect_failure_names_the_device(cell, config):
    cell.wsg.stop()
    robot = make_robot(settings_of(config), now=time.monotonic)
    with pytest.raises(Exception) as err:
        robot.connect()
    assert getattr(err.value, "device", None) == "gripper"
    assert not cell.ur.script_running  # the arm connected first and was closed again


# ----------------------------------------------------------------------------- check-hardware


def _args(**overrides: object) -> argparse.Namespace:
    values = {"move": False, "only": None, "sample_s": 0.1}
    values.update(overrides)
    return argparse.Namespace(**values)


def test_check_hardware_reports_every_device_and_moves_nothing(cell, config, capsys):
    from bt_gripper.commands import check_hardware
    assert check_hardware.run(_args(), config_of(config)) == 0
    out = capsys.readouterr().out
    for text in ("arm:", "gripper:", "fingers:", "tactile:", "firmware: 4.0.1.2", "WSG32",
                 "device limits: width [0, 68] mm", "estimated", "frame #", "frames/s",
                 "all devices answered"):
        assert text in out, text
    assert cell.wsg.count(CommandId.MOVE) == 0
    assert not [c for c in cell.ur.calls if c[0] in ("moveL", "moveJ")]
    assert cell.wsg.wait_for(lambda: cell.wsg.announced_disconnects == 1, 1.0)


def test_check_hardware_moves_only_with_move(cell, config, capsys):
    from bt_gripper.commands import check_hardware
    assert check_hardware.run(_args(move=True), config_of(config)) == 0
    assert cell.wsg.count(CommandId.MOVE) == 2
    assert [c[0] for c in cell.ur.calls].count("moveL") == 2
    assert cell.maestro.targets[0] == 4000  # back where it started (0 mm)
    assert "moving 5 mm up and back" in capsys.readouterr().out


def test_check_hardware_names_the_failed_device(cell, config, capsys):
    from bt_gripper.commands import check_hardware
    cell.wsg.stop()
    assert check_hardware.run(_args(), config_of(config)) == 3
    err = capsys.readouterr().err
    assert "gripper failed" in err and "FAILED: gripper" in err
    assert "arm failed" not in err


def test_check_hardware_runs_on_the_simulated_cell_too(capsys):
    from bt_gripper.commands import check_hardware
    config = yaml.safe_load(DEFAULT.read_text())
    assert check_hardware.run(_args(move=True), config_of(config)) == 0
    out = capsys.readouterr().out
    assert "moving to" in out and "all devices answered" in out


def test_check_hardware_bad_config_is_exit_2(config, capsys, tmp_path):
    from bt_gripper.cli import main

    config["real"]["gripper"]["port"] = "thousand"
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(config), encoding="utf-8")
    assert main(["check-hardware", "--config", str(path)]) == 2  # refused as it loads, nothing opened
    assert "real.gripper.port" in capsys.readouterr().err
