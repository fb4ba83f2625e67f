"""``plot RUN_DIR`` and the trials figures (matplotlib, Agg)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from bt_gripper.cli import main
from bt_gripper.plots import load_run, write_run_plots, write_trials_figures


@pytest.fixture(scope="module")
def singulation_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run_dir = tmp_path_factory.mktemp("plot") / "run"
    assert main(["--tree", "singulation", "--record", str(run_dir), "--seed", "3"]) == 0
    return run_dir


def test_the_record_holds_what_the_plots_need(singulation_run: Path) -> None:
    s = load_run(singulation_run)
    assert len(s.t) == len(s.width_mm) and len(s.t) > 1000
    assert np.allclose(np.diff(s.t), 1 / 60, atol=1e-5)  # one row per tick
    held = np.isfinite(s.c_desired_px)
    assert held.any() and np.nanmax(s.c_desired_px) == pytest.approx(5500)
    # while the MPC holds, the area stays near c_desired and the target near the width
    late = held & (s.t > s.t[held][0] + 6)
    assert abs(np.nanmedian(s.area_px[late]) - 5500) < 0.05 * 5500
    assert np.nanmax(np.abs(s.target_width_mm[late] - s.width_mm[late])) < 2.0
    assert np.isnan(s.area_px[~held]).all()  # no stale area outside the grasp
    assert np.nanmax(s.left_mm) > 3  # the rub strokes
    assert np.nanmin(s.compute_ms) > 0 and np.nanmedian(s.compute_ms) < 16.7  # in ms, not s
    names = [p.name for p in s.phases]
    assert names[:3] == ["home", "approach", "grasp"] and "rub" in names
    grasp = next(p for p in s.phases if p.name == "grasp")
    assert grasp.start_s < s.t[held][0] + 1e-9 < grasp.end_s


def test_plot_command_writes_png_and_svg(singulation_run: Path, tmp_path: Path, capsys) -> None:
    assert main(["plot", str(singulation_run), "--out", str(tmp_path)]) == 0
    png, svg = tmp_path / "run.png", tmp_path / "run.svg"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50_000
    text = svg.read_text(encoding="utf-8")
    assert "<svg" in text and "contact area" in text and "MPC target width" in text
    assert f"wrote {png}" in capsys.readouterr().out


def test_plot_rejects_what_is_not_a_record(tmp_path: Path, capsys) -> None:
    assert main(["plot", str(tmp_path)]) == 2
    assert "not a run record" in capsys.readouterr().err
    assert main(["plot", str(tmp_path), "--format", "gif"]) == 2


def test_an_old_record_without_ticks_csv_still_plots(singulation_run: Path, tmp_path: Path) -> None:
    import shutil

    old = tmp_path / "old"
    shutil.copytree(singulation_run, old)
    (old / "ticks.csv").unlink()
    s = load_run(old)
    assert np.isnan(s.width_mm).all() and np.isfinite(s.area_px).any()
    assert write_run_plots(old, tmp_path / "out", ["png"])[0].is_file()


def test_trials_figures_from_plain_data(tmp_path: Path) -> None:
    per_object = {"almond": {"singulation": (9, 15)}, "golf_ball": {"singulation": (15, 15)}}
    paper = {"almond": (10, 15), "golf_ball": (14, 15)}
    counts = np.array([[8, 1, 0], [0, 15, 0]])
    written = write_trials_figures(
        tmp_path,
        per_object,
        paper,
        {"singulation": (("almond", "golf_ball"), ("almond", "golf_ball", "peanut"), counts)},
        formats=("png", "svg"),
    )
    assert {p.name for p in written} == {
        "successes.png",
        "successes.svg",
        "confusion-singulation.png",
        "confusion-singulation.svg",
    }
    svg = (tmp_path / "successes.svg").read_text(encoding="utf-8")
    assert "paper (Table I)" in svg and "9/15" in svg and "14/15" in svg
    assert "23/24 labelled correctly" in (tmp_path / "confusion-singulation.svg").read_text(encoding="utf-8")
    assert not math.isnan(counts.sum())
