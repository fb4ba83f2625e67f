"""Real time on a busy machine: a tick that comes late is an overrun, never a silent device.

The clocks here are scripted wall clocks (deterministic): start-up that delays the first tick
by 0.9 s, and ticks that keep coming late, as on a 2-core laptop running a build. The simulated
cell must catch up with the clock before readings are judged, so these runs succeed with their
overruns counted and recorded; a gripper that really falls silent is still a device fault.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bt_gripper.app import execute
from bt_gripper.engine.clock import WallClock
from bt_gripper.engine.config import load_config
from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.records import Recorder
from bt_gripper.engine.registry import builtin_registry

TREE = """\
name: grip
root:
  sequence:
    children:
      - skill: open_gripper
        with: {width_mm: 40, speed_mm_s: 50}
      - wait: {seconds: 1.5}
      - skill: open_gripper
        with: {width_mm: 30, speed_mm_s: 50}
"""


class ScriptedWallClock(WallClock):
    """Wall time that a test moves: ``start_s`` has passed before the first tick (start-up),
    and every ``late_every``-th wait ends ``late_s`` after its moment."""

    def __init__(self, start_s: float, late_s: float = 0.0, late_every: int = 0) -> None:
        super().__init__()
        self.t = start_s
        self.late_s, self.late_every, self.waits = late_s, late_every, 0

    def now(self) -> float:
        return self.t

    def wait_until(self, t_s: float) -> bool:
        self.waits += 1
        if t_s <= self.t:
            return False
        late = self.late_every and self.waits % self.late_every == 0
        self.t = t_s + (self.late_s if late else 0.0)
        return not late


def run(tmp_path: Path, clock: WallClock, *sets: str) -> dict:
    path = tmp_path / "grip.yaml"
    path.write_text(TREE, encoding="utf-8")
    cfg = load_config(None, list(sets))
    tree = TreeLoader(builtin_registry(), cfg.data).load(str(path))
    recorder = Recorder(tmp_path / "rec")
    try:
        execute(tree, cfg, clock=clock, recorder=recorder, max_seconds=10)
    finally:
        recorder.close()
    return json.loads((tmp_path / "rec" / "summary.json").read_text())


def test_a_first_tick_delayed_by_start_up_is_not_a_silent_gripper(tmp_path: Path) -> None:
    summary = run(tmp_path, ScriptedWallClock(start_s=0.9))
    assert summary["outcome"] == "success", summary["reason"]


@pytest.mark.parametrize("late_s", [0.3, 0.7, 1.2])
def test_ticks_that_keep_coming_late_are_overruns_counted_and_recorded(tmp_path: Path,
                                                                         late_s: float) -> None:
    summary = run(tmp_path, ScriptedWallClock(start_s=0.9, late_s=late_s, late_every=7))
    assert summary["outcome"] == "success", summary["reason"]
    assert summary["overruns"] >= 3
    assert summary["worst_overrun_ms"] == pytest.approx(late_s * 1e3, rel=0.05)
    events = [json.loads(line) for line in (tmp_path / "rec" / "events.jsonl").read_text().splitlines()]
    overruns = [e for e in events if e["kind"] == "overrun"]
    assert len(overruns) == summary["overruns"]
    assert not any(e["kind"] == "fault" for e in events)


def test_a_silent_gripper_is_still_caught_on_a_late_clock(tmp_path: Path) -> None:
    summary = run(tmp_path, ScriptedWallClock(start_s=0.9, late_s=0.3, late_every=11),
                  "faults=[{kind: gripper_silent, at_s: 1.2}]")
    assert summary["outcome"] == "device_fault"
    assert summary["failure"]["device"] == "gripper"
    assert summary["failure"]["exception"] == "StaleSensorError"


class DescheduledClock(ScriptedWallClock):
    """As :class:`ScriptedWallClock`, but time also jumps by ``jump_s`` in the middle of a tick
    (on every ``every``-th reading of the clock): the process was descheduled mid-tick."""

    def __init__(self, jump_s: float, every: int) -> None:
        super().__init__(start_s=0.0)
        self.jump_s, self.every, self.reads = jump_s, every, 0

    def now(self) -> float:
        self.reads += 1
        if self.reads % self.every == 0:
            self.t += self.jump_s
        return self.t


@pytest.mark.parametrize("every", [5, 7, 11, 13, 29])
def test_a_process_descheduled_mid_tick_reads_no_stale_gripper(tmp_path: Path, every: int) -> None:
    summary = run(tmp_path, DescheduledClock(jump_s=0.8, every=every))
    assert summary["outcome"] == "success", summary["reason"]
    assert summary["overruns"] >= 1
