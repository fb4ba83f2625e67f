"""Synthetic GelSight Mini: height maps, rendering, and the lazily rendered 25 Hz device."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from _configs import checked, empty_cell_config

from drivers import make_robot
from drivers.sim import build_devices, contact
from drivers.sim.gelsight import GelSightRenderer, GelSightSimConfig


@pytest.fixture
def config() -> dict[str, Any]:
    """The simulated cell with an empty bin and no card, which a test may change."""
    return empty_cell_config()

MM_PER_PX = 0.0634
PX_AREA_MM2 = MM_PER_PX**2
ZERO = np.zeros((240, 320), np.float32)
REAL = Path(__file__).parent / "data" / "real_gelsight"


def diff_area_px(frame: np.ndarray, reference: np.ndarray, threshold: int = 10) -> int:
    """Contact area measured the simple way: pixels whose colour moved by > threshold."""
    diff = np.abs(frame.astype(np.int16) - reference.astype(np.int16)).max(axis=2)
    return int(np.count_nonzero(diff > threshold))


@pytest.fixture(scope="module")
def renderer() -> GelSightRenderer:
    return GelSightRenderer(seed=7)


# --------------------------------------------------------------------------- height maps


@pytest.mark.parametrize(("radius", "indent"), [(4.0, 0.3), (8.0, 1.0), (12.5, 0.5)])
def test_sphere_contact_is_the_hertz_disc(radius, indent):
    h = contact.sphere(radius, indent)
    a_mm = math.sqrt(2 * radius * indent - indent**2)
    assert np.count_nonzero(h > 0) * PX_AREA_MM2 == pytest.approx(math.pi * a_mm**2, rel=0.03)
    assert h.max() == pytest.approx(indent, abs=1e-3)
    assert h.dtype == np.float32 and h.shape == (240, 320)


def test_no_press_no_contact():
    for h in (contact.sphere(5.0, 0.0), contact.sphere(5.0, -1.0),
              contact.box((4, 4), 0.0), contact.ellipsoid((3, 2, 2), -0.1),
              contact.embossed_card("digits", press_mm=-0.5)):
        assert not np.any(h > 0)


def test_shapes_follow_centre_and_angle():
    h = contact.sphere(3.0, 0.5, center_mm=(4.0, -2.0))
    rows, cols = np.nonzero(h > 0)
    x_mm = (cols.mean() - 159.5) * MM_PER_PX
    y_mm = (rows.mean() - 119.5) * MM_PER_PX
    assert (x_mm, y_mm) == pytest.approx((4.0, -2.0), abs=0.05)
    flat = contact.box((8.0, 2.0), 0.3)
    turned = contact.box((8.0, 2.0), 0.3, angle_deg=90.0)
    assert np.count_nonzero(flat > 0) == pytest.approx(8 * 2 / PX_AREA_MM2, rel=0.03)
    rows, cols = np.nonzero(turned > 0)
    assert np.ptp(rows) > 3 * np.ptp(cols)
    ell = contact.ellipsoid((6.0, 3.0, 5.0), 5.0)
    assert np.count_nonzero(ell > 0) * PX_AREA_MM2 == pytest.approx(math.pi * 18.0, rel=0.03)


def test_card_digit_face_has_raised_characters():
    press = 0.15
    h = contact.embossed_card("digits", press_mm=press)
    assert h.max() == pytest.approx(press + contact.EMBOSS_MM, abs=1e-3)
    assert np.all(h >= press - 1e-6)  # the whole view lies on the card's face
    digit_rows = np.nonzero((h > press + 0.2).any(axis=1))[0]
    height_mm = (digit_rows.max() - digit_rows.min() + 1) * MM_PER_PX
    assert height_mm == pytest.approx(contact.CHAR_SIZE_MM[1], abs=0.2)


def test_card_back_is_flat_with_recessed_characters():
    h = contact.embossed_card("back", press_mm=0.15, recess_mm=0.2)
    assert h.max() == pytest.approx(0.15, abs=1e-6)
    holes = np.count_nonzero(h == 0)
    assert holes > 500  # the characters do not touch
    flat = contact.embossed_card("back", press_mm=0.15, recess_mm=0.0)
    assert np.count_nonzero(flat == 0) == 0


def test_card_upper_edge_lies_where_the_offset_puts_it():
    # Card centre 20 mm below the image centre: its upper edge is 7 mm above the centre.
    h = contact.embossed_card("digits", offset_mm=(0.0, 20.0))
    rows = np.nonzero((h > 0).any(axis=1))[0]
    edge_y_mm = (rows.min() - 119.5) * MM_PER_PX
    assert edge_y_mm == pytest.approx(-7.0, abs=0.1)
    assert not np.any(h[: rows.min()] > 0)


# --------------------------------------------------------------------------- renderer


def test_render_returns_bgr_uint8_frame(renderer):
    frame = renderer.render(contact.sphere(6.0, 0.8))
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8


def test_no_contact_frame_is_background_plus_noise(renderer):
    frame = renderer.render(ZERO).astype(np.float64)
    residual = frame - renderer.background
    assert abs(residual.mean()) < 0.1
    assert residual.std() == pytest.approx(GelSightSimConfig().noise_sigma, rel=0.15)
    mean_bgr = frame.reshape(-1, 3).mean(axis=0)
    real = cv2.imread(str(REAL / "gelslam_balls" / "reference.png")).reshape(-1, 3).mean(axis=0)
    assert mean_bgr == pytest.approx(real, abs=6)


def test_wrong_shape_is_rejected(renderer):
    with pytest.raises(ValueError, match=r"\(240, 320\)"):
        renderer.render(np.zeros((120, 160), np.float32))


def test_same_seed_identical_frames_different_seed_different_noise():
    h = contact.sphere(6.0, 0.8)
    a, b, c = GelSightRenderer(seed=1), GelSightRenderer(seed=1), GelSightRenderer(seed=2)
    assert [a.render(h).tobytes() for _ in range(3)] == [b.render(h).tobytes() for _ in range(3)]
    fa, fc = a.render(h, frame_number=4), c.render(h, frame_number=4)
    assert fa.tobytes() != fc.tobytes()
    noise_diff = fa.astype(float) - fc.astype(float)
    assert np.abs(noise_diff.mean()) < 0.2  # same image, only the noise differs
    assert noise_diff.std() == pytest.approx(math.sqrt(2) * 1.2, rel=0.2)


def test_frame_noise_depends_only_on_frame_number():
    h = contact.sphere(6.0, 0.8)
    a, b = GelSightRenderer(seed=5), GelSightRenderer(seed=5)
    forward = [a.render(h, frame_number=n).tobytes() for n in range(4)]
    backward = [b.render(h, frame_number=n).tobytes() for n in reversed(range(4))][::-1]
    assert forward == backward
    assert len(set(forward)) == 4


@pytest.mark.parametrize("indents", [(0.2, 0.4, 0.8, 1.2)])
def test_rendered_contact_area_grows_with_indentation(renderer, indents):
    reference = renderer.render(ZERO)
    areas = [diff_area_px(renderer.render(contact.sphere(8.0, d)), reference) for d in indents]
    assert areas == sorted(areas) and areas[0] < areas[-1] / 3
    truth = np.count_nonzero(contact.sphere(8.0, 1.2) > 0)
    assert areas[-1] == pytest.approx(truth, rel=0.15)
    assert diff_area_px(renderer.render(ZERO), reference) == 0


def test_card_edge_and_digits_are_visible(renderer):
    reference = renderer.render(ZERO)
    edge = renderer.render(contact.embossed_card("digits", offset_mm=(0.0, 20.0)))
    diff = np.abs(edge.astype(np.int16) - reference.astype(np.int16)).max(axis=2)
    rows = np.nonzero((diff > 15).sum(axis=1) > 200)[0]  # rows where most columns changed
    assert rows.size and abs(rows.min() - round(119.5 - 7.0 / MM_PER_PX)) <= 3
    digits = renderer.render(contact.embossed_card("digits"))
    assert diff_area_px(digits, reference, threshold=20) > 2000


def test_markers_are_dark_dots_only_when_enabled():
    plain = GelSightRenderer(seed=0).render(ZERO)
    marked = GelSightRenderer(GelSightSimConfig(markers=True), seed=0).render(ZERO)
    assert marker_blobs(plain)[0] == 0
    count, radius_px, _ = marker_blobs(marked)
    assert count == 7 * 9 and radius_px > 5.0


# --------------------------------------------------------------------------- device


def _devices(config: dict[str, Any]):
    devices = build_devices(checked(config), now=lambda: 0.0)
    for d in (devices.arm, devices.gripper, devices.fingers, devices.tactile):
        d.connect()
    return devices, devices.sim_world


def test_frames_change_only_at_the_sensor_rate(config):
    devices, world = _devices(config)
    tactile = devices.tactile
    seen = []
    for _ in range(60):  # one second at 60 Hz
        world.step(1 / 60)
        frame = tactile.latest()
        assert tactile.latest() is frame
        seen.append((frame.frame_number, frame.timestamp_s))
    numbers = [n for n, _ in seen]
    assert numbers[-1] == 25  # frames 0..25 in the first second at 25 Hz
    assert numbers == sorted(numbers) and len(set(numbers)) == 26
    assert all(ts == pytest.approx(n / 25.0) for n, ts in seen)
    assert tactile.resolution == (320, 240) and tactile.fps == 25.0
    assert tactile.mm_per_px == pytest.approx(MM_PER_PX)


def test_frames_repeat_between_sensor_periods(config):
    config["sim"]["scene"] = [{"type": "sphere", "radius_mm": 8.0}]
    devices, world = _devices(config)
    devices.gripper.move(0.0, 200.0)  # the contact keeps changing while the gripper closes
    world.step(0.5)
    first = devices.tactile.latest()
    assert (first.frame_number, first.timestamp_s) == (12, pytest.approx(0.48))
    world.step(0.005)
    world.step(0.005)
    again = devices.tactile.latest()
    assert again.frame_number == first.frame_number
    assert again.image.tobytes() == first.image.tobytes()
    world.step(0.011)
    later = devices.tactile.latest()
    assert later.frame_number == first.frame_number + 1
    assert later.image.tobytes() != first.image.tobytes()


def test_first_frames_after_start_are_dark(config):
    devices, world = _devices(config)
    dark = config["sim"]["tactile"]["dark_frames"]
    numbers = []
    for _ in range(dark + 3):
        frame = devices.tactile.latest()
        numbers.append((frame.frame_number, int(frame.image.max())))
        world.step(1 / 25)
    assert [n for n, peak in numbers if peak == 0] == list(range(dark))
    assert all(peak > 100 for n, peak in numbers if n >= dark)


def test_frames_are_rendered_only_when_read(config):
    devices, world = _devices(config)
    for _ in range(300):
        world.step(1 / 60)
    assert devices.tactile.renders == 0
    devices.tactile.latest()
    devices.tactile.latest()
    assert devices.tactile.renders == 1


def test_contact_area_grows_as_the_gripper_closes_on_a_sphere(config):
    config["sim"]["scene"] = [{"type": "sphere", "radius_mm": 8.0}]
    config["sim"]["tactile"]["dark_frames"] = 0
    robot = make_robot(checked(config), now=lambda: 0.0)
    robot.connect()
    reference = robot.tactile.latest().image  # open gripper: no contact
    robot.step(0.5)
    assert diff_area_px(robot.tactile.latest().image, reference) == 0
    areas = []
    for width in (15.9, 15.0, 14.5, 14.0):
        robot.gripper.move(width, 20.0)
        robot.step(2.5)
        areas.append(diff_area_px(robot.tactile.latest().image, reference))
    assert areas[0] < areas[1] < areas[2] < areas[3]
    assert areas[3] > 5000


def _stream(config: dict[str, Any], seed: int) -> list[bytes]:
    config = copy.deepcopy(config)
    config["seed"] = seed
    config["sim"]["scene"] = [{"type": "sphere", "radius_mm": 8.0}]
    config["sim"]["tactile"]["dark_frames"] = 1
    devices, world = _devices(config)
    devices.gripper.move(12.0, 50.0)
    out = []
    for i in range(75):
        world.step(1 / 60)
        if i % 5 == 0:
            out.append(devices.tactile.latest().image.tobytes())
    return out


def test_same_seed_gives_byte_identical_streams(config):
    a, b, c = _stream(config, 3), _stream(config, 3), _stream(config, 4)
    assert a == b
    assert a[1:] != c[1:] and all(x != y for x, y in zip(a[1:], c[1:], strict=True))


# --------------------------------------------------------------------------- rendered vs real
# The same statistics on rendered frames and on real GelSight Mini frames (tests/data/
# real_gelsight, see SOURCES.md), with the bounds they must agree within.


def read_real(*parts: str) -> np.ndarray:
    image = cv2.imread(str(REAL.joinpath(*parts)), cv2.IMREAD_COLOR)
    assert image is not None, parts
    return image


def noise_sigma(frame: np.ndarray) -> np.ndarray:
    """Per-channel spread of what is left after removing the image's low frequencies (the same
    statistic on both, so the Gaussian's own small share of the noise cancels)."""
    f = frame.astype(np.float32)
    residual = f - cv2.GaussianBlur(f, (0, 0), 2.0)
    return residual[20:-20, 20:-20].std(axis=(0, 1))


