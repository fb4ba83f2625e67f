"""Camera faults: frozen (by content and by sequence), black and saturated frames are device
faults after a configured number of frame periods; every frame wait is bounded; the MPC
ignores areas the gel cannot show."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from bt_gripper.cli import main
from bt_gripper.control.mpc_config import MpcConfig
from bt_gripper.control.tactile_mpc import TactileMpc
from drivers.base import StaleSensorError, TactileFrame, TactileSensor
from drivers.fakes.cell import FakeCell
from drivers.fakes.recorded_camera import synthetic_frames, write_video
from drivers.frame_health import FrameFaultError, FrameHealthConfig, FrameHealthGuard

ROOT = Path(__file__).resolve().parent.parent
FPS = 25.0


class ScriptedCamera(TactileSensor):
    """Hands out the frames a test puts in ``frame`` (no I/O)."""

    name = "tactile"

    def __init__(self) -> None:
        self.frame = TactileFrame(np.zeros((24, 32, 3), np.uint8), 0.0, 0)

    def connect(self) -> None:
        pass

    def close(self) -> None:
        pass

    def latest(self) -> TactileFrame:
        return self.frame

    @property
    def resolution(self) -> tuple[int, int]:
        return 32, 24

    @property
    def mm_per_px(self) -> float:
        return 0.0634

    @property
    def fps(self) -> float:
        return FPS


class Stream:
    """A guarded scripted camera fed frame by frame on its own clock."""

    def __init__(self, **health: Any) -> None:
        self.t = 0.0
        self.camera = ScriptedCamera()
        self.guard = FrameHealthGuard(self.camera, FrameHealthConfig(**health), lambda: self.t)
        self.guard.connect()
        self.number = 0
        self.rng = np.random.default_rng(3)

    def live(self) -> np.ndarray:
        return np.clip(120 + self.rng.normal(0, 1.2, (24, 32, 3)), 0, 255).astype(np.uint8)

    def deliver(self, image: np.ndarray) -> TactileFrame:
        self.t += 1 / FPS
        self.camera.frame = TactileFrame(image, self.t, self.number)
        self.number += 1
        return self.guard.latest()


def test_a_live_stream_passes() -> None:
    s = Stream()
    for _ in range(100):
        s.deliver(s.live())


@pytest.mark.parametrize(("make", "error", "bad_frames"), [
    # the same image under new numbers: the frame it repeats is the first frozen period
    (lambda s, img: img, StaleSensorError, 3),
    (lambda s, img: np.zeros_like(img), FrameFaultError, 4),
    (lambda s, img: np.full_like(img, 255), FrameFaultError, 4),
])
def test_bad_frames_fault_after_the_configured_periods(make: Any, error: type,
                                                       bad_frames: int) -> None:
    s = Stream(periods=4, startup_frames=0)
    for _ in range(20):
        frozen = s.deliver(s.live()).image
    for _ in range(bad_frames - 1):
        s.deliver(make(s, frozen))
    with pytest.raises(error) as info:
        s.deliver(make(s, frozen))
    assert info.value.device == "tactile" and "4 frame periods" in str(info.value)


def test_frozen_frames_seen_only_now_and_then_count_the_periods_since_the_frame_seen_before() -> None:
    """Found by the fault sweep: while no skill reads the camera it is looked at one frame in
    ``watch_periods``; a repeat of the frame seen before then spans all the periods between."""
    s = Stream(periods=5, startup_frames=0)
    for _ in range(20):
        s.deliver(s.live())

    def skip(n: int, image: np.ndarray) -> None:  # frames nobody reads
        for _ in range(n):
            s.t += 1 / FPS
            s.number += 1
        s.camera.frame = TactileFrame(image, s.t, s.number - 1)

    frozen = s.live()
    skip(5, frozen)
    s.guard.latest()  # the first look at the frozen image: nothing to compare it with yet
    skip(5, frozen)
    with pytest.raises(StaleSensorError, match="6 frame periods"):
        s.guard.latest()  # the second look, five frame numbers later: frozen for 6 periods


def test_a_stream_whose_number_does_not_advance_is_stale() -> None:
    s = Stream(periods=5)
    s.deliver(s.live())
    s.t += 4 / FPS
    s.guard.latest()
    s.t += 1.01 / FPS
    with pytest.raises(StaleSensorError, match="has not advanced"):
        s.guard.latest()


def test_dark_start_up_frames_are_allowed() -> None:
    s = Stream(periods=3, startup_frames=10)
    for _ in range(10):
        s.deliver(np.zeros((24, 32, 3), np.uint8))
    s.deliver(s.live())


# --------------------------------------------------------------------------- whole runs


def run(tmp_path: Path, *args: str) -> tuple[int, dict[str, Any]]:
    record = tmp_path / "record"
    code = main(["--tree", "singulation", "--record", str(record), "--max-seconds", "40", *args])
    return code, json.loads((record / "summary.json").read_text())


def test_black_frames_from_the_start_are_a_fault_after_the_start_up_frames(tmp_path: Path) -> None:
    code, summary = run(tmp_path, "--fault", "black_frames@0")
    assert code == 3 and summary["outcome"] == "device_fault"
    assert summary["failure"]["device"] == "tactile" and "black" in summary["failure"]["reason"]
    # 15 start-up frames plus 5 frame periods at 25 fps: found by the per-tick watch, before
    # capture_reference would wait on them.
    assert summary["tree_time_s"] <= (15 + 5) / FPS + 0.05


def test_frozen_frames_during_the_mpc_are_a_fault_within_frame_periods(tmp_path: Path) -> None:
    code, summary = run(tmp_path, "--fault", "duplicated_frames@6")
    assert code == 3 and summary["failure"]["device"] == "tactile"
    assert "frozen" in summary["failure"]["reason"]
    assert summary["failure"]["time_s"] < 6.0 + 7 / FPS


def test_capture_reference_waits_for_usable_frames_a_bounded_time(tmp_path: Path) -> None:
    # Frame health off for darkness: the skill's own bound must still end the wait.
    code, summary = run(tmp_path, "--fault", "black_frames@0",
                        "--set", "sim.tactile.frame_health.startup_frames=1000000",
                        "--set", "skills.frame_wait_s=0.5")
    assert code == 3 and summary["failure"]["exception"] == "DeviceTimeoutError"
    assert "skills.frame_wait_s" in summary["failure"]["reason"]


def test_the_mpc_ignores_whole_frame_and_jumping_areas() -> None:
    cfg = MpcConfig(c_desired_px=5500.0)
    trusting, screened = TactileMpc(cfg), TactileMpc(cfg)
    for mpc in (trusting, screened):
        mpc.reset(width_mm=30.0, contact_area_px=5500.0)
    for bad in (76_800.0, 5500.0 + 60_000.0):
        base = trusting.step(width_mm=30.0)
        step = screened.step(contact_area_px=bad, area_age_s=0.0, width_mm=30.0)
        assert not step.measured
        assert step.goal == base.goal  # the width goal is the same as with no frame at all
    assert screened.stats.implausible == 2 and screened.implausible == 2
    ok = screened.step(contact_area_px=5600.0, area_age_s=0.0, width_mm=30.0)
    assert ok.measured


# --------------------------------------------------------------------------- real backend

REAL_TREE = """\
name: real_frozen_camera
root:
  selector:
    children:
      - skill: capture_reference
        with: {frames: 30}
      - skill: open_gripper
        with: {width_mm: 20, speed_mm_s: 100}
