"""Issue 25's fast paths give what the plain computations they replace give.

Each shortcut of the simulated trial's hot loop (the contact measurement shared between
detectors, the frame-health checks, the runner's tick) is pinned here to the straightforward
computation, on real frames (tests/data/real_gelsight) and rendered ones, so that a change
that makes a shortcut differ fails here, not as a changed trial somewhere downstream.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
from doubles import FakeRobot, registry
from gelsight_frames import DATA, MM_PER_PX, read

from bt_gripper.engine.harness import DryRun
from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.runner import Runner
from bt_gripper.perception.config import ContactParams
from bt_gripper.perception.contact import ContactDetector
from bt_gripper.perception.reference import Reference
from drivers import frame_health
from drivers.sim import contact as shapes
from drivers.sim.gelsight import GelSightRenderer, GelSightSimConfig

MARKERS = DATA / "feats_markers"
EMPTY = np.zeros((240, 320), np.float32)


def frozen(image: np.ndarray) -> np.ndarray:
    """A camera's frame: a read-only array that owns its pixels."""
    out = image.copy()
    out.setflags(write=False)
    return out


def same_measurement(a: object, b: object) -> bool:
    fields = ("area_px", "area_mm2", "centroid_px", "ellipse", "blobs", "peak_grey", "max_depth_mm")
    return all(getattr(a, f) == getattr(b, f) for f in fields) and np.array_equal(
        a.working_mask, b.working_mask)  # type: ignore[attr-defined]


@pytest.fixture(scope="module")
def marker_frames() -> tuple[np.ndarray, list[np.ndarray]]:
    return read(MARKERS / "reference_other_session.png"), [
        read(MARKERS / "cuboid_pressed.png"), read(MARKERS / "reference_other_session.png")]


# ---------------------------------------------------------------- shared contact measurement


def test_a_frame_measured_by_a_sibling_detector_is_not_measured_again(marker_frames) -> None:
    ref_image, frames = marker_frames
    # Two skills' detectors: references equal in value, made separately (as two readers do).
    first = ContactDetector(Reference.from_frames([ref_image]), ContactParams(), mm_per_px=MM_PER_PX)
    second = ContactDetector(Reference.from_frames([ref_image]), ContactParams(), mm_per_px=MM_PER_PX)
    for image in frames:
        frame = frozen(image)
        measured = first.measure(frame)
        assert second.measure(frame) is measured  # shared, not measured again
        assert same_measurement(measured, second._measure(frame))  # what measuring gives


def test_other_settings_or_references_or_writable_frames_measure_afresh(marker_frames) -> None:
    ref_image, (pressed, _) = marker_frames
    reference = Reference.from_frames([ref_image])
    frame = frozen(pressed)
    plain = ContactDetector(reference, ContactParams(), mm_per_px=MM_PER_PX)
    measured = plain.measure(frame)
    stricter = ContactDetector(reference, ContactParams(threshold_grey=40.0), mm_per_px=MM_PER_PX)
    assert stricter.measure(frame) is not measured
    other_ref = Reference.from_frames([np.clip(ref_image.astype(np.int16) + 3, 0, 255).astype(np.uint8)])
    assert ContactDetector(other_ref, ContactParams(), mm_per_px=MM_PER_PX).measure(frame) is not measured
    # A writable frame can change between two reads: it is always measured.
    writable = pressed.copy()
    first = plain.measure(writable)
    writable[:] = ref_image
    again = plain.measure(writable)
    assert first.area_px > 1000 and again.area_px < first.area_px
    assert same_measurement(again, plain._measure(ref_image))


# ---------------------------------------------------------------- frame health


def plain_checks(sample: np.ndarray, previous: np.ndarray) -> tuple[float, float]:
    return float(sample.mean()), float(np.abs(sample.astype(np.int16) - previous).mean())


@pytest.mark.parametrize("seed", range(5))
def test_frame_health_sums_are_numpys_mean_and_mean_abs_difference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a, b = (rng.integers(0, 256, (240, 320, 3), dtype=np.uint8) for _ in range(2))
    sa, sb = frame_health._subsample(a), frame_health._subsample(b)
    np.testing.assert_array_equal(sa, a[::4, ::4])
    mean, mad = plain_checks(sa, sb)
    assert frame_health._mean(sa) == mean
    assert frame_health._mean_abs_difference(sa, sb, False) == mad


