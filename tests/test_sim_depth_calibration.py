"""The simulated sensor's own depth calibration (``calibration: sim``).

The simulated GelSight shades slopes with its own lights, not the real Mini's, so the Mini's
table (``default``) reads its frames wrong; the shipped ``sim`` table is made from rendered
ball presses with the command the docs give, and reads them right.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from _configs import loopback_hardware

from bt_gripper.cli import main
from bt_gripper.engine.config import load_config
from bt_gripper.errors import InputError
from bt_gripper.perception.config import ContactParams
from bt_gripper.perception.contact import ContactDetector
from bt_gripper.perception.reference import Reference
from bt_gripper.tactile_files import SIM_CALIBRATION, read_calibration
from drivers.sim import contact as shapes
from drivers.sim.ball_presses import ball_presses
from drivers.sim.gelsight import GelSightRenderer, GelSightSimConfig

MM_PER_PX = 0.0634
EMPTY = np.zeros((240, 320), np.float32)
# (ball radius mm, depth mm, centre mm): sizes and places the table was not fitted on exactly.
PRESSES = [(2.5, 0.6, (0.0, 0.0)), (3.155, 0.8, (3.0, 2.0)), (4.75, 1.0, (-4.0, -1.0)),
           (2.0, 0.4, (5.0, -3.0)), (3.155, 1.0, (-6.0, 4.0))]


@pytest.mark.parametrize("markers", [False, True])
def test_the_sim_table_reads_rendered_presses_right(markers):
    renderer = GelSightRenderer(GelSightSimConfig(markers=markers), seed=11)
    reference = Reference.from_frames([renderer.render(EMPTY) for _ in range(5)])
    params = ContactParams(method="depth", calibration="sim")
    detector = ContactDetector(reference, params, mm_per_px=MM_PER_PX, calibration=read_calibration("sim"))
    for radius, depth, centre in PRESSES:
        height = shapes.sphere(radius, depth, centre)
        measured = detector.measure(renderer.render(height))
        assert measured.max_depth_mm == pytest.approx(depth, rel=0.2), (radius, depth)
        deeper = np.count_nonzero(height > params.depth_threshold_mm)
        assert measured.area_px == pytest.approx(deeper, rel=0.15), (radius, depth)
        assert measured.centroid_px is not None
        x, y = centre[0] / MM_PER_PX + 159.5, centre[1] / MM_PER_PX + 119.5
        assert math.dist(measured.centroid_px, (x, y)) < 3.0, (radius, depth)
    assert detector.measure(renderer.render(EMPTY)).area_px == 0


def test_the_shipped_sim_table_is_what_the_documented_command_makes(tmp_path, capsys):
    out = tmp_path / "sim.npz"
    assert main(["calibrate-tactile", "--from-sim", "--diameter-mm", "6.31", "--out", str(out)]) == 0
    assert "sim_press_00" in capsys.readouterr().out
    made, shipped = read_calibration(str(out)), read_calibration(str(SIM_CALIBRATION))
    # Equal up to the rounding of the numerical libraries' versions (a fit through numpy and
    # scipy: releases differ in the last bits, ~1e-12 relative); 1e-6 is far below what moves
    # a depth by a micrometre.
    scale = float(np.abs(shipped.table).max())
    np.testing.assert_allclose(made.table, shipped.table, rtol=1e-6, atol=1e-6 * scale)
    np.testing.assert_allclose(made.gain_coef, shipped.gain_coef, rtol=1e-6, atol=1e-9)
    assert made.presses == shipped.presses


def test_ball_presses_are_reproducible_and_spread_over_the_gel():
    renderer = GelSightRenderer(GelSightSimConfig(), seed=4)
    refs, presses = ball_presses(renderer, diameter_mm=6.31, count=12, seed=4)
    again_refs, again = ball_presses(GelSightRenderer(GelSightSimConfig(), seed=4), diameter_mm=6.31,
                                     count=12, seed=4)
    assert len(refs) >= 3 and len(presses) == 12
    assert all(np.array_equal(a, b) for a, b in zip(presses, again, strict=True))
    assert all(np.array_equal(a, b) for a, b in zip(refs, again_refs, strict=True))
    reference = Reference.from_frames(refs)
    detector = ContactDetector(reference, ContactParams(), mm_per_px=MM_PER_PX)
    centres = np.array([detector.measure(p).centroid_px for p in presses])
    assert np.ptp(centres[:, 0]) > 150 and np.ptp(centres[:, 1]) > 100  # across the 320x240 gel


def test_each_backend_refuses_the_other_sensors_table(tmp_path):
    def errors(*config: str, table: str) -> list[str]:
        sets = ["tactile.contact.method=depth", f"tactile.contact.calibration={table}"]
        try:
            load_config(list(config), sets)
        except InputError as exc:
            return [d.message for d in exc.diagnostics]
        return []

    (message,) = errors(table="default")
    assert message.startswith("tactile.contact.calibration: ") and "use calibration: sim" in message
    real = str(loopback_hardware(tmp_path))
    (message,) = errors(real, table="sim")
    assert "'sim' is the simulated sensor's table" in message
    assert errors(table="sim") == [] and errors(real, table="default") == []


@pytest.mark.parametrize("tree", ["singulation.yaml", "card_insertion.yaml"])
def test_the_main_jobs_run_with_the_depth_method_in_the_sim(tree, capsys):
    argv = ["--tree", tree, "--no-record", "--set", "tactile.contact.method=depth",
            "--set", "tactile.contact.calibration=sim"]
    assert main(argv) == 0
    assert "SUCCESS" in capsys.readouterr().out


def test_a_sim_run_with_the_mini_table_exits_2_before_it_starts(capsys):
    argv = ["--tree", "singulation.yaml", "--no-record", "--set", "tactile.contact.method=depth",
            "--set", "tactile.contact.calibration=default"]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert "use calibration: sim" in captured.err and "running" not in captured.out


@pytest.mark.parametrize(("argv", "error"), [
    (["--from-sim", "--reference", "bg.png"], "--from-sim renders its own frames"),
    (["--from-sim", "--n", "2"], "argument --n: expected a number >= 3, got '2'"),
    ([], "--reference is needed (or --from-sim)"),
])
def test_calibrate_tactile_source_options_are_checked(tmp_path, capsys, argv, error):
    out = tmp_path / "c.npz"
    try:
        status = main(["calibrate-tactile", *argv, "--diameter-mm", "6.31", "--out", str(out)])
    except SystemExit as exc:  # the parser's own refusal (a bad value of an option)
        status = exc.code
    assert status == 2
    assert error in capsys.readouterr().err
    assert not Path(out).exists()


def test_from_sim_fits_at_the_scale_the_simulated_sensor_renders_at(tmp_path, capsys):
    out = tmp_path / "fine.npz"
    argv = ["calibrate-tactile", "--from-sim", "--n", "12", "--diameter-mm", "6.31",
            "--out", str(out), "--set", "sim.tactile.mm_per_px=0.05"]
    assert main(argv) == 0
    assert "0.05 mm/px" in capsys.readouterr().out
    assert read_calibration(str(out)).mm_per_px == pytest.approx(0.05)
