"""Whole runs on the wall clock, as a person starts them: ``--realtime`` and ``--monitor``.

Short trees (about 2 s) that drive the gripper, the fingers and the camera. CI runs these a
second time while every core is kept busy; a late tick must show as an overrun, never as a
silent device.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TREE = """\
name: short_realtime
root:
  sequence:
    children:
      - skill: capture_reference
      - skill: open_gripper
        with: {width_mm: 50, speed_mm_s: 100}
      - skill: set_fingers
        with: {left_mm: 5, right_mm: 5}
      - wait: {seconds: 1.0}
      - skill: open_gripper
        with: {width_mm: 40, speed_mm_s: 100}
"""


@pytest.mark.parametrize("extra", [["--realtime"], ["--monitor", "0"]], ids=["realtime", "monitor"])
def test_a_wall_clock_run_succeeds_and_counts_its_overruns(tmp_path: Path, extra: list[str]) -> None:
    if extra[0] == "--monitor":
        pytest.importorskip("starlette", reason="pip install -e '.[monitor]'")
    tree = tmp_path / "short.yaml"
    tree.write_text(TREE, encoding="utf-8")
    record = tmp_path / "record"
    proc = subprocess.run([sys.executable, str(ROOT / "main.py"), "--tree", str(tree), "--record",
                           str(record), *extra], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    summary = json.loads((record / "summary.json").read_text(encoding="utf-8"))
    assert summary["outcome"] == "success"
    assert summary["realtime"] is (extra[0] == "--realtime")  # the monitor paces the virtual clock
    events = [json.loads(line) for line in (record / "events.jsonl").read_text().splitlines()]
    assert sum(e["kind"] == "overrun" for e in events) == summary["overruns"]
    assert not [e for e in events if e["kind"] == "fault"]