def quadratic_fit(frame: np.ndarray) -> np.ndarray:
    """Per-channel least-squares quadratic in (u, v) (-0.5..0.5): rows 1, u, v, u^2, u v, v^2."""
    h, w = frame.shape[:2]
    ys, xs = np.mgrid[0:h:4, 0:w:4]
    u, v = xs.ravel() / w - 0.5, ys.ravel() / h - 0.5
    design = np.column_stack([np.ones_like(u), u, v, u * u, u * v, v * v])
    return np.linalg.lstsq(design, frame[::4, ::4].reshape(-1, 3).astype(float), rcond=None)[0]


def marker_blobs(frame: np.ndarray) -> tuple[int, float, float]:
    """Dark dots: count, median area-equivalent radius (px), median depth below the gel (grey)."""
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    hat = cv2.morphologyEx(grey, cv2.MORPH_BLACKHAT, np.ones((25, 25), np.uint8))
    _, labels, stats, _ = cv2.connectedComponentsWithStats((hat > 25).astype(np.uint8))
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = [i + 1 for i, a in enumerate(areas) if a >= 20]
    if not keep:
        return 0, 0.0, 0.0
    radius = float(np.sqrt(np.median(areas[np.asarray(keep) - 1]) / np.pi))
    depth = float(np.median([hat[labels == i].max() for i in keep]))
    return len(keep), radius, depth


