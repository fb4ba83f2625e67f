"""The report of a sweep, from its results: tables, the best setting per object, heat maps.

Files written into the sweep's folder:

- ``report.md``: the cells pooled over the objects with 95 % Wilson intervals and Fisher's exact
  test against the defaults, the best setting per object, the per-object table;
- ``cells.csv``: one row per cell and object (and ``all``): successes, trials, rate, Wilson
  bounds, the defaults' counts and the p-value against them, whether it is the best;
- ``heatmap.png``: success rate of every cell (rows) on every object (columns);
- ``heatmap-grid.png`` (two axes or more): the pooled rate over the first two axes, one panel
  per setting of the others;
- ``summary.json``: the counts and the settings of the run.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import inputs
from .grid import Axis, Cell, show
from .stats import Rate, best, fisher_p

ALL = "all"


@dataclass
class Tally:
    """Rates by (cell id, object or ``all``), with what did not count."""

    rates: dict[tuple[str, str], Rate]
    infrastructure: int
    errors: int
    finished: int


def tally(rows: Sequence[dict[str, str]], cells: Sequence[Cell], objects: Sequence[str]) -> Tally:
    held: dict[tuple[str, str], int] = {}
    counted: dict[tuple[str, str], int] = {}
    infra = errors = 0
    for row in rows:
        if row["outcome"] == "infrastructure":
            infra += 1
        if row["outcome"] == "error":
            errors += 1
        if row["counted"] != "true":
            continue
        for scope in (row["object"], ALL):
            k = (row["cell"], scope)
            counted[k] = counted.get(k, 0) + 1
            held[k] = held.get(k, 0) + (row["held"] == "true")
    rates = {
        (c.id, o): Rate(held.get((c.id, o), 0), counted.get((c.id, o), 0))
        for c in cells
        for o in (*objects, ALL)
    }
    return Tally(rates, infra, errors, len(rows))


def _p(p: float | None) -> str:
    return "-" if p is None else f"{p:.3g}"


def _diff(a: Rate, b: Rate) -> str:
    if a.value is None or b.value is None:
        return "-"
    return f"{100 * (a.value - b.value):+.0f} pp"


def cells_csv(t: Tally, cells: Sequence[Cell], axes: Sequence[Axis], objects: Sequence[str]) -> str:
    base = next(c for c in cells if c.baseline)
    winners = {o: (best([(c.id, t.rates[(c.id, o)]) for c in cells]) or ("",))[0] for o in (*objects, ALL)}
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        [
            "cell",
            *(f"grid.{a.key}" for a in axes),
            "defaults",
            "object",
            "successes",
            "trials",
            "rate",
            "wilson_low",
            "wilson_high",
            "defaults_successes",
            "defaults_trials",
            "p_vs_defaults",
            "best",
        ]
    )
    for c in cells:
        for o in (*objects, ALL):
            r, b = t.rates[(c.id, o)], t.rates[(base.id, o)]
            low, high = r.wilson or (None, None)
            w.writerow(
                [
                    c.id,
                    *(show(v) for _, v in c.settings),
                    str(c.baseline).lower(),
                    o,
                    r.successes,
                    r.trials,
                    "" if r.value is None else f"{r.value:.4f}",
                    "" if low is None else f"{low:.4f}",
                    "" if high is None else f"{high:.4f}",
                    b.successes,
                    b.trials,
                    "" if c.baseline else _p(fisher_p(r, b)).replace("-", ""),
                    str(winners[o] == c.id).lower(),
                ]
            )
    return buf.getvalue()


def markdown(
    t: Tally,
    cells: Sequence[Cell],
    axes: Sequence[Axis],
    objects: Sequence[str],
    meta: dict[str, Any],
    images: Sequence[str],
) -> str:
    base = next(c for c in cells if c.baseline)
    keys = [a.key for a in axes]
    lines = [
        f"# Sweep of {meta['tree']} ({meta['tree_name']})",
        "",
        f"- grid: {'; '.join(f'`{a.key}` = ' + ', '.join(show(v) for v in a.values) for a in axes)}"
        + (" (plus the defaults)" if base.id == "defaults" else ""),
        f"- {len(cells)} cells x {len(objects)} object(s) x {meta['n']} seeds = {meta['planned']} trials; "
        f"series seed {meta['seed']}; every cell meets the same scenes (seeds)",
        f"- finished: {t.finished} of {meta['planned']}"
        + (
            f"; **interrupted**, {meta['planned'] - t.finished} trials missing (resume with "
            f"`--resume {meta['folder']}`)"
            if t.finished < meta["planned"]
            else ""
        ),
        f"- infrastructure failures (a worker died twice; not counted): {t.infrastructure}; "
        f"broken trials (outcome error, counted as not held): {t.errors}",
        f"- executor: {meta['executor']}; wall time of this run {meta['wall_time_s']:.1f} s",
        f"- defaults: cell {base.id} ({base.label()})",
        "",
        "A success is the object held through the rub (as in the trials report). Intervals are 95 % "
        "Wilson score intervals; p is the two-sided Fisher exact test of the cell against the "
        "defaults on the same objects, uncorrected for the number of cells compared.",
        "",
        "## Cells, all objects pooled",
        "",
        "| cell | "
        + " | ".join(f"`{k}`" for k in keys)
        + " | success [95 % CI] | Δ vs defaults | p (Fisher) |",
        "|---|" + "---|" * len(keys) + "---|---|---|",
    ]
    for c in cells:
        r, b = t.rates[(c.id, ALL)], t.rates[(base.id, ALL)]
        name = f"**{c.id}** (defaults)" if c.baseline else c.id
        p = "-" if c.baseline else _p(fisher_p(r, b))
        diff = "-" if c.baseline else _diff(r, b)
        lines.append(
            f"| {name} | " + " | ".join(show(v) for _, v in c.settings) + f" | {r.cell()} | {diff} | {p} |"
        )
    lines += [
        "",
        "## Best setting per object",
        "",
        "| object | best cell | setting | success [95 % CI] | defaults | p (Fisher) |",
        "|---|---|---|---|---|---|",
    ]
    by_id = {c.id: c for c in cells}
    for o in (*objects, ALL):
        top = best([(c.id, t.rates[(c.id, o)]) for c in cells])
        if top is None:
            lines.append(f"| {o} | - | - | - | - | - |")
            continue
        cid, r, ties = top
        b = t.rates[(base.id, o)]
        tie = f" (tied with {ties} other cell{'s' if ties != 1 else ''})" if ties else ""
        shown = f"**{o}**" if o == ALL else o
        lines.append(
            f"| {shown} | {cid}{tie} | {by_id[cid].label()} | {r.cell()} | {b.cell()} | "
            f"{'-' if cid == base.id else _p(fisher_p(r, b))} |"
        )
    lines += [
        "",
        "## Per object",
        "",
        "Successes/trials of each cell on each object; `*` marks p < 0.05 against the defaults "
        "on that object.",
        "",
        "| cell | " + " | ".join(objects) + " |",
        "|---|" + "---|" * len(objects),
    ]
    for c in cells:
        row = []
        for o in objects:
            r, b = t.rates[(c.id, o)], t.rates[(base.id, o)]
            p = None if c.baseline else fisher_p(r, b)
            row.append(
                "-"
                if not r.trials
                else f"{r.successes}/{r.trials}{'*' if p is not None and p < 0.05 else ''}"
            )
        lines.append(f"| {c.id}{' (defaults)' if c.baseline else ''} | " + " | ".join(row) + " |")
    if images:
        lines += ["", "## Heat maps", ""]
        lines += [f"![{name}]({name})" for name in images]
    lines += ["", "Cells: " + "; ".join(f"{c.id} = {c.label()}" for c in cells), ""]
    return "\n".join(lines) + "\n"


# -- plots -------------------------------------------------------------------------------------
def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on a cluster node or in CI
    import matplotlib.pyplot as plt

    return plt


#: Perceptually uniform and readable with every common colour-vision deficiency (and in grey).
CMAP = "viridis"
RATE_LABEL = "held through the rub (share of trials)"


def _cmap(plt: Any) -> Any:
    return plt.get_cmap(CMAP).with_extremes(bad="#dddddd")  # no trials: light grey


def _ink(value: float) -> str:
    """Text colour on a cell of ``value``: white on viridis' dark blues and purples, black on its
    greens and yellows."""
    return "white" if value < 0.55 else "black"


def _colorbar(fig: Any, im: Any, **where: Any) -> None:
    bar = fig.colorbar(im, **where)
    bar.set_label(RATE_LABEL, fontsize=8)
    bar.set_ticks([0, 0.25, 0.5, 0.75, 1.0], labels=["0%", "25%", "50%", "75%", "100%"])
    bar.ax.tick_params(labelsize=7)


def _save(plt: Any, fig: Any, path: Path, **how: Any) -> None:
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", **how)
    finally:
        plt.close(fig)
    inputs.write_output(path, buf.getvalue(), "heat map")


def _short(c: Cell) -> str:
    return ", ".join(f"{k.rsplit('.', 1)[-1]}={show(v)}" for k, v in c.settings)


def heatmap_cells(t: Tally, cells: Sequence[Cell], objects: Sequence[str], path: Path, title: str) -> None:
    """Cells down, objects (and all) across; colour the success rate, text the counts."""
    import numpy as np

    plt = _pyplot()
    cols = [*objects, ALL]
    data = np.full((len(cells), len(cols)), np.nan)
    for i, c in enumerate(cells):
        for j, o in enumerate(cols):
            v = t.rates[(c.id, o)].value
            if v is not None:
                data[i, j] = v
    width = 2.8 + 0.95 * len(cols) + 0.06 * max(len(_short(c)) for c in cells)
    fig, ax = plt.subplots(figsize=(width, 1.6 + 0.36 * len(cells)), dpi=110)
    im = ax.imshow(np.ma.masked_invalid(data), cmap=_cmap(plt), vmin=0.0, vmax=1.0, aspect="auto")
    ax.set_xticks(range(len(cols)), cols, rotation=35, ha="right", fontsize=8)
    labels = [f"{c.id}  {_short(c)}" + ("  (defaults)" if c.baseline else "") for c in cells]
    ax.set_yticks(range(len(cells)), labels, fontsize=8)
    for i, c in enumerate(cells):
        if c.baseline:
            ax.get_yticklabels()[i].set_fontweight("bold")
        for j, o in enumerate(cols):
            r = t.rates[(c.id, o)]
            text = "-" if not r.trials else f"{r.successes}/{r.trials}"
            ink = "black" if np.isnan(data[i, j]) else _ink(data[i, j])
            ax.text(j, i, text, ha="center", va="center", fontsize=7, color=ink)
    for j, o in enumerate(cols):  # the best cell of each column, outlined black and white
        top = best([(c.id, t.rates[(c.id, o)]) for c in cells])
        if top is not None:
            i = [c.id for c in cells].index(top[0])
            for edge, width in (("black", 3.0), ("white", 1.2)):  # seen on dark and light cells
                box = plt.Rectangle((j - 0.46, i - 0.46), 0.92, 0.92, fill=False, edgecolor=edge)
                ax.add_patch(box).set_linewidth(width)
    ax.axvline(len(objects) - 0.5, color="white", linewidth=3)
    ax.set_title(title, fontsize=9)
    _colorbar(fig, im, ax=ax, fraction=0.04, pad=0.02)
    fig.tight_layout()
    _save(plt, fig, path)


def heatmap_grid(t: Tally, cells: Sequence[Cell], axes: Sequence[Axis], path: Path, title: str) -> bool:
    """Rate pooled over objects: first axis down, second across, a panel per other setting.

    Returns False (and writes nothing) with fewer than two axes or more than 12 panels.
    """
    import numpy as np

    if len(axes) < 2:
        return False
    rest = list(itertools.product(*(a.values for a in axes[2:])))
    if len(rest) > 12:
        return False
    plt = _pyplot()
    by_settings = {tuple(json.dumps(v) for _, v in c.settings): c for c in cells if c.id != "defaults"}
    a, b = axes[0], axes[1]
    per_row = min(len(rest), 3)
    nrows = (len(rest) + per_row - 1) // per_row
    fig, grid = plt.subplots(
        nrows,
        per_row,
        squeeze=False,
        figsize=(1.2 + per_row * (0.9 * len(b.values) + 1.2), 0.9 + nrows * (0.7 * len(a.values) + 1.0)),
        dpi=110,
    )
    im = None
    for k, other in enumerate(rest):
        ax = grid[k // per_row][k % per_row]
        data = np.full((len(a.values), len(b.values)), np.nan)
        for i, va in enumerate(a.values):
            for j, vb in enumerate(b.values):
                cell = by_settings.get(tuple(json.dumps(v) for v in (va, vb, *other)))
                r = t.rates[(cell.id, ALL)] if cell else None
                if r is not None and r.trials:
                    data[i, j] = r.value
                    ink = _ink(r.value or 0.0)
                    mark = " *" if cell is not None and cell.baseline else ""
                    ax.text(
                        j,
                        i,
                        f"{100 * (r.value or 0):.0f}%{mark}\n{r.successes}/{r.trials}",
                        ha="center",
                        va="center",
                        fontsize=7,
                        color=ink,
                    )
        im = ax.imshow(np.ma.masked_invalid(data), cmap=_cmap(plt), vmin=0.0, vmax=1.0)
        ax.set_xticks(range(len(b.values)), [show(v) for v in b.values], fontsize=8)
        ax.set_yticks(range(len(a.values)), [show(v) for v in a.values], fontsize=8)
        ax.set_xlabel(b.key, fontsize=8)
        ax.set_ylabel(a.key, fontsize=8)
        if axes[2:]:
            ax.set_title(
                ", ".join(f"{x.key}={show(v)}" for x, v in zip(axes[2:], other, strict=True)), fontsize=8
            )
    for k in range(len(rest), nrows * per_row):
        grid[k // per_row][k % per_row].axis("off")
    fig.suptitle(title + "  (* = the defaults)", fontsize=9)
    if im is not None:
        _colorbar(fig, im, ax=grid.ravel().tolist(), fraction=0.04, pad=0.03)
    _save(plt, fig, path, bbox_inches="tight")
    return True


def write(
    folder: Path,
    rows: Sequence[dict[str, str]],
    cells: Sequence[Cell],
    axes: Sequence[Axis],
    objects: Sequence[str],
    meta: dict[str, Any],
) -> Tally:
    """Write every report file of the sweep into ``folder`` (module docstring)."""
    t = tally(rows, cells, objects)
    inputs.write_output(folder / "cells.csv", cells_csv(t, cells, axes, objects), "table of cells")
    images = []
    title = f"{meta['tree_name']}: share of trials held through the rub ({meta['n']} seeds per object)"
    heatmap_cells(t, cells, objects, folder / "heatmap.png", title)
    images.append("heatmap.png")
    if heatmap_grid(t, cells, axes, folder / "heatmap-grid.png", f"{meta['tree_name']}, all objects pooled"):
        images.append("heatmap-grid.png")
    inputs.write_output(folder / "report.md", markdown(t, cells, axes, objects, meta, images), "report")
    summary = {
        **meta,
        "finished": t.finished,
        "infrastructure_failures": t.infrastructure,
        "errors": t.errors,
        "cells": {
            c.id: {
                "settings": dict(c.settings),
                "defaults": c.baseline,
                "successes": t.rates[(c.id, ALL)].successes,
                "trials": t.rates[(c.id, ALL)].trials,
            }
            for c in cells
        },
    }
    inputs.write_output(folder / "summary.json", json.dumps(summary, indent=2) + "\n", "summary")
    return t
