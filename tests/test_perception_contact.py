"""Contact area, centroid and ellipse on rendered GelSight frames with known ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bt_gripper.errors import ConfigFieldError
from bt_gripper.perception.config import ContactParams, TactileConfig
from bt_gripper.perception.contact import ContactDetector
from bt_gripper.perception.reference import Reference
from drivers.sim import contact as shapes
from drivers.sim.gelsight import GelSightRenderer, GelSightSimConfig

MM_PER_PX = 0.0634
SHAPE = (240, 320)
FRAME_PX = SHAPE[0] * SHAPE[1]
EMPTY = np.zeros(SHAPE, np.float32)


def make_renderer(markers: bool, seed: int) -> GelSightRenderer:
    # sigma 1.5 grey levels: the upper end of the real GelSight Mini's temporal noise.
    return GelSightRenderer(GelSightSimConfig(markers=markers, noise_sigma=1.5), seed=seed)


@pytest.fixture(scope="module", params=[False, True], ids=["plain", "markers"])
def sensor(request) -> tuple[GelSightRenderer, ContactDetector]:
    renderer = make_renderer(request.param, seed=11)
    reference = Reference.from_frames([renderer.render(EMPTY) for _ in range(10)])
    return renderer, ContactDetector(reference, ContactParams(), mm_per_px=MM_PER_PX)


PRESSES = {
    "ball_r4_0.3": lambda: shapes.sphere(4.0, 0.3, (1.0, -0.5)),
    "ball_r4_1.0": lambda: shapes.sphere(4.0, 1.0, (-2.0, 1.0)),
    "ball_r6_0.5": lambda: shapes.sphere(6.0, 0.5, (0.5, 0.5)),
    "ball_r10_0.3": lambda: shapes.sphere(10.0, 0.3, (0.0, 0.0)),
    "ball_r10_1.0": lambda: shapes.sphere(10.0, 1.0, (1.0, -1.0)),
    "seed_ellipsoid": lambda: shapes.ellipsoid((6.0, 3.0, 5.0), 0.6, (1.0, -1.0), 30.0),
    "small_ellipsoid": lambda: shapes.ellipsoid((4.0, 2.0, 3.0), 0.3, (-2.0, 1.0), 70.0),
    "two_balls": lambda: np.maximum(shapes.sphere(3.0, 0.4, (-4.0, 0.0)),
                                    shapes.sphere(3.0, 0.4, (4.0, 1.0))),
}
FLAT_PRESSES = {
    "rounded_box": lambda: shapes.box((6.0, 4.0), 0.4, edge_radius_mm=0.5),
    "large_box": lambda: shapes.box((12.0, 8.0), 0.2, (0.0, 0.0), 5.0),
}


@pytest.mark.parametrize("name", sorted(PRESSES))
def test_area_within_ten_percent(sensor, name):
    renderer, detector = sensor
    height = PRESSES[name]()
    true_px = int(np.count_nonzero(height > 0))
    measured = detector.measure(renderer.render(height))
    # With markers (6.3 px dots as on a real gel) a small contact loses a little under them.
    small_with_markers = detector.marker_gel and true_px < 2000
    assert measured.area_px == pytest.approx(true_px, rel=0.12 if small_with_markers else 0.10)
    assert measured.area_mm2 == pytest.approx(measured.area_px * MM_PER_PX**2)
    assert measured.blobs == (2 if name == "two_balls" else 1)


@pytest.mark.parametrize("name", sorted(FLAT_PRESSES))
def test_flat_faces_within_sixteen_percent_without_markers(name):
    """Flat faces read a little large: the rim is a narrow peak on the edge and the gel's lit
    sag beside it (the renderer matches real frames' broad-imprint contrast) joins the mask."""
    renderer = make_renderer(False, seed=4)
    reference = Reference.from_frames([renderer.render(EMPTY) for _ in range(10)])
    detector = ContactDetector(reference, ContactParams(), mm_per_px=MM_PER_PX)
    height = FLAT_PRESSES[name]()
    measured = detector.measure(renderer.render(height))
    true_px = np.count_nonzero(height > 0)
    assert true_px <= measured.area_px <= 1.16 * true_px


def test_area_grows_with_the_squeeze(sensor):
    renderer, detector = sensor
    areas = [detector.measure(renderer.render(shapes.sphere(6.0, d))).area_px
             for d in (0.2, 0.4, 0.6, 0.8)]
    assert areas == sorted(areas) and areas[0] < areas[-1] / 2


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_empty_frames_read_under_one_percent(seed):
    for markers in (False, True):
        renderer = make_renderer(markers, seed)
        reference = Reference.from_frames([renderer.render(EMPTY) for _ in range(10)])
        detector = ContactDetector(reference, ContactParams(), mm_per_px=MM_PER_PX)
        for _ in range(5):
            measured = detector.measure(renderer.render(EMPTY))
            assert measured.area_px < 0.01 * FRAME_PX
            assert measured.area_px == 0 or measured.ellipse is not None


def drifted(frame: np.ndarray, offset_bgr: tuple[float, float, float],
            gradient_grey: float) -> np.ndarray:
    """The frame with uniform and left-to-right illumination drift (LEDs warming up)."""
    ramp = np.linspace(-gradient_grey / 2, gradient_grey / 2, frame.shape[1], dtype=np.float32)
    out = frame.astype(np.float32) + np.asarray(offset_bgr, np.float32) + ramp[None, :, None]
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


@pytest.mark.parametrize(("offset_bgr", "gradient_grey"), [((4.0, -3.0, 6.0), 0.0),
                                                           ((2.0, 2.0, 2.0), 4.0),
                                                           ((-5.0, -5.0, -5.0), 3.0)])
def test_slow_illumination_drift(sensor, offset_bgr, gradient_grey):
    renderer, detector = sensor
    empty = detector.measure(drifted(renderer.render(EMPTY), offset_bgr, gradient_grey))
    assert empty.area_px < 0.01 * FRAME_PX
    ball = shapes.sphere(6.0, 0.5)
    pressed = detector.measure(drifted(renderer.render(ball), offset_bgr, gradient_grey))
    assert pressed.area_px == pytest.approx(np.count_nonzero(ball > 0), rel=0.10)


def stepped(frame: np.ndarray, grey: float) -> np.ndarray:
    """The frame's right quarter brighter by ``grey``: drift no smooth model follows."""
    out = frame.astype(np.float32)
    out[:, 3 * frame.shape[1] // 4:] += np.float32(grey)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def test_adapted_reference_follows_drift_outside_contact():
    renderer = make_renderer(False, seed=5)
    reference = Reference.from_frames([renderer.render(EMPTY) for _ in range(10)])
    ball = shapes.sphere(6.0, 0.5)
    contact = ((ball > 0) * 255).astype(np.uint8)
    frame = stepped(renderer.render(ball), 12.0)
    adapted = reference
    for _ in range(6):
        adapted = adapted.adapted(frame, rate=0.5, contact_mask=contact)
    change = adapted.mean_bgr - reference.mean_bgr
    assert change[:, -5:].mean() > 10.0 and abs(change[:, :5].mean()) < 1.0
    assert np.abs(change[contact > 0]).max() == 0.0
    assert reference.mean_bgr.flags.writeable is False
    # A step in the lighting (a smooth drift model cannot remove it) reads as contact against
    # the old reference, not against the adapted one.
    stepped_empty = stepped(renderer.render(EMPTY), 12.0)
    stale = ContactDetector(reference, ContactParams(), mm_per_px=MM_PER_PX)
    fresh = ContactDetector(adapted, ContactParams(), mm_per_px=MM_PER_PX)
    assert stale.measure(stepped_empty).area_px > 0.01 * FRAME_PX
    assert fresh.measure(stepped_empty).area_px < 0.01 * FRAME_PX


def test_centroid_and_ellipse_of_a_turned_ellipsoid():
    renderer = make_renderer(False, seed=6)
    reference = Reference.from_frames([renderer.render(EMPTY) for _ in range(10)])
    detector = ContactDetector(reference, ContactParams(), mm_per_px=MM_PER_PX)
    height = shapes.ellipsoid((6.0, 3.0, 5.0), 0.6, (1.0, -1.0), 30.0)
    measured = detector.measure(renderer.render(height))
    rows, cols = np.nonzero(height > 0)
    assert measured.centroid_px == pytest.approx((cols.mean(), rows.mean()), abs=1.5)
    ellipse = measured.ellipse
    assert ellipse is not None
    # Footprint semi-axes a*f, b*f with f = sqrt(1 - ((az - d) / az)^2).
    footprint = math.sqrt(1.0 - ((5.0 - 0.6) / 5.0) ** 2)
    assert ellipse.axes_px[0] == pytest.approx(2 * 6.0 * footprint / MM_PER_PX, rel=0.08)
    assert ellipse.axes_px[1] == pytest.approx(2 * 3.0 * footprint / MM_PER_PX, rel=0.12)
    # The renderer turns counter-clockwise on the image; the ellipse angle runs +x -> +y.
    assert ellipse.angle_deg == pytest.approx(-30.0, abs=4.0)


def test_bad_frames_are_refused():
    renderer = make_renderer(False, seed=7)
    reference = Reference.from_frames([renderer.render(EMPTY)])
    detector = ContactDetector(reference, ContactParams(), mm_per_px=MM_PER_PX)
    with pytest.raises(ValueError, match="shape"):
        detector.measure(np.zeros((120, 160, 3), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        detector.measure(np.zeros((240, 320, 3), np.float32))
    with pytest.raises(ValueError, match="at least one"):
        Reference.from_frames([])
    with pytest.raises(ValueError, match="reference frame 1"):
        Reference.from_frames([renderer.render(EMPTY), np.zeros((240, 320), np.uint8)])


@pytest.mark.parametrize(("section", "key"), [
    ({"contact": {"threshold_grey": 0}}, "tactile.contact.threshold_grey"),
    ({"contact": {"relative_threshold": 1.5}}, "tactile.contact.relative_threshold"),
    ({"contact": {"local_max_px": 24}}, "tactile.contact.local_max_px"),
    ({"contact": {"markers": 1}}, "tactile.contact.markers"),
    ({"contact": {"method": "deep"}}, "tactile.contact.method"),
    ({"contact": {"method": "depth"}}, "tactile.contact.calibration"),
    ({"contact": {"calibration": 3}}, "tactile.contact.calibration"),
    ({"card": {"canny_low": 50, "canny_high": 40}}, "tactile.card.canny_low"),
    ({"card": {"digit_polarity": 0}}, "tactile.card.digit_polarity"),
    ({"mm_per_px": -1}, "tactile.mm_per_px"),
    ({"contakt": {}}, "tactile.contakt"),
])
def test_bad_config_names_the_key(section, key):
    with pytest.raises(ConfigFieldError) as info:
        TactileConfig.parse(section, "tactile")
    assert info.value.key == key


def test_config_defaults_round_trip():
    config = TactileConfig.parse({"contact": {"threshold_grey": 15}}, "tactile")
    assert config.contact == ContactParams(threshold_grey=15.0)
    assert config.mm2_per_px == pytest.approx(MM_PER_PX**2)