@pytest.mark.parametrize("shape", [(240, 320, 3), (480, 640, 3), (240, 320), (241, 322, 3), (8, 12, 4),
                                   (3, 5, 3)])
def test_frame_health_subsample_is_every_fourth_pixel(shape: tuple[int, ...]) -> None:
    image = np.random.default_rng(1).integers(0, 256, shape, dtype=np.uint8)
    sample = frame_health._subsample(image)
    np.testing.assert_array_equal(sample, image[::4, ::4])
    assert sample.flags.c_contiguous


def test_frame_health_on_real_and_rendered_frames_is_the_plain_computation(marker_frames) -> None:
    renderer = GelSightRenderer(GelSightSimConfig(markers=True), seed=4)
    images = [*marker_frames[1], renderer.render(EMPTY, frame_number=1),
              renderer.render(shapes.sphere(4.0, 0.5, (1.0, -0.5)), frame_number=2)]
    for image, previous in zip(images, images[1:] + images[:1], strict=True):
        sample, before = frame_health._subsample(image), frame_health._subsample(previous)
        mean, mad = plain_checks(sample, before)
        assert frame_health._mean(sample) == mean
        assert frame_health._mean_abs_difference(sample, before, False) == mad


def test_the_same_image_object_again_is_frozen_only_when_no_one_can_have_changed_it() -> None:
    class Camera:
        name, fps, mm_per_px, resolution = "tactile", 25.0, MM_PER_PX, (320, 240)

        def __init__(self, image: np.ndarray) -> None:
            self.image, self.number = image, 0

        def connect(self) -> None: ...

        def latest(self):  # type: ignore[no-untyped-def]
            from drivers.base import TactileFrame

            self.number += 1
            return TactileFrame(self.image, self.number / 25.0, self.number + 100)

    config = frame_health.FrameHealthConfig(periods=2)
    for image, stale in ((frozen(read(MARKERS / "cuboid_pressed.png")), True),
                         (read(MARKERS / "cuboid_pressed.png"), False)):
        camera = Camera(image)
        guard = frame_health.FrameHealthGuard(camera, config, now=lambda c=camera: c.number / 25.0)
        guard.connect()
        guard.latest()
        if not stale:
            image[::4, ::4] += 1  # changed in place between two frames: not frozen
        if stale:
            with pytest.raises(Exception, match="frozen frames"):
                guard.latest()
        else:
            guard.latest()


# ---------------------------------------------------------------- the runner's tick


TREE = """\
    name: t
    root:
      sequence:
        children:
          - parallel:
              children:
                - skill: mover
                  name: arm
                  with: {ticks: 20}
                - sequence:
                    children:
                      - wait: {seconds: 0.1}
                      - skill: boom
          - skill: mover
            name: never
"""


def run_events(monkeypatch: pytest.MonkeyPatch, plain: bool) -> tuple[object, list[dict[str, object]]]:
    with monkeypatch.context() as m:
        if plain:
            m.setattr(Runner, "_tick_tree", lambda self: self.behaviour_tree.tick())
        tree = TreeLoader(registry(), {}).load_text(textwrap.dedent(TREE), "<test>")
        run = DryRun(tree, robot=FakeRobot())
        result = run.run(max_ticks=60)
    events = [{k: v for k, v in e.items() if "wall" not in k} for e in run.runner.recorder.events]
    return (result.outcome, result.ticks, result.failure.node if result.failure else None), events


def test_the_runners_tick_records_what_py_trees_tick_records(monkeypatch: pytest.MonkeyPatch) -> None:
    fast = run_events(monkeypatch, plain=False)
    plain = run_events(monkeypatch, plain=True)
    assert fast[0] == plain[0] and fast[0][0] == "failure"
    assert [e for e in fast[1] if e.get("kind") == "status"] == [
        e for e in plain[1] if e.get("kind") == "status"]
    assert len([e for e in fast[1] if e.get("kind") == "status"]) > 5
