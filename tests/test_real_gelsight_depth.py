"""The depth path on real GelSight Mini frames: the ball set of gelslam (see SOURCES.md).

All 67 presses of the shared copy (../shared/data/real_gelsight/gelslam_balls) are used when it
is there, else the 18 shipped in tests/data. The shipped calibration was fitted on the 6.31 mm
presses only, so the 9.5 mm presses check it on a ball it never saw.

Ground truth comes from the balls' geometry: the contact circle is measured on the raw frame
(where the colour change falls steepest, :func:`contact_circle`), and inside it the gel has the
ball's shape.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pytest
from gelsight_frames import DATA, DEPTH, MM_PER_PX, ball_radius_mm, read

from bt_gripper.commands import calibrate_tactile
from bt_gripper.engine.config import load_config
from bt_gripper.perception.calibration import cap_drop_ratio, contact_circle, find_press
from bt_gripper.perception.config import ContactParams
from bt_gripper.perception.contact import ContactDetector
from bt_gripper.perception.reference import Reference
from bt_gripper.tactile_files import read_calibration, write_calibration

SHIPPED = DATA / "gelslam_balls"
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "real_gelsight" / "gelslam_balls"
BALLS = SHARED if (SHARED / "reference.png").is_file() else SHIPPED


@pytest.fixture(scope="module")
def reference() -> Reference:
    return Reference.from_frames([read(BALLS / "reference.png")])


@pytest.fixture(scope="module")
def depth(reference) -> ContactDetector:
    return ContactDetector(reference, DEPTH, mm_per_px=MM_PER_PX, calibration=read_calibration("default"))


@pytest.fixture(scope="module")
def on_gel(reference) -> list[Path]:
    """The presses fully on the gel (the others leave the frame)."""
    default = ContactDetector(reference, ContactParams(), mm_per_px=MM_PER_PX)
    found = []
    for path in sorted(BALLS.glob("ball_*.png")):
        circle = find_press(default, read(path))
        assert circle is not None, f"{path.name}: no press found"
        if circle.on_gel:
            found.append(path)
    assert len(found) >= (25 if BALLS == SHARED else 10)
    assert any("9.500mm" in p.name for p in found)
    return found


def test_depth_contact_radius_matches_the_cap_of_its_depth(depth, on_gel):
    """The issue's rule: every on-gel press's contact radius within 10 % of the spherical cap
    its deepest point implies, sqrt(2 R d - d^2). (Today 0.91..1.08, median 1.01: the 6.31 mm
    ball reads a little high, the 9.5 mm one a little low; see docs/tactile.md.)"""
    ratios = {}
    for path in on_gel:
        measured = depth.measure(read(path))
        d = measured.max_depth_mm
        assert d is not None and 0.3 < d < 2.0, path.name
        r = ball_radius_mm(path)
        cap_radius_px = math.sqrt(2 * r * d - d * d) / MM_PER_PX
        ratios[path.name] = math.sqrt(measured.area_px / math.pi) / cap_radius_px
    values = np.asarray(list(ratios.values()))
    assert abs(np.median(values) - 1.0) < 0.05, ratios
    off = {name: round(v, 3) for name, v in ratios.items() if abs(v - 1.0) >= 0.10}
    assert not off, off


def test_peak_depth_agrees_with_the_ball_geometry(reference, depth, on_gel):
    """The depth itself, against the ball and the contact circle seen in the raw frame.

    1. Inside the contact circle (radius a) the gel has the ball's shape, so the depth falls
       from the apex to the circle by the ball's cap over it, R - sqrt(R^2 - a^2). Bound:
       median within 5 %, every press within 15 %: a 1 px error of the circle alone moves the
       cap by about 6 %, and the 9.5 mm ball, which the fit never saw, reads up to 13 % high
       (today 0.97..1.04 on the 6.31 mm presses, 1.06..1.13 on the 9.5 mm ones).
    2. The apex lies deeper than that cap, by the gel's sag at the circle (the gel around the
       ball is pulled down with it: the slopes just outside point away from the ball), and no
       deeper than an elastic half-space would sag under a sphere with that contact (Hertz:
       d = a^2 / R); the gel, a thin layer on glass, sags less. Bound: cap < d <= a^2 / R
       (today 1.34..1.62 x cap, 0.75..0.91 x a^2 / R).
    """
    default = ContactDetector(reference, ContactParams(), mm_per_px=MM_PER_PX)
    drops = {}
    for path in on_gel:
        frame = read(path)
        press = find_press(default, frame)
        assert press is not None
        contact = contact_circle(reference, frame, press)
        r = ball_radius_mm(path)
        drops[path.name] = cap_drop_ratio(depth.depth_mm(frame), contact, ball_radius_mm=r,
                                          mm_per_px=MM_PER_PX)
        a_mm = contact.radius_px * MM_PER_PX
        cap_mm = r - math.sqrt(r * r - a_mm * a_mm)
        d = depth.measure(frame).max_depth_mm
        assert d is not None
        assert cap_mm < d <= a_mm * a_mm / r, (path.name, round(d, 3), round(cap_mm, 3))
    values = np.asarray(list(drops.values()))
    assert abs(np.median(values) - 1.0) < 0.05, drops
    assert np.all(np.abs(values - 1.0) < 0.15), drops


def test_contact_circle_is_the_ball_s_not_the_sag_around_it(reference, on_gel):
    """The contact circle lies inside the difference method's region (which takes in the sag)
    and its size follows the ball: the 9.5 mm ball's circles are larger than the 6.31 mm's."""
    default = ContactDetector(reference, ContactParams(), mm_per_px=MM_PER_PX)
    radii: dict[str, list[float]] = {"6.310mm": [], "9.500mm": []}
    for path in on_gel:
        frame = read(path)
        press = find_press(default, frame)
        assert press is not None
        contact = contact_circle(reference, frame, press)
        assert contact.on_gel, path.name
        assert contact.radius_px < press.radius_px, path.name
        assert math.dist(contact.center_px, press.center_px) < 0.3 * contact.radius_px, path.name
        radii[path.stem.split("_")[1]].append(contact.radius_px)
    assert max(radii["6.310mm"]) < 37 and min(radii["9.500mm"]) > 35, radii
    assert np.median(radii["9.500mm"]) > 1.15 * np.median(radii["6.310mm"]), radii


def test_calibrate_tactile_command_makes_a_usable_table(tmp_path, capsys):
    out = tmp_path / "cal.npz"
    parser = argparse.ArgumentParser()
    calibrate_tactile.configure_parser(parser)
    args = parser.parse_args(["--reference", str(SHIPPED / "reference.png"), "--balls", str(SHIPPED),
                              "--pattern", "ball_6.310mm_*", "--diameter-mm", "6.31", "--out", str(out)])
    assert calibrate_tactile.run(args, load_config()) == 0
    printed = capsys.readouterr().out
    assert "partly off the gel, skipped" in printed and f"wrote {out}" in printed
    assert "x the ball's cap" in printed
    calibration = read_calibration(str(out))
    reference = Reference.from_frames([read(SHIPPED / "reference.png")])
    detector = ContactDetector(reference, DEPTH, mm_per_px=MM_PER_PX, calibration=calibration)
    # The 9.5 mm presses it never saw: their depth and contact agree with that ball's cap
    # (within 15 %: a table from 8 presses; the shipped one, from 22, holds 10 % on every press).
    for name in ("ball_9.500mm_01.png", "ball_9.500mm_07.png", "ball_9.500mm_11.png", "ball_9.500mm_15.png"):
        measured = detector.measure(read(SHIPPED / name))
        d = measured.max_depth_mm
        assert d is not None and 0.5 < d < 1.5, name
        cap_radius_px = math.sqrt(2 * 4.75 * d - d * d) / MM_PER_PX
        assert math.sqrt(measured.area_px / math.pi) == pytest.approx(cap_radius_px, rel=0.15), name


def test_calibrate_tactile_refuses_too_few_presses(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    calibrate_tactile.configure_parser(parser)
    args = parser.parse_args(["--reference", str(SHIPPED / "reference.png"), "--balls",
                              str(SHIPPED / "ball_6.310mm_00.png"), "--diameter-mm", "6.31",
                              "--out", str(tmp_path / "c.npz")])
    assert calibrate_tactile.run(args, load_config()) == 2
    assert "at least 3 are needed" in capsys.readouterr().err


def test_slope_gain_is_saved_and_a_version_1_table_reads_with_none(tmp_path):
    shipped = read_calibration("default")
    gain = shipped.gain_map((160, 120))
    # Brighter-lit middle, weaker colour for the same slope towards the rim: gain above 1 there.
    assert gain[60, 80] < gain[110, 150] and gain.max() == pytest.approx(shipped.gain_range[1], rel=1e-6)
    write_calibration(tmp_path / "again.npz", shipped)
    again = read_calibration(str(tmp_path / "again.npz"))
    assert np.allclose(again.gain_map((160, 120)), gain)
    arrays = shipped.arrays()
    arrays["version"] = np.array(1)
    del arrays["gain_coef"], arrays["gain_range"]
    np.savez(tmp_path / "v1.npz", **arrays)
    assert np.all(read_calibration(str(tmp_path / "v1.npz")).gain_map((160, 120)) == 1.0)


def test_calibrate_tactile_leaves_out_what_is_not_a_press_of_the_ball(tmp_path, capsys):
    """Images that are not presses of the named ball (here a digit stroke, and a sensor's frames
    against another sensor's reference, whose whole frame differs) are left out, with why,
    instead of being fitted as a ball's slopes; with too few left, nothing is written."""
    parser = argparse.ArgumentParser()
    calibrate_tactile.configure_parser(parser)
    out = tmp_path / "c.npz"
    args = parser.parse_args(["--reference", str(SHIPPED / "reference.png"), "--balls",
                              str(DATA / "tactile_mnist_digit"), "--diameter-mm", "5", "--out", str(out)])
    assert calibrate_tactile.run(args, load_config()) == 2
    err = capsys.readouterr().err
    assert "more than 0.85 x the ball's 2.5 mm: not a press of this ball" in err
    assert not out.exists()
    # A right ball set with a few such images mixed in: those are named and skipped, the fit goes on.
    mixed = [str(SHIPPED / f"ball_6.310mm_{n}.png") for n in ("08", "14", "18", "20", "24")]
    mixed += [str(DATA / "tactile_mnist_digit" / "contact_42.png")]
    args = parser.parse_args(["--reference", str(SHIPPED / "reference.png"), "--balls", *mixed,
                              "--diameter-mm", "6.31", "--out", str(out)])
    assert calibrate_tactile.run(args, load_config()) == 0
    printed = capsys.readouterr().out
    assert "contact_42.png: contact circle radius" in printed and "not a press of this ball" in printed
    assert "5 presses used" in printed
