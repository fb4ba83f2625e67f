"""Synthetic GelSight Mini: height maps, rendering, and the lazily rendered 25 Hz device."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest

from drivers import make_robot
from drivers.sim import build_devices, contact
from drivers.sim.gelsight import GelSightRenderer, GelSightSimConfig

MM_PER_PX = 0.0634
PX_AREA_MM2 = MM_PER_PX**2
ZERO = np.zeros((240, 320), np.float32)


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
    assert mean_bgr == pytest.approx((68, 144, 140), abs=10)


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
    assert np.count_nonzero(plain.max(axis=2) <= 70) == 0
    dark = np.count_nonzero(marked.max(axis=2) <= 70)
    assert 7 * 9 * 10 < dark < 7 * 9 * 40


# --------------------------------------------------------------------------- device


def _devices(config: dict[str, Any]):
    devices = build_devices(config, now=lambda: 0.0)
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
    robot = make_robot(config, now=lambda: 0.0)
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
