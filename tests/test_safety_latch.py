"""A safety event (arm stop, device fault) latches: the run ends with exit 3 and no device is
commanded after it except by the safe stop, in the simulated cell and on the real backend."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from _configs import checked, empty_cell_config

from bt_gripper.cli import main
from drivers import make_robot
from drivers.base import DeviceError, EmergencyStopError, ProtectiveStopError, SafetyState
from drivers.fakes.cell import FakeCell


@pytest.fixture
def config() -> dict[str, Any]:
    """The simulated cell with an empty bin and no card, which a test may change."""
    return empty_cell_config()

ROOT = Path(__file__).resolve().parent.parent

FALLBACK_TREE = """\
name: stop_then_fallback
root:
  selector:
    children:
      - sequence:
          children:
            - skill: move_to
              with: {pose: above_bin, speed_mm_s: 20}
            - skill: move_to
              with: {pose: home, speed_mm_s: 20}
      - skill: open_gripper
        with: {width_mm: 20, speed_mm_s: 100}
"""


def read_events(record: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (record / "events.jsonl").read_text().splitlines()]


def commands_after_latch(events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Device commands after the latched fault that were not sent by the safe stop."""
    latched = next(i for i, e in enumerate(events) if e["kind"] == "fault" and e.get("latched"))
    return [e for e in events[latched:] if e["kind"] == "command" and not e.get("safe_stop")]


def test_sim_protective_stop_mid_move_ends_the_run_and_blocks_the_fallback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tree = tmp_path / "tree.yaml"
    tree.write_text(FALLBACK_TREE, encoding="utf-8")
    record = tmp_path / "record"
    code = main(["--tree", str(tree), "--record", str(record), "--fault", "arm_protective_stop@2"])
    err = capsys.readouterr().err
    assert code == 3
    assert "arm" in err and "protective stop" in err
    summary = json.loads((record / "summary.json").read_text())
    assert summary["outcome"] == "device_fault"
    assert summary["failure"]["device"] == "arm"
    events = read_events(record)
    assert commands_after_latch(events) == []
    assert not any(e["kind"] == "command" and e["device"] == "gripper" and e["op"] == "move"
                   for e in events)
    assert any(e["kind"] == "safe_stop" for e in events)


def test_latch_refuses_every_device_but_lets_the_safe_stop_through(config: dict[str, Any]) -> None:
    t = {"s": 0.0}
    robot = make_robot(checked(config), now=lambda: t["s"])
    events: list[dict[str, Any]] = []
    robot.add_listener(events.append)
    robot.connect()
    robot.step(1 / 60)
    robot.sim_world.arm.halt(SafetyState.EMERGENCY_STOP, "button pressed")
    with pytest.raises(EmergencyStopError) as info:
        robot.step(1 / 60)
    assert info.value.device == "arm" and "button pressed" in str(info.value)
    for call in (lambda: robot.gripper.move(30.0, 10.0), lambda: robot.gripper.state(),
                 lambda: robot.fingers.set_targets(left_mm=1.0), lambda: robot.tactile.latest(),
                 robot.arm.stop):
        with pytest.raises(EmergencyStopError) as refused:
            call()
        assert refused.value.device == "arm"  # the report names the device that stopped
    robot.safe_stop()
    latched = [e for e in events if e["kind"] == "fault" and e.get("latched")]
    assert len(latched) == 1
    after = events[events.index(latched[0]):]
    sent = [e for e in after if e["kind"] == "command"]
    assert sent and all(e.get("safe_stop") for e in sent)
    assert {e["device"] for e in after if e["kind"] == "refused"} == {
        "gripper", "fingers", "tactile", "arm"}


def test_a_device_fault_latches_for_the_other_devices(config: dict[str, Any]) -> None:
    config["faults"] = [{"kind": "gripper_link_drop", "at_s": 0.05}]
    robot = make_robot(checked(config), now=lambda: 0.1)
    robot.connect()
    robot.step(1 / 60)
    robot.step(1 / 60)
    with pytest.raises(DeviceError) as watched:
        robot.step(1 / 60)  # the per-tick watch reads the gripper: the lost link raises
    assert watched.value.device == "gripper"
    with pytest.raises(DeviceError):
        robot.gripper.state()
    with pytest.raises(DeviceError) as info:
        robot.fingers.set_targets(left_mm=2.0)
    assert info.value.device == "gripper"


# --------------------------------------------------------------------------- real backend

REAL_TREE = """\
name: real_stop_then_fallback
root:
  selector:
    children:
      - skill: move_relative
        with: {dz_mm: -60, speed_mm_s: 15}
      - sequence:
          children:
            - skill: open_gripper
              with: {width_mm: 20, speed_mm_s: 100}
            - skill: set_fingers
              with: {left_mm: 3, right_mm: 3}
"""


@pytest.fixture
def fake_cell(tmp_path: Path) -> Iterator[tuple[FakeCell, Path]]:
    with FakeCell(tmp_path / "fakes") as cell:
        base = yaml.safe_load((ROOT / "configs" / "hardware.yaml").read_text())
        base.pop("include", None)
        config = cell.config(base)
        config.update(yaml.safe_load((ROOT / "configs" / "mpc.yaml").read_text()))
        (tmp_path / "fake_hardware.yaml").write_text(yaml.safe_dump(config), encoding="utf-8")
        (tmp_path / "tree.yaml").write_text(REAL_TREE, encoding="utf-8")
        yield cell, tmp_path


@pytest.mark.parametrize(("trigger", "word", "exc"), [
    ("trigger_emergency_stop", "emergency stop", EmergencyStopError),
    ("trigger_protective_stop", "protective stop", ProtectiveStopError),
])
def test_real_arm_stop_mid_move_ends_the_run_with_exit_3(
    fake_cell: tuple[FakeCell, Path], capsys: pytest.CaptureFixture[str], trigger: str, word: str,
    exc: type[DeviceError],
) -> None:
    cell, tmp = fake_cell
    record = tmp / "record"
    timer = threading.Timer(0.8, getattr(cell.ur, trigger))
    timer.start()
    try:
        code = main(["--tree", str(tmp / "tree.yaml"), "--config", str(tmp / "fake_hardware.yaml"),
                     "--record", str(record), "--max-seconds", "15"])
    finally:
        timer.cancel()
    err = capsys.readouterr().err
    assert code == 3, err
    summary = json.loads((record / "summary.json").read_text())
    assert summary["outcome"] == "device_fault"
    assert summary["failure"]["device"] == "arm"
    assert word in summary["failure"]["reason"]
    assert summary["failure"]["exception"] == exc.__name__
    events = read_events(record)
    assert commands_after_latch(events) == []
    assert not any(e["kind"] == "command" and e["device"] in ("gripper", "fingers")
                   and not e.get("safe_stop") for e in events)
    assert any(e["kind"] == "safe_stop" for e in events)
