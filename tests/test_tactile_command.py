"""The ``tactile`` CLI command on saved frames."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from bt_gripper.commands import tactile
from bt_gripper.engine.config import config_of, load_config
from bt_gripper.perception.config import ContactParams
from drivers.sim import contact as shapes
from drivers.sim.gelsight import GelSightRenderer, GelSightSimConfig

EMPTY = np.zeros((240, 320), np.float32)


@pytest.fixture(scope="module")
def frames(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("frames")
    renderer = GelSightRenderer(GelSightSimConfig(noise_sigma=1.5), seed=31)
    paths: dict[str, Path] = {}
    for i in range(3):
        paths[f"ref{i}"] = folder / "refs" / f"ref{i}.png"
    (folder / "refs").mkdir()
    heights = {"ref0": EMPTY, "ref1": EMPTY, "ref2": EMPTY, "ball": shapes.sphere(5.0, 0.6),
               "card": shapes.embossed_card("digits"), "empty": EMPTY}
    for name, height in heights.items():
        path = paths.get(name, folder / f"{name}.png")
        cv2.imwrite(str(path), renderer.render(height))
        paths[name] = path
    paths["small"] = folder / "small.png"
    cv2.imwrite(str(paths["small"]), np.zeros((120, 160, 3), np.uint8))
    paths["text"] = folder / "notes.png"
    paths["text"].write_text("not an image")
    return paths


def run(argv: list[str], config: dict | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tactile")
    tactile.configure_parser(parser)
    return tactile.run(parser.parse_args(argv), config_of(config or {}))


def test_prints_area_and_ellipse(frames, capsys):
    refs = [str(frames[f"ref{i}"]) for i in range(3)]
    status = run([str(frames["ball"]), str(frames["empty"]), "--reference", refs[0],
                  "--reference", refs[1], "--reference", refs[2]])
    out = capsys.readouterr().out
    assert status == 0
    assert "reference: 3 frame(s), 320x240 px" in out
    ball = re.search(r"ball.png: contact (\d+) px = ([\d.]+) mm\^2, .*ellipse ([\d.]+) x "
                     r"([\d.]+) px", out)
    assert ball is not None
    true_px = np.count_nonzero(shapes.sphere(5.0, 0.6) > 0)
    assert int(ball.group(1)) == pytest.approx(true_px, rel=0.1)
    assert float(ball.group(2)) == pytest.approx(int(ball.group(1)) * 0.0634**2, abs=0.01)
    assert float(ball.group(3)) == pytest.approx(float(ball.group(4)), rel=0.1)
    assert "empty.png: no contact" in out


def test_images_after_a_separator_and_a_reference_folder(frames, capsys):
    status = run(["--reference", str(frames["ref0"].parent), "--", str(frames["ball"])])
    assert status == 0
    assert "reference: 3 frame(s)" in capsys.readouterr().out


def test_card_report(frames, capsys):
    status = run([str(frames["card"]), "--card", "--reference", str(frames["ref0"])])
    out = capsys.readouterr().out
    assert status == 0
    assert re.search(r"card: \d+ edge px, x \d+\.\.\d+ px, y \d+\.\.\d+ px .* digits present",
                     out)


def test_save_mask_writes_mask_and_overlay(frames, tmp_path):
    out_dir = tmp_path / "masks"
    status = run([str(frames["ball"]), "--card", "--reference", str(frames["ref0"]),
                  "--save-mask", str(out_dir)])
    assert status == 0
    mask = cv2.imread(str(out_dir / "ball_mask.png"), cv2.IMREAD_GRAYSCALE)
    overlay = cv2.imread(str(out_dir / "ball_overlay.png"))
    assert mask is not None and overlay is not None
    assert set(np.unique(mask)) == {0, 255} and overlay.shape == (240, 320, 3)


def test_thresholds_come_from_the_config(frames, capsys):
    strict = {"tactile": {"contact": {"threshold_grey": 250.0}}}
    assert run([str(frames["ball"]), "--reference", str(frames["ref0"])], strict) == 0
    assert "ball.png: no contact" in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "message"), [
    (["--reference", "REF"], "no images to measure"),
    (["IMG", "--reference", "/nonexistent/ref.png"],
     "/nonexistent/ref.png: error: cannot read the reference image: No such file or directory"),
    (["TEXT", "--reference", "REF"], "notes.png: error: the image is not an image file that can be read"),
    (["SMALL", "--reference", "REF"], "small.png: error: size 160x120 differs from the reference's 320x240"),
])
def test_bad_input_exits_2(frames, capsys, argv, message):
    names = {"REF": str(frames["ref0"]), "IMG": str(frames["ball"]),
             "TEXT": str(frames["text"]), "SMALL": str(frames["small"])}
    status = run([names.get(a, a) for a in argv])
    assert status == 2
    assert message in capsys.readouterr().err


def test_bad_config_exits_2(frames, capsys):
    bad = {"tactile": {"contact": {"relative_threshold": 3}}}
    assert run([str(frames["ball"]), "--reference", str(frames["ref0"])], bad) == 2
    assert "tactile.contact.relative_threshold" in capsys.readouterr().err


def test_main_entry_point_runs_the_command(frames):
    """``python main.py tactile`` reaches this command through the CLI's discovery."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    result = subprocess.run([sys.executable, "main.py", "tactile", str(frames["ball"]),
                             "--reference", str(frames["ref0"])], cwd=root,
                            capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 0, result.stderr
    assert "ball.png: contact" in result.stdout


