"""A gripper that falls silent mid-motion is a stale-reading device fault, never a stall: in
the simulated cell (``gripper_silent``) and on the real backend against the WSG fake."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from bt_gripper.cli import main
from drivers.fakes.cell import FakeCell
from skills._motion import STALL_S

ROOT = Path(__file__).resolve().parent.parent

TREE = """\
name: silent_gripper
root:
  selector:
    children:
      - skill: open_gripper
        with: {width_mm: 10, speed_mm_s: 15}
      - skill: set_fingers
        with: {left_mm: 3, right_mm: 3}
"""


def events_of(record: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (record / "events.jsonl").read_text().splitlines()]


def check_stale_fault(record: Path) -> None:
    summary = json.loads((record / "summary.json").read_text())
    assert summary["outcome"] == "device_fault"
    failure = summary["failure"]
    assert failure["device"] == "gripper" and failure["exception"] == "StaleSensorError"
    assert "stopped at" not in failure["reason"]  # not concluded to be a stall
    events = events_of(record)
    assert not any(e["kind"] == "command" and e["device"] == "fingers" and not e.get("safe_stop")
                   for e in events)


def test_sim_silent_gripper_is_stale_not_stalled(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "tree.yaml").write_text(TREE, encoding="utf-8")
    record = tmp_path / "record"
    code = main(["--tree", str(tmp_path / "tree.yaml"), "--record", str(record),
                 "--fault", "gripper_silent@0.5"])
    assert code == 3, capsys.readouterr().err
    check_stale_fault(record)
    summary = json.loads((record / "summary.json").read_text())
    # The fault is found at the staleness limit after the last reading, not before it.
    assert summary["failure"]["time_s"] == pytest.approx(0.5 + 0.5, abs=2 / 60)
    assert summary["failure"]["time_s"] > 0.5 + STALL_S


@pytest.fixture
def fake_cell(tmp_path: Path) -> Iterator[tuple[FakeCell, Path]]:
    with FakeCell(tmp_path / "fakes", wsg_kwargs={"width_mm": 60.0}) as cell:
        base = yaml.safe_load((ROOT / "configs" / "hardware.yaml").read_text())
        base.pop("include", None)
        config = cell.config(base)
        config.update(yaml.safe_load((ROOT / "configs" / "mpc.yaml").read_text()))
        (tmp_path / "fake_hardware.yaml").write_text(yaml.safe_dump(config), encoding="utf-8")
        (tmp_path / "tree.yaml").write_text(TREE, encoding="utf-8")
        yield cell, tmp_path


def test_real_wsg_falling_silent_mid_motion_is_a_device_fault(
    fake_cell: tuple[FakeCell, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    cell, tmp = fake_cell
    record = tmp / "record"
    timer = threading.Timer(0.6, cell.wsg.set_silent)
    timer.start()
    try:
        code = main(["--tree", str(tmp / "tree.yaml"), "--config", str(tmp / "fake_hardware.yaml"),
                     "--record", str(record), "--max-seconds", "10"])
    finally:
        timer.cancel()
    assert code == 3, capsys.readouterr().err
    check_stale_fault(record)
