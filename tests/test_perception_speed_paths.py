"""The contact detector's fast paths give the same values as the plain computations they replace.

The default method's speed work (issue 11) kept every result: these tests pin each shortcut to
the straightforward computation on the real frames (tests/data/real_gelsight), so a change
that makes a shortcut differ fails here, not only somewhere downstream.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from gelsight_frames import DATA, MM_PER_PX, read

from bt_gripper.perception.config import ContactParams
from bt_gripper.perception.contact import (
    WORK_SCALE,
    ContactDetector,
    MarkerFiller,
    _low_quantiles,
    _median_rows,
)
from bt_gripper.perception.difference import DifferenceImage
from bt_gripper.perception.reference import Reference

MARKERS = DATA / "feats_markers"
BALLS = DATA / "gelslam_balls"
DIGIT = DATA / "tactile_mnist_digit"


def half(image: np.ndarray) -> np.ndarray:
    h, w = image.shape[:2]
    return cv2.resize(image, (w // WORK_SCALE, h // WORK_SCALE), interpolation=cv2.INTER_AREA)


@pytest.fixture(scope="module")
def marker_detector() -> ContactDetector:
    reference = Reference.from_frames([read(MARKERS / "reference_other_session.png")])
    detector = ContactDetector(reference, ContactParams(), mm_per_px=MM_PER_PX)
    assert detector.marker_gel
    return detector


@pytest.mark.parametrize("name", ["cuboid_pressed.png", "reference_other_session.png"])
def test_marker_fill_of_the_8bit_frame_equals_the_float_fill(name):
    filler = MarkerFiller(ContactParams())
    small = half(read(MARKERS / name))
    dots = filler.mask(small)
    assert filler.count(dots) > 20  # a marker gel: there is something to fill
    expected = filler.fill(small.astype(np.float32), dots)
    np.testing.assert_array_equal(filler.fill_u8(small, dots), expected)
    # ... also into work buffers holding another frame's values.
    out = np.full(small.shape, 7.0, np.float32)
    scratch = np.full(small.shape, -3.0, np.float32)
    assert filler.fill_u8(small, dots, out, scratch) is out
    np.testing.assert_array_equal(out, expected)


@pytest.mark.parametrize("size", [1, 3, 4, 5, 19, 20, 21, 300, 1200, 4800])
def test_low_quantiles_are_numpys_partition_values(size):
    rng = np.random.default_rng(size)
    for sample in (rng.random(size, np.float32) * 40, np.round(rng.random(size) * 5).astype(np.float32)):
        expected = np.partition(sample, (size // 20, size // 4))[[size // 20, size // 4]]
        assert _low_quantiles(sample.copy()) == (float(expected[0]), float(expected[1]))


@pytest.mark.parametrize("rows", [1, 2, 3, 299, 300])
def test_median_rows_is_numpys_median(rows):
    samples = np.random.default_rng(rows).normal(0.0, 9.0, (rows, 3))
    np.testing.assert_array_equal(_median_rows(samples), np.median(samples, axis=0))


def test_results_do_not_depend_on_the_frame_before(marker_detector):
    """The work buffers reused from frame to frame carry nothing over: a frame reads the same
    after any other, and a difference handed out is not overwritten by the next frame."""
    cuboid = read(MARKERS / "cuboid_pressed.png")
    other = read(MARKERS / "reference_other_session.png")
    first = marker_detector.measure(cuboid)
    diff = marker_detector.difference(cuboid)
    kept = diff.copy()
    marker_detector.measure(other)
    again = marker_detector.measure(cuboid)
    marker_detector.difference(other)
    np.testing.assert_array_equal(diff, kept)
    np.testing.assert_array_equal(marker_detector.difference(cuboid), kept)
    np.testing.assert_array_equal(again.working_mask, first.working_mask)
    assert (again.area_px, again.centroid_px, again.ellipse, again.blobs, again.peak_grey) == (
        first.area_px, first.centroid_px, first.ellipse, first.blobs, first.peak_grey)


def test_full_size_mask_is_the_working_mask_enlarged(marker_detector):
    measured = marker_detector.measure(read(MARKERS / "cuboid_pressed.png"))
    assert measured.area_px > 0.1 * 320 * 240
    mask = measured.mask
    assert mask.shape == (240, 320) and mask.dtype == np.uint8
    block = np.ones((WORK_SCALE, WORK_SCALE), np.uint8)
    np.testing.assert_array_equal(mask, np.kron(measured.working_mask, block))
    assert np.count_nonzero(mask) == measured.area_px
    assert measured.mask is mask  # made once


def test_no_contact_frames_take_the_short_way_to_the_same_result():
    """Frames with no pixel above the floor return before masking: the full path would have
    found nothing either."""
    reference = Reference.from_frames([read(DIGIT / "nocontact_00.png")])
    detector = ContactDetector(reference, ContactParams(), mm_per_px=MM_PER_PX)
    short = 0
    for name in ("nocontact_01.png", "nocontact_02.png", "nocontact_03.png", "nocontact_55.png"):
        frame = read(DIGIT / name)
        magnitude = detector.magnitude(frame)
        floor = detector._floor(magnitude)
        measured = detector.measure(frame)
        if float(magnitude.max()) <= floor:
            short += 1
            assert cv2.countNonZero(detector._difference_mask(magnitude, floor)) == 0
        assert measured.area_px == 0 and measured.blobs == 0 and measured.centroid_px is None
        assert measured.peak_grey == pytest.approx(float(magnitude.max()))
        assert measured.mask.shape == (240, 320) and not measured.mask.any()
    assert short >= 1  # the short way is taken at all


def test_every_real_frame_reads_as_the_full_path_reads_it():
    """The default method's result equals the unshortened steps (mask of the colour change,
    then closing, filling and cleaning) on every real frame whose reference fits."""
    sets = [(BALLS / "reference.png", sorted(BALLS.glob("*.png"))),
            (DIGIT / "nocontact_00.png", sorted(DIGIT.glob("*.png")))]
    for reference_path, paths in sets:
        detector = ContactDetector(Reference.from_frames([read(reference_path)]), ContactParams(),
                                   mm_per_px=MM_PER_PX)
        for path in paths:
            frame = read(path)
            magnitude = detector.magnitude(frame)
            floor = detector._floor(magnitude)
            assert floor <= detector.params.threshold_grey, path.name
            peak = float(magnitude.max())
            full = detector._measurement(detector._difference_mask(magnitude, floor), peak, None)
            measured = detector.measure(frame)
            np.testing.assert_array_equal(measured.working_mask, full.working_mask, err_msg=path.name)
            assert (measured.area_px, measured.blobs, measured.centroid_px) == (
                full.area_px, full.blobs, full.centroid_px), path.name


@pytest.mark.parametrize("offset_bgr", [(4, -3, 5), (-6, -6, -6), (9, 0, -9)])
def test_difference_magnitude_with_drift_equals_the_shifted_reference_sum(offset_bgr):
    """The raw magnitude against the drift-shifted reference (a lookup table) is the plain
    saturated sum |frame - (reference + offset)| over B, G, R."""
    reference_image = read(BALLS / "reference.png")
    image = DifferenceImage(Reference.from_frames([reference_image]))
    frame = np.clip(read(BALLS / "ball_6.310mm_00.png").astype(np.int16) + np.int16(offset_bgr), 0, 255)
    frame = frame.astype(np.uint8)
    offset = np.rint(image.drift_bgr(frame)).astype(int)
    assert np.any(offset)
    shifted = cv2.add(reference_image, (int(offset[0]), int(offset[1]), int(offset[2]), 0))
    expected = np.minimum(cv2.absdiff(frame, shifted).astype(np.int32).sum(axis=2), 255).astype(np.uint8)
    np.testing.assert_array_equal(image.magnitude(frame), expected)


def test_difference_magnitude_stays_right_as_the_drift_wanders():
    """Shifted references are kept per offset: more offsets than are kept, each seen twice in
    turn, all read as the plain sum."""
    reference_image = read(BALLS / "reference.png")
    image = DifferenceImage(Reference.from_frames([reference_image]))
    base = read(BALLS / "ball_9.500mm_07.png").astype(np.int16)
    offsets = [(b, g, -b) for b in range(-6, 7, 2) for g in (-3, 4)]  # 14 offsets
    for offset_bgr in offsets + offsets[::-1]:
        frame = np.clip(base + np.int16(offset_bgr), 0, 255).astype(np.uint8)
        offset = np.rint(image.drift_bgr(frame)).astype(int)
        shifted = cv2.add(reference_image, (int(offset[0]), int(offset[1]), int(offset[2]), 0))
        expected = np.minimum(cv2.absdiff(frame, shifted).astype(np.int32).sum(axis=2), 255).astype(np.uint8)
        np.testing.assert_array_equal(image.magnitude(frame), expected, err_msg=str(offset_bgr))


def test_pyramid_step_of_the_texture_cue_is_opencvs_pyrdown(marker_detector):
    """The texture cue's own pyramid step (a filter, not OpenCV's thread pool) is cv2.pyrDown
    to float rounding, on the cuboid's difference (3 channels) and on its magnitude (1)."""
    cuboid = read(MARKERS / "cuboid_pressed.png")
    diff = marker_detector.difference(cuboid)
    for image in (diff, marker_detector.magnitude(cuboid)):
        expected = cv2.pyrDown(image)
        got = marker_detector._pyr_down(image)
        assert got.shape == expected.shape
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5 * float(np.abs(expected).max()))
    # ... and the texture energy it gives is the one of OpenCV's pyramid.
    h, w = diff.shape[:2]
    low = cv2.pyrUp(cv2.pyrDown(diff), dstsize=(w, h))
    energy = cv2.blur(cv2.pyrDown(cv2.transform(cv2.absdiff(diff, low), np.ones((1, 3), np.float32))), (3, 3))
    np.testing.assert_allclose(marker_detector.texture(diff, None), energy, rtol=0, atol=1e-4)
