"""``plot RUN_DIR`` on every kind of record, and the trials figures (matplotlib, Agg)."""

from __future__ import annotations

import json
import re
import shlex
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _records import TRIAL_OBJECT, make_records
from hostile import cli

from bt_gripper.cli import main
from bt_gripper.engine.records import read_events
from bt_gripper.plots import (
    MAX_BUCKETS,
    load_run,
    run_figure,
    success_bars,
    thin,
    write_run_plots,
    write_trials_figures,
)
from bt_gripper.trials import report
from bt_gripper.trials.trial import TrialResult

KINDS = ("singulation", "card", "trial")


@pytest.fixture(scope="module")
def records(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return make_records(tmp_path_factory.mktemp("plot"))


@pytest.fixture(scope="module")
def singulation_run(records: dict[str, Path]) -> Path:
    return records["singulation"]


def _has_data(artist: Any) -> bool:
    """Whether a line, collection, bar or container of them shows a finite point."""
    if artist is None:
        return False
    if isinstance(artist, (tuple, list)):  # a container: bars, error bars
        return any(_has_data(a) for a in artist)
    if hasattr(artist, "get_height"):  # a bar
        return bool(np.isfinite(artist.get_height()))
    if hasattr(artist, "get_xydata"):
        xy = np.asarray(artist.get_xydata(), dtype=float)
        return bool(len(xy) and np.isfinite(xy).all(axis=1).any())
    paths = artist.get_paths()
    return any(len(p.vertices) and np.isfinite(p.vertices).all(axis=1).any() for p in paths)


def drawn_labels(ax: Any) -> list[str]:
    """The labels of what the panel shows: labelled lines and collections with a finite point."""
    artists = [*ax.lines, *ax.collections, *ax.containers]
    out = []
    for artist in artists:
        label = artist.get_label()
        if not label or label.startswith("_"):
            continue
        if _has_data(artist):
            out.append(label)
    return sorted(out)


def legend_labels(ax: Any) -> list[str]:
    legend = ax.get_legend()
    return sorted(t.get_text() for t in legend.get_texts()) if legend else []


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
    assert s.notes == []


def test_plot_command_writes_png_and_svg(singulation_run: Path, tmp_path: Path, capsys) -> None:
    assert main(["plot", str(singulation_run), "--out", str(tmp_path)]) == 0
    png, svg = tmp_path / "run.png", tmp_path / "run.svg"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50_000
    text = svg.read_text(encoding="utf-8")
    assert "<svg" in text and "contact area" in text and "MPC target width" in text
    out = capsys.readouterr()
    assert f"wrote {png}" in out.out and out.err == ""


@pytest.mark.parametrize("kind", KINDS)
def test_every_legend_entry_is_a_drawn_line_and_every_drawn_line_is_in_its_legend(
    records: dict[str, Path], kind: str
) -> None:
    fig = run_figure(load_run(records[kind]))
    for ax in fig.axes:
        assert legend_labels(ax) == drawn_labels(ax), ax.get_ylabel()
        assert drawn_labels(ax), f"an empty panel: {ax.get_ylabel()}"


def _panels(fig: Any) -> list[str]:
    return [ax.get_ylabel() for ax in fig.axes]


def test_a_singulation_draws_area_width_fingers_and_compute(records: dict[str, Path]) -> None:
    fig = run_figure(load_run(records["singulation"]))
    panels = ["contact area (px)", "width (mm)", "extension (mm)", "angle (deg)", "compute (ms)"]
    assert _panels(fig) == panels
    by_name = dict(zip(_panels(fig), fig.axes, strict=True))
    assert "c_desired ±5 %" in legend_labels(by_name["contact area (px)"])
    assert "MPC target width" in legend_labels(by_name["width (mm)"])


@pytest.mark.parametrize(
    ("kind", "expected"),
    [("singulation", "singulation · pla_ball_1 · seed 3 · success"),
     ("card", "card_insertion · card · seed 1 · success"),
     ("trial", f"singulation · {TRIAL_OBJECT} · seed ")],
)
def test_titles_carry_tree_object_and_seed(records: dict[str, Path], kind: str, expected: str) -> None:
    fig = run_figure(load_run(records[kind]))
    title = fig._suptitle.get_text()
    assert title.startswith(expected), title
    if kind == "trial":
        seed = json.loads((records["series"] / "trials.jsonl").read_text().splitlines()[0])["seed"]
        assert title == f"singulation · {TRIAL_OBJECT} · seed {seed} · success"


def test_no_axis_spans_less_than_its_units_minimum(records: dict[str, Path]) -> None:
    fig = run_figure(load_run(records["singulation"]))
    angle = dict(zip(_panels(fig), fig.axes, strict=True))["angle (deg)"]
    low, high = angle.get_ylim()
    assert high - low >= 2.0 - 1e-9 and low < 0 < high  # both angles 0 all run: a flat line at 0
    fig = run_figure(load_run(records["trial"]))
    width = dict(zip(_panels(fig), fig.axes, strict=True))["width (mm)"]
    low, high = width.get_ylim()
    assert high - low >= 1.0 - 1e-9  # the MPC's target moves by 0.4 mm: within one axis millimetre


def _push_counts(record: Path) -> dict[str, int]:
    """Pushes per axis as the explore_push nodes told them when they finished."""
    out = {}
    for e in read_events(record):
        found = re.match(r"(\w): edge at .* after (\d+) push", str(e.get("msg", "")))
        if e["kind"] == "status" and e["new"] == "SUCCESS" and found:
            out[found[1]] = int(found[2])
    return out


def test_a_card_run_draws_its_skills_edge_pushes_and_grip(records: dict[str, Path]) -> None:
    s = load_run(records["card"])
    fig = run_figure(s)
    assert _panels(fig) == ["skill", "edge (image px)", "pushes", "grip width (mm)", "compute (ms)"]
    timeline = fig.axes[0]
    rows = [t.get_text() for t in timeline.get_yticklabels()]
    assert {"scoop", "detect_card_side", "explore_x", "rotate_card", "explore_y", "insert_card"} <= set(rows)
    assert "pick_up/move_to" in rows and "insert/move_to" in rows  # the same name twice: told apart
    pushes = {e.axis: len(e.push_t) for e in s.explorations}
    assert pushes == _push_counts(records["card"]) and set(pushes) == {"x", "y"}
    assert {(e.axis, e.target_px) for e in s.explorations} == {("x", 195.0), ("y", 184.0)}
    events = read_events(records["card"])
    edges = [e["value"] for e in events if e["kind"] == "bb" and e["key"] == "card.edge_px"]
    assert list(s.edge_px) == edges and len(edges) == sum(pushes.values()) + 2  # a reading before each push
    legend = legend_labels(fig.axes[2])
    assert legend == sorted(f"{axis}: {n} push(es)" for axis, n in pushes.items())
    assert "target x (195 px)" in legend_labels(fig.axes[1])


def test_a_trial_record_draws_its_events_and_says_how_to_record_the_rest(
    records: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    trial = records["trial"]
    assert main(["plot", str(trial), "--out", str(tmp_path / "fig"), "--format", "png"]) == 0
    (note,) = capsys.readouterr().err.splitlines()
    assert note.startswith(f"{trial / 'ticks.csv'}: warning: missing")
    assert "no gripper width, finger or tick time panels" in note
    assert _panels(run_figure(load_run(trial))) == ["contact area (px)", "width (mm)"]
    # the advice works: the command it gives records the same run, with its ticks
    command = shlex.split(note.split("full record: ", 1)[1])
    assert command[:2] == ["python", "main.py"] and command[-2:] == ["--record", "DIR"]
    again = tmp_path / "again"
    assert main([*command[2:-1], str(again)]) == 0
    assert (again / "ticks.csv").is_file()
    ticks = json.loads((trial / "summary.json").read_text())["ticks"]
    assert json.loads((again / "summary.json").read_text())["ticks"] == ticks
    assert len(load_run(again).t) == ticks


def test_an_old_record_without_ticks_csv_still_plots(singulation_run: Path, tmp_path: Path) -> None:
    old = tmp_path / "old"
    shutil.copytree(singulation_run, old)
    (old / "ticks.csv").unlink()
    s = load_run(old)
    assert np.isnan(s.width_mm).all() and np.isfinite(s.area_px).any()
    assert any("ticks.csv: warning: missing" in n for n in s.notes)
    assert write_run_plots(old, tmp_path / "out", ["png"])[0].is_file()


def test_thinning_keeps_the_point_budget_spikes_and_gaps() -> None:
    n = 1_000_003
    x = np.arange(n) / 60.0
    y = np.sin(x)
    y[123_457] = 50.0  # one spike
    y[600_000:640_000] = np.nan  # a gap wider than a stretch
    tx, ty = thin(x, y)
    assert len(tx) <= 2 * MAX_BUCKETS and np.all(np.diff(tx) >= 0)
    assert np.nanmax(ty) == 50.0 and np.nanmin(ty) == pytest.approx(-1.0, abs=1e-6)
    gap = (tx > x[600_000]) & (tx < x[639_999])
    assert gap.any() and np.isnan(ty[gap]).all()
    short = np.arange(10.0)
    assert thin(short, short)[1] is short  # short series come back whole


def _long_record(source: Path, folder: Path, rows: int) -> Path:
    """``source`` with a synthetic ticks.csv of ``rows`` ticks (numbers at full precision)."""
    shutil.copytree(source, folder)
    rng = np.random.default_rng(0)
    rest = [f"{c:.6g},0,{w:.9g},{lm:.9g},{rm:.9g},0,0" for c, w, lm, rm in zip(
        rng.lognormal(-1.5, 1, 1000), 19.5 + 0.1 * rng.standard_normal(1000), rng.uniform(0, 6, 1000),
        rng.uniform(0, 6, 1000), strict=True)]
    lines = [f"{i},{i / 60:.10g},{rest[i % 1000]}" for i in range(rows)]
    header = "tick,t,compute_ms,overruns,width_mm,left_mm,right_mm,left_deg,right_deg\n"
    (folder / "ticks.csv").write_text(header + "\n".join(lines) + "\n", encoding="utf-8")
    return folder


def test_a_long_run_draws_at_most_the_point_budget_per_line(singulation_run: Path, tmp_path: Path) -> None:
    s = load_run(_long_record(singulation_run, tmp_path / "long", 100_000))
    assert len(s.t) == 100_000
    fig = run_figure(s)
    sizes = [len(line.get_xdata()) for ax in fig.axes for line in ax.lines]
    assert max(sizes) <= 2 * MAX_BUCKETS and max(sizes) > MAX_BUCKETS


def test_a_60_mb_tick_table_plots_in_bounded_memory(singulation_run: Path, tmp_path: Path) -> None:
    record = _long_record(singulation_run, tmp_path / "r", 930_000)
    size = (record / "ticks.csv").stat().st_size
    assert 60e6 < size < 64 << 20  # 60 MB, within the 64 MiB of inputs.file_mib
    outcome = cli(tmp_path, "plot", "r", "--format", "png", "--out", "fig", timeout_s=60)
    assert outcome.code == 0 and (tmp_path / "fig" / "run.png").is_file(), outcome.describe()
    assert outcome.max_rss_mib < 1024, outcome.describe()
    # 3.2 s on the idle two-core machine (16 s before thinning); the bound leaves room for load
    assert outcome.seconds < 30, outcome.describe()


# -- the trials figures ---------------------------------------------------------------------------
def _intervals(ax: Any) -> list[tuple[float, float]]:
    """(low, high) of every error bar drawn, in %."""
    out = []
    for container in ax.containers:
        if type(container).__name__ == "ErrorbarContainer":
            for segment in container.lines[2][0].get_segments():
                out.append((float(segment[0][1]), float(segment[1][1])))
    return out


def test_success_bars_show_wilson_95_percent_intervals() -> None:
    from scipy.stats import binomtest

    fig = success_bars({"almond": {"singulation": (9, 15)}, "golf_ball": {"singulation": (15, 15)}},
                       {"almond": (10, 15), "golf_ball": (14, 15)})
    ax = fig.axes[0]
    got = sorted(_intervals(ax))
    expected = []
    for k, n in ((9, 15), (15, 15), (10, 15), (14, 15)):
        ci = binomtest(k, n).proportion_ci(method="wilson")
        expected.append((100 * ci.low, 100 * ci.high))
    assert np.ravel(got) == pytest.approx(np.ravel(sorted(expected)))
    assert got[0] == pytest.approx((35.7, 80.2), abs=0.1)  # 9/15 (Wilson), not the normal +-25 pp
    assert legend_labels(ax) == drawn_labels(ax) == sorted(
        ["singulation", "paper (Table I)", "Wilson 95 % interval"])


def test_the_reports_draw_the_papers_figures_for_both_tasks(tmp_path: Path) -> None:
    objects = ["tree_seed_1", "strawberry"]
    singulation = [TrialResult("singulation", o, 0, 0, "success", True) for o in objects]
    report.write_report(tmp_path / "s", singulation, ["singulation"], objects, {})
    svg = (tmp_path / "s" / "successes.svg").read_text(encoding="utf-8")
    assert "paper (Table I)" in svg and "13/15" in svg and "9/15" in svg and "Wilson 95 % interval" in svg
    card = [TrialResult("card_insertion", "card", i, i, "success", i != 1) for i in range(3)]
    report.write_report(tmp_path / "c", card, ["card_insertion"], ["card"], {"task": "card"})
    svg = (tmp_path / "c" / "successes.svg").read_text(encoding="utf-8")
    assert "paper (V-B)" in svg and "10/10" in svg and "2/3" in svg and "Table I" not in svg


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
