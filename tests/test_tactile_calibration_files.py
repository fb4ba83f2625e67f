"""Depth calibration files: a bad one is refused with its path and what is wrong, before a run
moves a device; one that could not work is not written; the monitor measures with the
configured method, as the skills do. (tests/test_hostile_tactile.py gives main.py many more.)"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bt_gripper.cli import main
from bt_gripper.engine.config import load_config
from bt_gripper.errors import InputError
from bt_gripper.monitor.tactile import ContactOverlay
from bt_gripper.perception.depth import DepthCalibration
from bt_gripper.tactile_files import (
    calibration_problem,
    check_calibration,
    read_calibration,
    write_calibration,
)
from drivers.sim import contact as shapes
from drivers.sim.gelsight import GelSightRenderer, GelSightSimConfig

MINI_MM_PER_PX = 0.0634


def _table(**changes: object) -> dict[str, object]:
    arrays: dict[str, object] = {"version": np.array(2), "table": np.zeros((48, 48, 48, 2), np.float32),
                                 "bin_grey": 4.0, "range_grey": 96.0, "mm_per_px": MINI_MM_PER_PX}
    arrays.update(changes)
    return arrays


def _write(path: Path, kind: str) -> None:
    if kind == "text":
        path.write_text("not a calibration")
    elif kind == "one array":
        with path.open("wb") as fh:
            np.save(fh, np.zeros(3))
    elif kind == "cut short":
        path.write_bytes(read_calibration_bytes()[:100])
    elif kind == "wrong keys":
        np.savez(path, a=np.zeros(2))
    elif kind == "object array":
        np.savez(path, **_table(version=np.array([{"a": 1}], dtype=object)))
    elif kind == "wrong shape":
        np.savez(path, **_table(table=np.zeros((3, 3))))
    elif kind == "NaN slopes":
        np.savez(path, **_table(table=np.full((48, 48, 48, 2), np.nan)))
    elif kind == "zero bin":
        np.savez(path, **_table(bin_grey=0.0))
    else:  # pragma: no cover - the parameters below
        raise AssertionError(kind)


def read_calibration_bytes() -> bytes:
    from bt_gripper.tactile_files import calibration_path

    return calibration_path("default").read_bytes()


@pytest.mark.parametrize(("kind", "reason"), [
    ("text", "not the .npz archive calibrate-tactile writes"),
    ("one array", "not the .npz archive calibrate-tactile writes"),
    ("cut short", "not the .npz archive calibrate-tactile writes"),
    ("wrong keys", "missing version, table"),
    ("object array", "Object arrays cannot be loaded"),
    ("wrong shape", "expected shape (48, 48, 48, 2), got (3, 3)"),
    ("NaN slopes", "table: holds values that are not finite (NaN or inf)"),
    ("zero bin", "bin_grey: expected a value > 0, got 0.0"),
])
def test_a_bad_calibration_file_is_refused_with_its_path_and_reason(tmp_path, kind, reason):
    path = tmp_path / "cal.npz"
    _write(path, kind)
    with pytest.raises(ValueError) as caught:
        read_calibration(str(path))
    assert str(caught.value).startswith(f"{path}: not a readable tactile calibration (")
    assert reason in str(caught.value)


def test_a_missing_calibration_file_says_how_to_make_one(tmp_path):
    with pytest.raises(ValueError, match=r"no such calibration file .*calibrate-tactile"):
        read_calibration(str(tmp_path / "none.npz"))


def test_a_calibration_made_at_another_scale_is_refused(tmp_path):
    shipped = read_calibration("default")
    assert check_calibration("default", MINI_MM_PER_PX) is not None
    assert check_calibration("default", MINI_MM_PER_PX * 1.005).table.shape == shipped.table.shape
    expected = r"made at 0\.0634 mm/px, but tactile\.mm_per_px is 0\.1: calibrate again"
    with pytest.raises(ValueError, match=expected):
        check_calibration("default", 0.1)


@pytest.mark.parametrize("kind", ["text", "other scale"])
def test_a_run_with_a_bad_calibration_exits_2_at_the_config_key_before_the_tree_ticks(tmp_path, capsys, kind):
    path = tmp_path / "cal.npz"
    if kind == "text":
        _write(path, "text")
    else:
        write_calibration(path, read_calibration("default"))
    argv = ["--tree", "singulation.yaml", "--record", str(tmp_path / "runs"),
            "--set", "tactile.contact.method=depth", "--set", f"tactile.contact.calibration={path}"]
    if kind == "other scale":
        argv += ["--set", "tactile.mm_per_px=0.05"]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert "error: tactile.contact.calibration:" in captured.err
    assert str(path) in captured.err
    assert "running" not in captured.out  # refused at the config, before connecting
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("method", ["difference", "depth"])
def test_the_monitor_masks_contact_with_the_configured_method(method):
    renderer = GelSightRenderer(GelSightSimConfig(), seed=3)
    reference = renderer.render(np.zeros((240, 320), np.float32))
    height = shapes.sphere(5.0, 0.6, (2.0, -1.5))
    ball = renderer.render(height)
    contact = {"method": method} if method == "difference" else {"method": method, "calibration": "sim"}
    overlay = ContactOverlay({"tactile": {"contact": contact}})
    overlay.set_reference(reference)
    mask, area = overlay.measure(ball)
    assert mask is not None and area is not None
    # The region the method reads: the whole contact (difference), or deeper than its threshold.
    inside = height > (0.0 if method == "difference" else 0.18)
    assert area == pytest.approx(np.count_nonzero(inside), rel=0.15)
    assert np.count_nonzero((mask > 0) & inside) > 0.85 * np.count_nonzero(inside)
    _, empty = overlay.measure(reference)
    assert empty == 0


# --------------------------------------------------------------------------- meaning, when written


def _shipped(**changes: object) -> DepthCalibration:
    return replace(read_calibration("default"), **changes)  # type: ignore[arg-type]


@pytest.mark.parametrize(("changes", "reason"), [
    ({"table": np.zeros((48, 48, 48, 2), np.float32)}, "maps every colour change to the same slope (0, 0)"),
    ({"table": np.full((48, 48, 48, 2), -0.2, np.float32)}, "to the same slope (-0.2"),
    ({"table": np.full((48, 48, 48, 2), 1e5, np.float32)}, "table: holds values that are not"),  # f16: inf
    ({"gain_coef": np.array([20.7, 0.0, 0.0, 0.0]), "gain_range": (1e9, 1e9)}, "the slope gain ranges 1e+09"),
    ({"gain_coef": np.array([np.nan, 0.0, 0.0, 0.0])}, "gain_coef: holds values that are not finite"),
    ({"gain_range": (1e-6, 1.0)}, "the slope gain ranges 1e-06..1"),
])
def test_a_calibration_that_could_not_work_is_not_written(tmp_path, changes, reason):
    """What ``calibrate-tactile --shrink-px nan`` once wrote (a table of zeros, gains of 1e9) and
    its kin are refused before a byte is written; a file already there stays as it was."""
    path = tmp_path / "cal.npz"
    path.write_bytes(b"the old calibration")
    with pytest.raises(InputError) as caught:
        write_calibration(path, _shipped(**changes))
    (diagnostic,) = caught.value.diagnostics
    assert diagnostic.file == str(path) and reason in diagnostic.message
    assert "nothing written" in diagnostic.message
    assert path.read_bytes() == b"the old calibration"
    assert [p.name for p in tmp_path.iterdir()] == ["cal.npz"]  # no temporary file left


def test_calibrate_tactile_exits_2_and_writes_nothing_when_the_fit_could_not_work(tmp_path, capsys,
                                                                                 monkeypatch):
    from bt_gripper.commands import calibrate_tactile
    from bt_gripper.perception.calibration import CalibrationResult

    blind = CalibrationResult(_shipped(table=np.zeros((48, 48, 48, 2), np.float32)), (), (), (1.0,), (0.5,))
    monkeypatch.setattr(calibrate_tactile, "fit_calibration", lambda *a, **k: blind)
    real = Path(__file__).parent / "data" / "real_gelsight" / "gelslam_balls"
    parser = argparse.ArgumentParser()
    calibrate_tactile.configure_parser(parser)
    out = tmp_path / "cal.npz"
    args = parser.parse_args(["--reference", str(real / "reference.png"), "--balls",
                              str(real / "ball_6.310mm_01.png"), "--diameter-mm", "6.31", "--out", str(out)])
    assert calibrate_tactile.run(args, load_config()) == 2
    captured = capsys.readouterr()
    assert f"{out}: error: the fitted calibration could not work: the table maps every colour" in captured.err
    assert "wrote" not in captured.out and not out.exists()


@pytest.mark.parametrize("name", ["default", "sim"])
def test_the_shipped_calibrations_mean_something(name):
    assert calibration_problem(read_calibration(name)) is None