def imprint_contrast(frame: np.ndarray, reference: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """(interior median change, rim 99th percentile change) of a contact, B+G+R grey levels."""
    change = np.abs(frame.astype(np.float32) - reference.astype(np.float32)).sum(axis=2)
    change = cv2.GaussianBlur(change, (0, 0), 2.0)
    inner = cv2.erode(mask, np.ones((15, 15), np.uint8))
    return float(np.median(change[inner > 0])), float(np.percentile(change[mask > 0], 99))


def contact_mask(frame: np.ndarray, reference: np.ndarray) -> np.ndarray:
    from bt_gripper.perception.config import ContactParams
    from bt_gripper.perception.contact import ContactDetector
    from bt_gripper.perception.reference import Reference

    detector = ContactDetector(Reference.from_frames([reference]), ContactParams(), mm_per_px=0.0634)
    return detector.measure(frame).mask


def test_rendered_noise_matches_the_real_sensor():
    real = noise_sigma(read_real("gelslam_balls", "reference.png"))
    rendered = noise_sigma(GelSightRenderer(seed=2).render(ZERO))
    # Real: 0.9-1.2 grey levels per channel; within 0.4 of each channel.
    assert np.all(np.abs(rendered - real) < 0.4), (rendered, real)


def test_rendered_background_has_the_real_low_frequency_shape():
    real = quadratic_fit(read_real("gelslam_balls", "reference.png"))
    rendered = quadratic_fit(GelSightRenderer(seed=2).render(ZERO))
    # Colour at the centre within 6 grey levels, the bowl (u^2, v^2 terms: centre-to-rim
    # falloff) within 20 %, per channel.
    assert np.all(np.abs(rendered[0] - real[0]) < 6.0), (rendered[0], real[0])
    for row in (3, 5):
        assert np.all(np.abs(rendered[row] - real[row]) < 0.2 * np.abs(real[row])), (rendered[row], real[row])


def test_rendered_markers_look_like_real_ones():
    real = read_real("feats_markers", "reference_other_session.png")
    real_count, real_radius, real_depth = marker_blobs(real)
    rendered = GelSightRenderer(GelSightSimConfig(markers=True), seed=2).render(ZERO)
    count, radius, depth = marker_blobs(rendered)
    assert count == real_count == 63  # the 9 x 7 grid
    assert radius == pytest.approx(real_radius, rel=0.15)
    assert depth == pytest.approx(real_depth, rel=0.2)


def test_rendered_imprint_contrast_matches_real_small_and_broad_imprints():
    # Small, sharp: a 6.31 mm steel ball pressed about 1 mm (the real set's presses).
    real_ref = read_real("gelslam_balls", "reference.png")
    real_balls = []
    for name in ("ball_6.310mm_14.png", "ball_6.310mm_18.png", "ball_6.310mm_24.png"):
        frame = read_real("gelslam_balls", name)
        real_balls.append(imprint_contrast(frame, real_ref, contact_mask(frame, real_ref)))
    renderer = GelSightRenderer(seed=2)
    empty = renderer.render(ZERO)
    sim_balls = []
    for center in ((-3.0, 1.0), (2.0, -1.0), (0.0, 2.0)):
        frame = renderer.render(contact.sphere(3.155, 1.0, center))
        sim_balls.append(imprint_contrast(frame, empty, contact_mask(frame, empty)))
    real_in, real_rim = np.median(real_balls, axis=0)
    sim_in, sim_rim = np.median(sim_balls, axis=0)
    assert sim_rim == pytest.approx(real_rim, rel=0.3)
    assert sim_in / sim_rim == pytest.approx(real_in / real_rim, abs=0.15)
    # Broad, flat: the embossed digit's stroke (a raised print pressed flat) against a flat
    # bar of the same size pressed 0.2-0.4 mm: the interior's change relative to the rim.
    digit_ref = read_real("tactile_mnist_digit", "nocontact_00.png")
    digit = read_real("tactile_mnist_digit", "contact_42.png")
    d_in, d_rim = imprint_contrast(digit, digit_ref, contact_mask(digit, digit_ref))
    for indent_mm in (0.2, 0.4):
        frame = renderer.render(contact.box((5.0, 14.0), indent_mm, edge_radius_mm=0.3))
        s_in, s_rim = imprint_contrast(frame, empty, contact_mask(frame, empty))
        assert s_in / s_rim == pytest.approx(d_in / d_rim, abs=0.15), indent_mm