"""


@pytest.fixture
def frozen_cell(tmp_path: Path) -> Iterator[Path]:
    with FakeCell(tmp_path / "fakes") as cell:
        assert cell.recording is not None
        write_video(cell.recording, synthetic_frames(1, size_px=(410, 308)) * 40)
        base = yaml.safe_load((ROOT / "configs" / "hardware.yaml").read_text())
        base.pop("include", None)
        config = cell.config(base)
        config.update(yaml.safe_load((ROOT / "configs" / "mpc.yaml").read_text()))
        (tmp_path / "fake_hardware.yaml").write_text(yaml.safe_dump(config), encoding="utf-8")
        (tmp_path / "tree.yaml").write_text(REAL_TREE, encoding="utf-8")
        yield tmp_path


def test_real_frozen_camera_is_a_device_fault(frozen_cell: Path) -> None:
    record = frozen_cell / "record"
    code = main(["--tree", str(frozen_cell / "tree.yaml"), "--config",
                 str(frozen_cell / "fake_hardware.yaml"), "--record", str(record),
                 "--max-seconds", "10"])
    assert code == 3
    summary = json.loads((record / "summary.json").read_text())
    assert summary["failure"]["device"] == "tactile" and "frozen" in summary["failure"]["reason"]
    events = [json.loads(line) for line in (record / "events.jsonl").read_text().splitlines()]
    assert not any(e["kind"] == "command" and not e.get("safe_stop") for e in events)
