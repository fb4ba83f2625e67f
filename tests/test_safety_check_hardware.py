"""check-hardware says which backend it checked, prints each line once, explains unreachable
devices with what was tried and what to check, and exits as README says (a safety stop: 3).
Only fake peers on 127.0.0.1 (or unused loopback ports), never the config's addresses."""

from __future__ import annotations

import argparse
import socket
from pathlib import Path

import pytest
import yaml

from bt_gripper.commands import check_hardware
from bt_gripper.engine.config import config_of
from drivers.fakes.cell import FakeCell

ROOT = Path(__file__).resolve().parent.parent


def _args(**overrides: object) -> argparse.Namespace:
    values = {"move": False, "only": None, "sample_s": 0.1}
    values.update(overrides)
    return argparse.Namespace(**values)


def _unused_loopback_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def cell(tmp_path: Path):
    with FakeCell(tmp_path, frames=10) as fake:
        yield fake


@pytest.fixture
def config(cell: FakeCell) -> dict:
    base = yaml.safe_load((ROOT / "configs" / "hardware.yaml").read_text())
    config = cell.config(base)
    config["real"]["gripper"].update(io_timeout_s=0.2, connect_timeout_s=0.5, command_mode="move")
    config["real"]["fingers"].update(io_timeout_s=0.2)
    config["real"]["tactile"].update(open_timeout_s=2.0)
    config["real"]["arm"].update(connect_timeout_s=2.0)
    return config


def test_the_simulated_cell_is_named_a_simulation(capsys: pytest.CaptureFixture[str]) -> None:
    config = yaml.safe_load((ROOT / "configs" / "default.yaml").read_text())
    assert check_hardware.run(_args(), config_of(config)) == 0
    out = capsys.readouterr().out.splitlines()
    assert "simulated cell" in out[0] and "simulation" in out[0] and "no hardware" in out[0]
    assert "simulated cell: a simulation, no hardware checked" in out[-1] and "answered" in out[-1]


def test_the_real_backend_is_named(config: dict, capsys: pytest.CaptureFixture[str]) -> None:
    assert check_hardware.run(_args(), config_of(config)) == 0
    out = capsys.readouterr().out.splitlines()
    assert "the real cell (backend: real)" in out[0] and "real cell" in out[-1]


def _lines_once(out: str, err: str, text: str) -> None:
    lines = [line for line in (out + err).splitlines() if text in line]
    assert len(lines) == 1, lines


def test_unreachable_arm_says_what_was_tried_and_what_to_check(
    config: dict, cell: FakeCell, capsys: pytest.CaptureFixture[str]
) -> None:
    cell.ur.shutdown()  # nothing answers RTDE on 127.0.0.1 any more
    assert check_hardware.run(_args(only=["arm"]), config_of(config)) == 3
    out, err = capsys.readouterr()
    assert ("no RTDE answer from 127.0.0.1:30004" in err
            and "is the controller on, in remote control, reachable from this host?" in err)
    _lines_once(out, err, "no RTDE answer")


def test_unreachable_wsg_says_what_was_tried_and_what_to_check(
    config: dict, capsys: pytest.CaptureFixture[str]
) -> None:
    port = _unused_loopback_port()
    config["real"]["gripper"]["port"] = port
    assert check_hardware.run(_args(only=["gripper"]), config_of(config)) == 3
    out, err = capsys.readouterr()
    assert f"no answer from the WSG at 127.0.0.1:{port}" in err and "is it powered" in err
    _lines_once(out, err, "no answer from the WSG")
    _lines_once(out, err, "FAILED: gripper")


@pytest.mark.parametrize("trigger", ["trigger_protective_stop", "trigger_emergency_stop"])
def test_a_safety_stop_is_exit_3(config: dict, cell: FakeCell, trigger: str,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    getattr(cell.ur, trigger)()
    assert check_hardware.run(_args(only=["arm"]), config_of(config)) == 3
    err = capsys.readouterr().err
    assert "arm failed" in err and ("protective stop" in err or "emergency stop" in err)


def test_devices_that_cannot_be_built_are_one_line_and_exit_3(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The emulated cell's emulators failing to start (a DeviceError while the devices are
    built) is a device failure in one line, not a traceback."""
    from drivers.base import DeviceError

    class NoEmulators:
        @staticmethod
        def build_devices(settings: object, *, now: object) -> None:
            raise DeviceError("arm", "the UR emulator did not start: ports 30004 in use on every address")

    monkeypatch.setattr(check_hardware, "load_backend", lambda name: NoEmulators)
    assert check_hardware.run(_args(), config_of({})) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["check-hardware: FAILED before any device was checked: arm: the UR emulator did not "
                   "start: ports 30004 in use on every address"]
