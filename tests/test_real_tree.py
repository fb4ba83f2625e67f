"""A tree run end to end through ``backend: real`` against the fake peers (WSG server on
127.0.0.1, Maestro on a pty, recorded GelSight frames, the ur_rtde stand-in), on the wall clock."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from bt_gripper.cli import main
from drivers.fakes.cell import FakeCell

ROOT = Path(__file__).resolve().parent.parent

TREE = """\
name: real_dry_run
root:
  sequence:
    children:
      - skill: open_gripper
        with: {width_mm: 40, speed_mm_s: 200}
      - skill: set_fingers
        with: {left_mm: 3, right_mm: 3}
      - skill: move_relative
        with: {dz_mm: -10, speed_mm_s: 100}
      - skill: capture_reference
        with: {frames: 3}
      - set: {key: result.done, value: true}
"""


@pytest.fixture
def fake_cell(tmp_path: Path) -> Iterator[Path]:
    with FakeCell(tmp_path / "fakes") as cell:
        base = yaml.safe_load((ROOT / "configs" / "hardware.yaml").read_text())
        base.pop("include", None)
        config = cell.config(base)
        mpc = yaml.safe_load((ROOT / "configs" / "mpc.yaml").read_text())
        config.update(mpc)
        path = tmp_path / "fake_hardware.yaml"
        path.write_text(yaml.safe_dump(config), encoding="utf-8")
        (tmp_path / "tree.yaml").write_text(TREE, encoding="utf-8")
        yield tmp_path


def test_tree_runs_end_to_end_on_the_real_backend(
    fake_cell: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    record = fake_cell / "record"
    code = main(
        [
            "--tree",
            str(fake_cell / "tree.yaml"),
            "--config",
            str(fake_cell / "fake_hardware.yaml"),
            "--record",
            str(record),
            "--max-seconds",
            "20",
        ]
    )
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "on the real backend" in out.out and "result.done = True" in out.out
    summary = json.loads((record / "summary.json").read_text())
    assert summary["outcome"] == "success" and summary["realtime"] is True
    events = [json.loads(line) for line in (record / "events.jsonl").read_text().splitlines()]
    commands = {(e["device"], e["op"]) for e in events if e["kind"] == "command"}
    assert {("gripper", "move"), ("fingers", "set_targets"), ("arm", "move_linear")} <= commands
    assert any(e["kind"] == "safe_stop" for e in events)
