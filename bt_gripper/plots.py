"""Figures with matplotlib (Agg backend: files only, no display needed).

- :func:`run_figure`: one run record as four panels over tree time, with the tree's phases
  (the root's children while they ran) shaded and named: contact area with the ``c_desired``
  +-5 % band; gripper width against the MPC's target width; finger extensions and angles; tick
  compute time against the tick period, with overruns marked.
- :func:`success_bars` and :func:`confusion_figure`: the trials report's successes per object
  beside the paper's Table I, and a confusion matrix; they take plain data (no trials types).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # before pyplot: never a window, also without a display

import matplotlib.pyplot as plt
import numpy as np

PHASE_COLOURS = ("#dfe8f6", "#f6efdc", "#e3f1e3", "#f4e1e7", "#ebe3f4", "#e1f0f2", "#f2ebe1")
BAND_REL = 0.05


@dataclass
class Phase:
    """A child of the root while it ran: [start_s, end_s)."""

    name: str
    start_s: float
    end_s: float


@dataclass
class RunSeries:
    """A run record as arrays over tree time (NaN where a value is unknown)."""

    tree: str
    outcome: str | None
    rate_hz: float
    t: np.ndarray
    area_px: np.ndarray
    c_desired_px: np.ndarray
    width_mm: np.ndarray
    target_width_mm: np.ndarray
    left_mm: np.ndarray
    right_mm: np.ndarray
    left_deg: np.ndarray
    right_deg: np.ndarray
    compute_ms: np.ndarray
    overrun_t: np.ndarray
    phases: list[Phase]


def load_run(run_dir: Path) -> RunSeries:
    """Read a run record (``events.jsonl``, ``tree.yaml``, ``ticks.csv``, ``summary.json``).

    Raises FileNotFoundError when ``run_dir`` is not a run record.
    """
    import json

    import yaml

    from .monitor.adapter import read_events, tree_model_from_record
    from .monitor.recording import read_ticks, record_snapshots
    from .monitor.state import SERIES_COLUMNS, RunState

    if not (run_dir / "events.jsonl").is_file():
        raise FileNotFoundError(f"{run_dir}: not a run record (no events.jsonl)")
    summary = {}
    if (run_dir / "summary.json").is_file():
        summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    config: dict[str, Any] = {}
    if (run_dir / "config.yaml").is_file():
        config = yaml.safe_load((run_dir / "config.yaml").read_text(encoding="utf-8")) or {}
    resolved = {"root": {"sequence": {"name": "root"}}}
    if (run_dir / "tree.yaml").is_file():
        resolved = yaml.safe_load((run_dir / "tree.yaml").read_text(encoding="utf-8"))
    rate_hz = float(summary.get("rate_hz") or resolved.get("rate_hz") or 60.0)
    state = RunState(tree_model_from_record(resolved, config))
    for snap in record_snapshots(run_dir, rate_hz):
        state.apply(snap)
    rows = np.array(state.series, dtype=float).reshape(-1, len(SERIES_COLUMNS))
    col = {name: rows[:, i] for i, name in enumerate(SERIES_COLUMNS)}
    ticks = read_ticks(run_dir)
    overrun_t = []
    last = 0.0
    for r in ticks:
        n = r.get("overruns", 0.0)
        if math.isfinite(n) and n > last:
            overrun_t.append(r["t"])
            last = n
    return RunSeries(
        tree=str(resolved.get("name", run_dir.name)),
        outcome=summary.get("outcome"),
        rate_hz=rate_hz,
        t=col["t"],
        area_px=col["area_px"],
        c_desired_px=col["c_desired_px"],
        width_mm=col["width_mm"],
        target_width_mm=col["target_width_mm"],
        left_mm=col["left_mm"],
        right_mm=col["right_mm"],
        left_deg=col["left_deg"],
        right_deg=col["right_deg"],
        compute_ms=col["compute_ms"],
        overrun_t=np.array(overrun_t, dtype=float),
        phases=phases(read_events(run_dir), resolved),
    )


def phases(events: Sequence[Mapping[str, Any]], resolved: Mapping[str, Any]) -> list[Phase]:
    """The root's children as they ran: from leaving INVALID to finishing (or the run's end)."""
    ((_kind, body),) = resolved["root"].items()
    root = str(body.get("name", "root"))
    started: dict[str, float] = {}
    out: list[Phase] = []
    end_t = 0.0
    for e in events:
        t = float(e.get("t", 0.0))
        end_t = max(end_t, t)
        node = e.get("node")
        if e.get("kind") != "status" or not isinstance(node, str) or node.count("/") != 1:
            continue
        if not node.startswith(root + "/"):
            continue
        new = e.get("new")
        if new == "RUNNING" and node not in started:
            started[node] = t
        elif new in ("SUCCESS", "FAILURE", "INVALID") and node in started:
            out.append(Phase(node.split("/", 1)[1], started.pop(node), t))
    out += [Phase(n.split("/", 1)[1], s, end_t) for n, s in started.items()]
    return sorted(out, key=lambda p: p.start_s)


def _shade(ax: Any, phase_list: Sequence[Phase], *, label: bool) -> None:
    total = max((p.end_s for p in phase_list), default=0.0) - min(
        (p.start_s for p in phase_list), default=0.0
    )
    for i, p in enumerate(phase_list):
        ax.axvspan(p.start_s, p.end_s, color=PHASE_COLOURS[i % len(PHASE_COLOURS)], zorder=0, lw=0)
        if label and p.end_s - p.start_s > 0.02 * total:  # too short to name: a tick or two
            ax.text(
                (p.start_s + p.end_s) / 2,
                1.02,
                p.name,
                transform=ax.get_xaxis_transform(),
                ha="center",
                va="bottom",
                fontsize=7.5,
                rotation=30 if len(phase_list) > 6 else 0,
                clip_on=False,
            )


def run_figure(series: RunSeries) -> Any:
    """The four-panel figure of one run (a matplotlib Figure)."""
    s = series
    fig, axes = plt.subplots(4, 1, figsize=(11, 10.5), sharex=True, constrained_layout=True)
    title = f"{s.tree}" + (f" ({s.outcome})" if s.outcome else "")
    fig.suptitle(title, fontsize=12)
    for i, ax in enumerate(axes):
        _shade(ax, s.phases, label=i == 0)
        ax.grid(True, color="#cccccc", lw=0.5, alpha=0.7)

    ax = axes[0]
    c = s.c_desired_px
    ax.fill_between(
        s.t, c * (1 - BAND_REL), c * (1 + BAND_REL), color="#2e9d48", alpha=0.25, lw=0, label="c_desired ±5 %"
    )
    ax.plot(s.t, c, color="#2e9d48", lw=1, ls="--", label="c_desired")
    ax.plot(s.t, s.area_px, color="#1f6fd1", lw=1.2, label="contact area")
    ax.set_ylabel("contact area (px)")
    ax.legend(loc="upper left", fontsize=8, ncol=3)

    ax = axes[1]
    ax.plot(s.t, s.width_mm, color="#1f6fd1", lw=1.2, label="gripper width")
    ax.plot(s.t, s.target_width_mm, color="#d2691e", lw=1.6, ls=(0, (3, 2)), label="MPC target width")
    ax.set_ylabel("width (mm)")
    ax.legend(loc="upper right", fontsize=8)

    ax = axes[2]
    ax.plot(s.t, s.left_mm, color="#1f6fd1", lw=1.2, label="left extension")
    ax.plot(s.t, s.right_mm, color="#7aa9e8", lw=1.2, ls="-.", label="right extension")
    ax.set_ylabel("extension (mm)")
    twin = ax.twinx()
    twin.plot(s.t, s.left_deg, color="#c0392b", lw=1, ls="--", label="left angle")
    twin.plot(s.t, s.right_deg, color="#e69a8f", lw=1, ls=":", label="right angle")
    twin.set_ylabel("angle (deg)")
    lines = ax.get_lines() + twin.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines], loc="upper left", fontsize=8, ncol=4)

    ax = axes[3]
    ax.plot(s.t, s.compute_ms, color="#444444", lw=0.8, label="tick compute time")
    ax.axhline(
        1e3 / s.rate_hz, color="#d23b3b", lw=1, ls="--", label=f"tick period ({1e3 / s.rate_hz:.1f} ms)"
    )
    if len(s.overrun_t):
        ax.plot(
            s.overrun_t,
            np.full(len(s.overrun_t), 1e3 / s.rate_hz),
            "v",
            color="#d23b3b",
            label=f"overruns ({len(s.overrun_t)})",
        )
    finite = s.compute_ms[np.isfinite(s.compute_ms)]
    if len(finite) and finite.max() > 0:
        ax.set_yscale("log")
    ax.set_ylabel("compute (ms)")
    ax.set_xlabel("tree time (s)")
    ax.legend(loc="upper right", fontsize=8)
    if len(s.t):
        ax.set_xlim(float(s.t[0]), float(s.t[-1]))
    return fig


def write_run_plots(run_dir: Path, out_dir: Path, formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """Write ``run.<fmt>`` of ``run_dir`` into ``out_dir``; returns the files written."""
    fig = run_figure(load_run(run_dir))
    return _save(fig, out_dir, "run", formats)


def _save(fig: Any, out_dir: Path, stem: str, formats: Sequence[str]) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in formats:
        path = out_dir / f"{stem}.{fmt}"
        fig.savefig(path, dpi=110)
        written.append(path)
    plt.close(fig)
    return written


# -- trials ------------------------------------------------------------------------------------
def success_bars(
    per_object: Mapping[str, Mapping[str, tuple[int, int]]],
    paper: Mapping[str, tuple[int, int]] | None = None,
    *,
    title: str = "Successes per object",
) -> Any:
    """Bars of success rate per object, one per tree, with the paper's Table I beside.

    Args:
        per_object: object -> tree -> (successes, trials), in the order to draw.
        paper: object -> (successes, trials) of the paper's Table I (objects missing: no bar).
    """
    objects = list(per_object)
    trees = sorted(
        {t for v in per_object.values() for t in v},
        key=lambda t: list(dict.fromkeys(t2 for v in per_object.values() for t2 in v)).index(t),
    )
    groups = [*trees, *(["paper (Table I)"] if paper else [])]
    width = 0.8 / max(1, len(groups))
    x = np.arange(len(objects))
    fig, ax = plt.subplots(figsize=(max(7.0, 0.9 * len(objects) + 2), 4.6), constrained_layout=True)
    colours = ["#1f6fd1", "#d2691e", "#2e9d48", "#8e44ad", "#7f8c8d"]
    for gi, group in enumerate(groups):
        rates, labels = [], []
        for o in objects:
            cell = (paper or {}).get(o) if group == "paper (Table I)" else per_object[o].get(group)
            if cell is None or cell[1] == 0:
                rates.append(np.nan)
                labels.append("")
            else:
                rates.append(100.0 * cell[0] / cell[1])
                labels.append(f"{cell[0]}/{cell[1]}")
        colour = "#b0b0b0" if group == "paper (Table I)" else colours[gi % len(colours)]
        bars = ax.bar(x + (gi - (len(groups) - 1) / 2) * width, rates, width, label=group, color=colour)
        for bar, text in zip(bars, labels, strict=True):
            if text:
                ax.text(
                    bar.get_x() + bar.get_width() / 2,
                    bar.get_height() + 1,
                    text,
                    ha="center",
                    va="bottom",
                    fontsize=6.5,
                    rotation=90,
                )
    ax.set_xticks(x, objects, rotation=30, ha="right")
    ax.set_ylim(0, 119)
    ax.set_yticks(range(0, 101, 20))
    ax.set_ylabel("success (%)")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left", ncol=len(groups))
    ax.grid(True, axis="y", color="#cccccc", lw=0.5)
    return fig


def confusion_figure(rows: Sequence[str], cols: Sequence[str], counts: Any, *, title: str = "") -> Any:
    """A confusion matrix: true objects down, predicted labels across, counts in the cells."""
    m = np.asarray(counts, dtype=float)
    fig, ax = plt.subplots(figsize=(0.55 * len(cols) + 3, 0.5 * len(rows) + 2.2), constrained_layout=True)
    totals = m.sum(axis=1, keepdims=True)
    share = np.divide(m, totals, out=np.zeros_like(m), where=totals > 0)
    ax.imshow(share, cmap="Blues", vmin=0, vmax=1, aspect="auto")
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            if m[i, j]:
                ax.text(
                    j,
                    i,
                    str(int(m[i, j])),
                    ha="center",
                    va="center",
                    fontsize=8,
                    color="white" if share[i, j] > 0.6 else "black",
                )
    ax.set_xticks(range(len(cols)), cols, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    ax.set_xlabel("predicted label")
    ax.set_ylabel("true object")
    ax.set_title(title, fontsize=10)
    return fig


def write_trials_figures(
    run_dir: Path,
    per_object: Mapping[str, Mapping[str, tuple[int, int]]],
    paper: Mapping[str, tuple[int, int]] | None,
    confusions: Mapping[str, tuple[Sequence[str], Sequence[str], Any]],
    formats: Sequence[str] = ("png", "svg"),
) -> list[Path]:
    """``successes.<fmt>`` and ``confusion-<tree>.<fmt>`` of a trials series into ``run_dir``.

    ``confusions``: tree -> (rows, cols, counts) of its confusion matrix.
    """
    written = _save(success_bars(per_object, paper), run_dir, "successes", formats)
    for tree, (rows, cols, counts) in confusions.items():
        total = int(np.asarray(counts).sum())
        correct = sum(
            int(np.asarray(counts)[i, list(cols).index(r)]) for i, r in enumerate(rows) if r in cols
        )
        fig = confusion_figure(rows, cols, counts, title=f"{tree}: {correct}/{total} labelled correctly")
        written += _save(fig, run_dir, f"confusion-{tree}", formats)
    return written


__all__ = [
    "confusion_figure",
    "load_run",
    "run_figure",
    "success_bars",
    "write_run_plots",
    "write_trials_figures",
]
