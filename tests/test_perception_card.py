"""Card edges and digit presence on rendered frames of both faces of an embossed card."""

from __future__ import annotations

import numpy as np
import pytest

from bt_gripper.perception.card import CardDetector
from bt_gripper.perception.config import CardParams
from bt_gripper.perception.reference import Reference
from drivers.sim import contact as shapes
from drivers.sim.gelsight import GelSightRenderer, GelSightSimConfig

MM_PER_PX = 0.0634
EMPTY = np.zeros((240, 320), np.float32)


@pytest.fixture(scope="module", params=[False, True], ids=["plain", "markers"])
def sensor(request) -> tuple[GelSightRenderer, CardDetector]:
    renderer = GelSightRenderer(GelSightSimConfig(markers=request.param, noise_sigma=1.5),
                                seed=21)
    reference = Reference.from_frames([renderer.render(EMPTY) for _ in range(10)])
    return renderer, CardDetector(reference, CardParams())


@pytest.mark.parametrize(("offset_mm", "angle_deg"), [((0.0, 0.0), 0.0), ((20.0, 0.0), 0.0),
                                                      ((-30.0, 2.0), 0.0), ((0.0, 0.0), 5.0)])
def test_digit_face_is_found(sensor, offset_mm, angle_deg):
    renderer, detector = sensor
    frame = renderer.render(shapes.embossed_card("digits", offset_mm, angle_deg))
    edges = detector.edges(frame)
    digits = detector.digits(frame, edges)
    assert edges.edge_px >= CardParams().min_edge_px
    assert digits.present and digits.confidence > 0.5 and digits.score > 0.0


@pytest.mark.parametrize("press_mm", [0.15, -0.2])
def test_back_face_has_no_digits(sensor, press_mm):
    """The back shows the same characters recessed and mirrored: edges, but no digits."""
    renderer, detector = sensor
    frame = renderer.render(shapes.embossed_card("back", (5.0, 0.0), press_mm=max(press_mm, 0.1)))
    edges = detector.edges(frame)
    digits = detector.digits(frame, edges)
    assert edges.edge_px > 0
    assert not digits.present and digits.score < 0.0 and digits.confidence > 0.5


def test_only_the_tops_of_the_digits_touching_is_the_digit_face(sensor):
    renderer, detector = sensor
    frame = renderer.render(shapes.embossed_card("digits", press_mm=-0.2))
    assert detector.digits(frame).present


@pytest.mark.parametrize("height", [
    shapes.embossed_card("back", recess_mm=0.0),   # a flat back: nothing to feel
    EMPTY,                                          # no contact at all
    shapes.embossed_card("digits", (0.0, 20.0)),    # only the card's upper edge in view
], ids=["flat_back", "no_contact", "edge_only"])
def test_no_digits_without_raised_characters(sensor, height):
    renderer, detector = sensor
    digits = detector.digits(renderer.render(height))
    assert not digits.present
    assert 0.0 <= digits.confidence <= 1.0


@pytest.mark.parametrize("shift_mm", [-3.0, 2.0, 4.0])
def test_upper_edge_follows_the_card(sensor, shift_mm):
    renderer, detector = sensor
    base = detector.edges(renderer.render(shapes.embossed_card("digits")))
    moved = detector.edges(renderer.render(shapes.embossed_card("digits", (0.0, shift_mm))))
    assert base.top_px is not None and moved.top_px is not None
    assert moved.upper_edge_y_px == moved.top_px
    assert moved.top_px - base.top_px == pytest.approx(shift_mm / MM_PER_PX, abs=3.0)


@pytest.mark.parametrize("shift_mm", [-2.0, -4.0, -8.0])
def test_last_digit_edge_follows_the_exploration_step(sensor, shift_mm):
    """The paper's exploration steps of 2, 4 and 8 mm move the last digit's edge in x."""
    renderer, detector = sensor
    start = (-30.0, 0.0)   # the end of the number line is in view
    base = detector.edges(renderer.render(shapes.embossed_card("digits", start)))
    moved = detector.edges(renderer.render(
        shapes.embossed_card("digits", (start[0] + shift_mm, 0.0))))
    assert base.right_px is not None and moved.right_px is not None
    assert base.right_px < 300
    # On a marker gel the filled dots blur the edge a little: 0.45 mm instead of 0.25 mm.
    tolerance_px = 7.0 if detector.marker_gel else 4.0
    assert moved.right_px - base.right_px == pytest.approx(shift_mm / MM_PER_PX, abs=tolerance_px)


def test_no_contact_has_no_edges(sensor):
    renderer, detector = sensor
    edges = detector.edges(renderer.render(EMPTY))
    assert edges.edge_px == 0 and edges.top_px is None and edges.left_px is None


def test_polarity_setting_flips_the_decision(sensor):
    renderer, detector = sensor
    flipped = CardDetector(detector.reference, CardParams(digit_polarity=-1))
    frame = renderer.render(shapes.embossed_card("digits"))
    assert detector.digits(frame).present
    assert not flipped.digits(frame).present