def test_images_after_the_reference(frames, capsys):
    """``--reference REF IMG ...``: the first value is the reference, the rest are measured."""
    status = run(["--reference", str(frames["ref0"]), str(frames["ball"]), str(frames["empty"])])
    out = capsys.readouterr().out
    assert status == 0
    assert "reference: 1 frame(s)" in out
    assert "ball.png: contact" in out and "empty.png: no contact" in out


def test_save_mask_keeps_same_named_images_from_other_folders_apart(frames, tmp_path):
    first, second = tmp_path / "a" / "press.png", tmp_path / "b" / "press.png"
    for path, source in ((first, frames["ball"]), (second, frames["empty"])):
        path.parent.mkdir()
        path.write_bytes(source.read_bytes())
    out_dir = tmp_path / "masks"
    argv = [str(first), str(second), "--reference", str(frames["ref0"]), "--save-mask", str(out_dir)]
    assert run(argv) == 0
    ball = cv2.imread(str(out_dir / "a_press_mask.png"), cv2.IMREAD_GRAYSCALE)
    empty = cv2.imread(str(out_dir / "b_press_mask.png"), cv2.IMREAD_GRAYSCALE)
    assert ball is not None and empty is not None
    assert np.count_nonzero(ball) > 1000 and np.count_nonzero(empty) == 0


def test_card_report_says_no_digits_on_a_golf_ball(frames, tmp_path, capsys):
    from drivers.sim.objects.catalogue import Texture
    from drivers.sim.objects.textures import tile

    texture = Texture(kind="dimples", pitch_mm=3.9, depth_mm=-0.25, feature_mm=3.6)
    dimples = tile(texture, 0.0634, "golf_ball")[:240, :320]
    ball = shapes.sphere(20.5, 0.8)
    golf = np.where(ball > 0, np.clip(ball + dimples, 0.0, None), 0.0).astype(np.float32)
    renderer = GelSightRenderer(GelSightSimConfig(noise_sigma=1.5), seed=31)
    path = tmp_path / "golf.png"
    cv2.imwrite(str(path), renderer.render(golf))
    assert run([str(path), "--card", "--reference", str(frames["ref0"])]) == 0
    out = capsys.readouterr().out
    assert "digits absent (a round, filled contact: a ball, not a card)" in out


def test_calibrate_the_simulated_sensor_then_measure_with_depth(frames, tmp_path, capsys):
    """calibrate-tactile on rendered presses of a 6.31 mm ball, then ``method: depth``."""
    from bt_gripper.commands import calibrate_tactile

    renderer = GelSightRenderer(GelSightSimConfig(noise_sigma=1.5), seed=32)
    balls = tmp_path / "balls"
    balls.mkdir()
    for i, (x, y, d) in enumerate([(-5, -3, 0.6), (4, 2, 0.8), (0, 0, 1.0), (-3, 3, 0.7), (5, -3, 0.9),
                                   (-6, 1, 0.5), (2, -4, 0.8), (6, 3, 1.1)]):
        cv2.imwrite(str(balls / f"ball_{i}.png"), renderer.render(shapes.sphere(3.155, d, (x, y))))
    parser = argparse.ArgumentParser()
    calibrate_tactile.configure_parser(parser)
    cal = tmp_path / "sim.npz"
    args = parser.parse_args(["--reference", str(frames["ref0"]), "--balls", str(balls),
                              "--diameter-mm", "6.31", "--out", str(cal)])
    assert calibrate_tactile.run(args, load_config()) == 0
    capsys.readouterr()
    config = {"tactile": {"contact": {"method": "depth", "calibration": str(cal)}}}
    assert run([str(frames["ball"]), "--reference", str(frames["ref0"])], config) == 0
    found = re.search(r"ball.png: contact (\d+) px .* deepest ([\d.]+) mm", capsys.readouterr().out)
    assert found is not None
    # frames["ball"] is a 5 mm sphere pressed 0.6 mm: its depth, and the region deeper than
    # the threshold (depth_threshold_mm).
    assert float(found.group(2)) == pytest.approx(0.6, rel=0.3)
    threshold_mm = ContactParams().depth_threshold_mm
    expected_px = np.count_nonzero(shapes.sphere(5.0, 0.6) > threshold_mm)
    assert int(found.group(1)) == pytest.approx(expected_px, rel=0.2)


def test_missing_calibration_file_exits_2(frames, capsys):
    config = {"tactile": {"contact": {"method": "depth", "calibration": "/nonexistent/cal.npz"}}}
    assert run([str(frames["ball"]), "--reference", str(frames["ref0"])], config) == 2
    assert ("error: tactile.contact.calibration: /nonexistent/cal.npz: no such calibration file"
            in capsys.readouterr().err)


REAL = Path(__file__).parent / "data" / "real_gelsight"


def test_card_report_says_no_digits_on_the_real_cuboid_against_another_session(capsys):
    """A flat cuboid on a real marker gel against a reference of another session (markers ~10 px
    off): its edges and relief alone would read as digits, but the contact is one compact,
    filled region, not a row of characters."""
    markers = REAL / "feats_markers"
    argv = [str(markers / "cuboid_pressed.png"), "--card", "--reference",
            str(markers / "reference_other_session.png")]
    assert run(argv) == 0
    out = capsys.readouterr().out
    assert "digits absent" in out and "digits present" not in out
    assert "1 region" in out


def test_card_report_still_finds_the_real_embossed_digit(capsys):
    """The dome test does not veto a real raised digit (one elongated stroke, not a round blob)."""
    digit = REAL / "tactile_mnist_digit"
    assert run([str(digit / "contact_42.png"), "--card", "--reference", str(digit / "nocontact_00.png")]) == 0
    assert "digits present" in capsys.readouterr().out
