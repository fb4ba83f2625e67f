"""The card skills' pure rules, alone: the exploration's steps, the gripper's stillness, the
scoop's outcome, the slot correction (bt_gripper.control.card) and the slide of a held card's
imprint (bt_gripper.perception.card.SlideTracker)."""

from __future__ import annotations

import numpy as np
import pytest

from bt_gripper.control.card import (
    STILL_S,
    StillWatch,
    exploration_step_mm,
    scoop_outcome,
    slot_correction_mm,
)
from bt_gripper.perception.card import SlideTracker
from bt_gripper.perception.reference import Reference
from drivers.sim import contact as shapes
from drivers.sim.gelsight import GelSightRenderer, GelSightSimConfig

MM_PER_PX = 0.0634


def test_the_step_rule_is_the_papers_8_4_2_mm() -> None:
    remaining = (20.0, 8.5, 7.5, 6.0, 3.5, 2.5, 1.5, 0.9, -0.5)
    assert [exploration_step_mm(r, 1.0) for r in remaining] == [8.0, 8.0, 8.0, 4.0, 4.0, 2.0, 2.0, 0.0, 0.0]
    assert exploration_step_mm(-6.0, 1.0) == -4.0
    assert exploration_step_mm(1.5, 0.25) == 2.0  # never below the smallest step


def test_the_gripper_is_still_once_its_readings_span_the_still_time_without_motion() -> None:
    watch = StillWatch()
    assert not watch.still(20.0, 0.0)
    assert not watch.still(20.005, STILL_S - 0.01)  # within the jitter, not yet long enough
    assert watch.still(20.0, STILL_S)
    assert not watch.still(19.0, STILL_S + 0.1)  # it moved: the time starts again
    assert watch.still(19.0, 2 * STILL_S + 0.1)


def test_a_gripper_whose_readings_stop_advancing_is_never_still() -> None:
    watch = StillWatch()
    assert not any(watch.still(20.0, 5.0) for _ in range(100))  # a silent gripper's one reading


@pytest.mark.parametrize(("width_mm", "holding", "still", "outcome"), [
    (1.0, True, True, "held"),
    (1.0, False, True, "empty"),
    (10.0, True, True, "flat"),
    (10.0, False, True, "flat"),
    (1.0, True, False, None),
    (10.0, True, False, None),
])
def test_the_scoop_comes_to_held_empty_or_flat_once_the_jaws_stop(width_mm, holding, still, outcome) -> None:
    assert scoop_outcome(width_mm, holding, still, max_card_mm=3.0) == outcome


@pytest.mark.parametrize(("offset_mm", "sign", "shift_mm"), [
    (None, 1, 0.0), (0.6, 1, -0.6), (0.6, -1, 0.6), (3.0, 1, -1.0), (-3.0, 1, 1.0),
])
def test_the_slot_correction_makes_up_the_offset_by_at_most_the_cap(offset_mm, sign, shift_mm) -> None:
    assert slot_correction_mm(offset_mm, 1.0, sign) == pytest.approx(shift_mm)


@pytest.fixture(scope="module")
def card_frames() -> tuple[Reference, list[np.ndarray]]:
    """A card's digits sliding 0.5 mm along x per frame, then three frames of it standing still."""
    renderer = GelSightRenderer(GelSightSimConfig(noise_sigma=1.5), seed=3)
    reference = Reference.from_frames([renderer.render(np.zeros((240, 320), np.float32), frame_number=n)
                                       for n in range(10)])
    offsets_mm = [0.0, 0.5, 1.0, 1.5, 1.5, 1.5, 1.5]
    frames = [renderer.render(shapes.embossed_card("digits", (x, 0.0)), frame_number=20 + n)
              for n, x in enumerate(offsets_mm)]
    return reference, frames


def test_the_slide_is_summed_from_frame_to_frame_and_still_frames_add_nothing(card_frames) -> None:
    reference, frames = card_frames
    slide = SlideTracker(reference)
    slide.start(frames[0])
    totals = [slide.update(f) for f in frames[1:]]
    per_step_px = 0.5 / MM_PER_PX
    assert totals[2] == pytest.approx(3 * per_step_px, rel=0.15)  # three steps of ~7.9 px
    assert totals[3:] == [totals[2]] * 3  # noise alone is below the jitter: no slide
    slide.start(frames[-1])
    assert slide.slid_px == 0.0


def test_shifts_below_the_jitter_threshold_are_not_a_slide(card_frames) -> None:
    reference, frames = card_frames
    steady = SlideTracker(reference, jitter_px=100.0)
    steady.start(frames[0])
    assert steady.update(frames[1]) == 0.0
