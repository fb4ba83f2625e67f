"""Figures with matplotlib (Agg backend: files only, no display needed).

- :func:`load_run` and :func:`run_figure`: one run record over tree time, the tree's phases
  (the root's children while they ran) shaded and named, in panels chosen by the task:

  - singulation (and any tree without card skills): contact area with the ``c_desired`` +-5 %
    band; gripper width against the MPC's target width; finger extensions; finger angles;
    tick compute time against the tick period, with overruns marked;
  - card insertion: which skill ran when; the digits' contact edge against each exploration's
    target; pushes per exploration axis; grip width; tick compute time.

  A panel whose readings the record lacks is left out, and the figure says why: a trial's
  record (``trials --record``) keeps events only, no ``ticks.csv``. Long runs are thinned to
  the minimum and maximum of :data:`MAX_BUCKETS` stretches per line, so that a spike stays and
  a figure of a million ticks draws as fast as one of a thousand. No axis spans less than its
  unit's minimum (:data:`MIN_HALF_SPAN`): a constant reading is a flat line, not noise.
- :func:`success_bars` and :func:`confusion_figure`: the trials report's successes per object,
  with Wilson 95 % intervals, beside the paper's figures, and a confusion matrix; they take
  plain data (no trials types).
"""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .engine.records import RunRecord, finite_number, read_record
from .errors import InputError

PHASE_COLOURS = ("#dfe8f6", "#f6efdc", "#e3f1e3", "#f4e1e7", "#ebe3f4", "#e1f0f2", "#f2ebe1")
BAND_REL = 0.05
MAX_BUCKETS = 2000  # a line keeps the min and max of this many stretches: at most 4000 points
MAX_PHASE_LABELS = 40
MAX_TIMELINE_ROWS = 40
#: the least half-span of an axis, by unit: noise around a constant is not drawn as a signal
MIN_HALF_SPAN = {"mm": 0.5, "deg": 1.0, "px": 50.0, "edge_px": 10.0}
CARD_SKILLS = frozenset({"scoop", "detect_card_side", "flip", "explore_push", "rotate_card", "insert_card"})
EXPLORE_SKILL = "explore_push"
EDGE_KEY = "card.edge_px"
RESULTS = (  # how a node's run ended -> (colour, legend label)
    ("SUCCESS", "#5aa469", "succeeded"),
    ("FAILURE", "#d23b3b", "failed"),
    ("INVALID", "#9e9e9e", "halted"),
    ("RUNNING", "#1f6fd1", "still running at the end"),
)


def _pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend (files only: never a window, also without a
    display), imported when a figure is drawn: reading a record needs none of it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@dataclass
class Phase:
    """A node while it ran, [start_s, end_s], and how that ended (``RESULTS``)."""

    name: str
    start_s: float
    end_s: float
    path: str = ""
    result: str = "SUCCESS"


@dataclass
class Exploration:
    """One run of an ``explore_push`` node: its axis and target, and the times of its pushes."""

    axis: str
    target_px: float | None
    tolerance_px: float | None
    start_s: float
    end_s: float
    push_t: list[float]


@dataclass
class RunSeries:
    """A run record as arrays over tree time (NaN where a value is unknown).

    With ``ticks.csv`` the arrays have one entry per tick; without it (events only) one per
    tick that recorded events, and the readings of ``ticks.csv`` are NaN.
    """

    tree: str
    title: str
    task: str  # singulation | card
    outcome: str | None
    rate_hz: float | None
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
    overruns: int
    phases: list[Phase]
    skills: list[Phase] = field(default_factory=list)
    explorations: list[Exploration] = field(default_factory=list)
    edge_t: np.ndarray = field(default_factory=lambda: np.empty(0))
    edge_px: np.ndarray = field(default_factory=lambda: np.empty(0))
    notes: list[str] = field(default_factory=list)
    folder: Path = field(default_factory=Path)

    @property
    def end_s(self) -> float:
        ends = [float(np.nanmax(self.t))] if np.isfinite(self.t).any() else []
        ends += [p.end_s for p in self.phases + self.skills]
        return max(ends, default=0.0)


def load_run(run_dir: Path) -> RunSeries:
    """Read a run record (``events.jsonl``, ``tree.yaml``, ``ticks.csv``, ``summary.json``,
    ``config.yaml``); damaged or missing files are skipped with a note in ``notes`` (one line
    each). Raises :class:`InputError` when ``run_dir`` is no run record or a file is above its
    cap."""
    from .monitor.recording import read_tick_table
    from .monitor.replay import record_nodes

    run_dir = Path(run_dir)
    record = read_record(run_dir)
    table = read_tick_table(run_dir)
    notes = list(record.notes)
    if table is not None and (note := table.note()):
        notes.append(note)
    nodes = record_nodes(record)
    ev_ticks, ev_rows = _fold(record.events, nodes)
    columns = _columns(table, ev_ticks, ev_rows)
    task = _task(record, nodes)
    if table is None or not (len(table) or table.problem):  # a broken table has its own note
        notes.append(_no_ticks_note(record, table is None))
    times = columns["t"][np.isfinite(columns["t"])]
    t_end = max([times.max(initial=0.0), *(float(e["t"]) for e in record.events)])
    overrun_t, overruns = _overruns(columns["t"], columns.pop("overruns"))
    skills = _skill_spans(record, nodes, t_end)
    edge = [(float(e["t"]), float(e["value"])) for e in record.events
            if e["kind"] == "bb" and e.get("key") == EDGE_KEY and finite_number(e.get("value"))]
    return RunSeries(
        tree=record.tree_name,
        title=_title(record, task),
        task=task,
        outcome=record.summary.get("outcome"),
        rate_hz=record.rate_hz,
        **columns,
        overrun_t=overrun_t,
        overruns=overruns,
        phases=[p for p in _phases(record, nodes, t_end) if p.end_s > p.start_s],
        skills=skills,
        explorations=_explorations(record, nodes, skills),
        edge_t=np.array([t for t, _ in edge], dtype=float),
        edge_px=np.array([v for _, v in edge], dtype=float),
        notes=notes,
        folder=run_dir,
    )


def _fold(events: list[dict[str, Any]], nodes: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    """The monitor's plot rows (:data:`SERIES_COLUMNS`) after each tick that recorded events:
    between two such ticks nothing the events tell changes."""
    from .monitor.adapter import Robot, TickSnapshot
    from .monitor.state import SERIES_COLUMNS, RunState

    by_tick: dict[int, list[dict[str, Any]]] = {}
    for e in events:
        by_tick.setdefault(e["tick"], []).append(e)
    state = RunState(nodes)
    ticks = sorted(by_tick)
    for tick in ticks:
        evs = by_tick[tick]
        state.apply(TickSnapshot(tick, float(evs[0]["t"]), None, 0, None, None, None, evs, Robot()))  # type: ignore[arg-type]
    rows = np.array(state.series, dtype=float).reshape(-1, len(SERIES_COLUMNS))
    return np.array(ticks, dtype=float), rows


def _columns(table: Any, ev_ticks: np.ndarray, ev_rows: np.ndarray) -> dict[str, np.ndarray]:
    """Every series on one time base: the ticks of ``ticks.csv`` when it has rows (the events'
    series carried forward from their last tick), else the ticks that recorded events."""
    from .monitor.recording import TICK_COLUMNS
    from .monitor.state import SERIES_COLUMNS

    events = {name: ev_rows[:, i] for i, name in enumerate(SERIES_COLUMNS)}
    from_events = ("area_px", "c_desired_px", "target_width_mm")
    readings = [c for c in TICK_COLUMNS if c not in ("tick", "t")]
    if table is None or not len(table):
        n = len(ev_ticks)
        out = {"t": events["t"], **{name: events[name] for name in from_events}}
        return out | {name: np.full(n, np.nan) for name in readings}
    tick = table.columns["tick"]
    n = len(tick)
    order = np.argsort(tick, kind="stable")  # a shuffled table still draws left to right
    tick = tick[order]
    at = np.searchsorted(ev_ticks, tick, side="right") - 1
    known = at >= 0
    out = {"t": table.columns["t"][order]}
    for name in from_events:
        column = np.full(n, np.nan)
        column[known] = events[name][at[known]]
        out[name] = column
    for name in readings:
        out[name] = table.columns[name][order] if name in table.columns else np.full(n, np.nan)
    return out


def _overruns(t: np.ndarray, overruns: np.ndarray) -> tuple[np.ndarray, int]:
    """When the overrun count went up, and its last value."""
    count = np.where(np.isfinite(overruns), overruns, 0.0)
    if not len(count):
        return np.empty(0), 0
    peak = np.maximum.accumulate(count)
    rose = np.flatnonzero(np.diff(peak, prepend=0.0) > 0)
    return t[rose], int(min(peak[-1], 1e12))


def _task(record: RunRecord, nodes: list[Any]) -> str:
    if nodes:
        return "card" if any(n.skill in CARD_SKILLS for n in nodes) else "singulation"
    card = any(e["kind"] == "card" or str(e.get("key", "")).startswith("card.") for e in record.events)
    return "card" if card else "singulation"


def _title(record: RunRecord, task: str) -> str:
    thing = "card" if task == "card" else record.object_name
    parts = [record.tree_name, *([thing] if thing else []),
             *([f"seed {record.seed}"] if record.seed is not None else [])]
    outcome = record.summary.get("outcome")
    if outcome is None:
        parts.append("outcome unknown (no summary)")
    else:
        reason = record.summary.get("reason")
        parts.append(f"{outcome}: {reason[:90]}" if reason and outcome != "success" else outcome)
    return " · ".join(parts)


def _no_ticks_note(record: RunRecord, missing: bool) -> str:
    """What a record without tick readings lacks, and how to record them."""
    where = record.folder / "ticks.csv"
    run = ["python main.py", "--tree", str(record.summary.get("file") or record.tree_name)]
    if record.object_name:
        run += ["--object", record.object_name]
    if record.seed is not None:
        run += ["--seed", str(record.seed)]
    why = "missing (a trial's record keeps its events only)" if missing else "holds no rows"
    return (f"{where}: warning: {why}: no gripper width, finger or tick time panels; to draw them, "
            f"run it again with a full record: {' '.join(run)} --record DIR")


def _name(path: str) -> str:
    return path.split("/", 1)[1] if "/" in path else path


def node_spans(events: Sequence[Mapping[str, Any]], paths: set[str] | None, end_s: float) -> list[Phase]:
    """The runs of the nodes ``paths`` (None: every node): from RUNNING to their next status
    (SUCCESS, FAILURE, INVALID: halted), or the record's end; a node that finished within one
    tick (INVALID to SUCCESS) is a span of no length."""
    started: dict[str, float] = {}
    out: list[Phase] = []
    for e in events:
        node = e.get("node")
        if e.get("kind") != "status" or (paths is not None and node not in paths):
            continue
        t, new = float(e["t"]), e["new"]
        if new == "RUNNING":
            started.setdefault(node, t)
        elif node in started:
            out.append(Phase(_name(node), started.pop(node), t, node, new))
        elif new in ("SUCCESS", "FAILURE"):
            out.append(Phase(_name(node), t, t, node, new))
    out += [Phase(_name(n), s, max(s, end_s), n, "RUNNING") for n, s in started.items()]
    return sorted(out, key=lambda p: p.start_s)


def _status_paths(record: RunRecord) -> list[str]:
    return list(dict.fromkeys(e["node"] for e in record.events if e["kind"] == "status"))


def _phases(record: RunRecord, nodes: list[Any], end_s: float) -> list[Phase]:
    """The root's children as they ran (without tree.yaml: the events' paths one level down)."""
    if nodes:
        children = {n.path for n in nodes if n.depth == 1}
    else:
        paths = _status_paths(record)
        root = paths[0].split("/", 1)[0] if paths else ""
        children = {p for p in paths if p.count("/") == 1 and p.startswith(root + "/")}
    return node_spans(record.events, children, end_s)


def _skill_spans(record: RunRecord, nodes: list[Any], end_s: float) -> list[Phase]:
    """The runs of every skill node (without tree.yaml: of every leaf the events name)."""
    if nodes:
        leaves = {n.path for n in nodes if n.skill}
    else:
        paths = _status_paths(record)
        parents = {p.rsplit("/", 1)[0] for p in paths if "/" in p}
        leaves = {p for p in paths if p not in parents}
    return node_spans(record.events, leaves, end_s)


def _explorations(record: RunRecord, nodes: list[Any], skills: list[Phase]) -> list[Exploration]:
    """Each run of an ``explore_push`` node with its pushes: the arm moves it commanded."""
    explore = {n.path: n.params for n in nodes if n.skill == EXPLORE_SKILL}
    if not explore:
        return []
    moves = [float(e["t"]) for e in record.events
             if e["kind"] == "command" and e.get("device") == "arm" and e.get("op") == "move_linear"]
    default_tolerance = _explore_default("tolerance_px")
    out = []
    for span in skills:
        params = explore.get(span.path)
        if params is None:
            continue
        target, tolerance = params.get("target_px"), params.get("tolerance_px", default_tolerance)
        # a push is commanded after the start tick's grasp and before the tick that ends the node
        still = span.result == "RUNNING"
        pushes = [t for t in moves if span.start_s < t < span.end_s or (still and t == span.end_s)]
        out.append(Exploration(str(params.get("axis", "?")), float(target) if finite_number(target) else None,
                               float(tolerance) if finite_number(tolerance) else None,
                               span.start_s, span.end_s, pushes))
    return out


def _explore_default(name: str) -> Any:
    from .engine.registry import builtin_registry

    manifest = next((m for m in builtin_registry().manifests() if m.name == EXPLORE_SKILL), None)
    param = manifest.params.get(name) if manifest is not None else None
    return getattr(param, "default", None)


# -- drawing -------------------------------------------------------------------------------------
def thin(x: np.ndarray, y: np.ndarray, buckets: int = MAX_BUCKETS) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` cut into ``buckets`` stretches, each kept as its minimum and maximum in time
    order (a gap stays a gap, a spike stays a spike); short series come back whole."""
    n = len(y)
    if n <= 2 * buckets:
        return x, y
    k = -(-n // buckets)
    padded = np.full(buckets * k, np.nan)
    padded[:n] = y
    block = padded.reshape(buckets, k)
    finite = np.isfinite(block)
    low = np.where(finite, block, np.inf).argmin(axis=1)
    high = np.where(finite, block, -np.inf).argmax(axis=1)
    start = np.arange(buckets) * k
    idx = np.sort(np.stack([start + low, start + high], axis=1), axis=1).ravel()
    idx = idx[idx < n]
    return x[idx], y[idx]


def _line(ax: Any, x: np.ndarray, y: np.ndarray, **style: Any) -> bool:
    """Plot ``y`` over ``x`` thinned, only if it has a finite point; True if drawn."""
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return False
    ax.plot(*thin(x, y), **style)
    return True


def _has(*arrays: np.ndarray) -> bool:
    return any(np.isfinite(a).any() for a in arrays)


def _min_span(ax: Any, half: float) -> None:
    """Widen the y axis to at least +-``half`` around its middle."""
    low, high = ax.get_ylim()
    if high - low < 2 * half:
        mid = 0.5 * (low + high)
        ax.set_ylim(mid - half, mid + half)


def _legend(ax: Any, **kw: Any) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, fontsize=8, **kw)


def _shade(ax: Any, phase_list: Sequence[Phase], *, label: bool, total_s: float) -> None:
    """The phases as background bands (one collection), named on the top panel if they span
    more than 2 % of the ``total_s`` drawn."""
    if not phase_list:
        return
    spans = [(p.start_s, p.end_s - p.start_s) for p in phase_list]
    colours = [PHASE_COLOURS[i % len(PHASE_COLOURS)] for i in range(len(spans))]
    ax.broken_barh(spans, (0, 1), transform=ax.get_xaxis_transform(), facecolors=colours, zorder=0, lw=0)
    if not label:
        return
    named = sorted(phase_list, key=lambda p: p.start_s - p.end_s)[:MAX_PHASE_LABELS]
    for p in named:
        if p.end_s - p.start_s > 0.02 * total_s:  # too short to name: a tick or two
            ax.text((p.start_s + p.end_s) / 2, 1.02, p.name, transform=ax.get_xaxis_transform(), ha="center",
                    va="bottom", fontsize=7.5, rotation=30 if len(phase_list) > 6 else 0, clip_on=False)


def _area(ax: Any, s: RunSeries) -> None:
    c = s.c_desired_px
    held = np.isfinite(c)
    if held.any():
        tt, cc = thin(s.t, c)
        ax.fill_between(tt, cc * (1 - BAND_REL), cc * (1 + BAND_REL), where=np.isfinite(cc), color="#2e9d48",
                        alpha=0.25, lw=0, label="c_desired ±5 %")
        ax.plot(tt, cc, color="#2e9d48", lw=1, ls="--", drawstyle="steps-post", label="c_desired")
    _line(ax, s.t, s.area_px, color="#1f6fd1", lw=1.2, drawstyle="steps-post", label="contact area")
    ax.set_ylabel("contact area (px)")
    _min_span(ax, MIN_HALF_SPAN["px"])
    _legend(ax, loc="upper left", ncol=3)


def _width(ax: Any, s: RunSeries) -> None:
    _line(ax, s.t, s.width_mm, color="#1f6fd1", lw=1.2, label="gripper width")
    _line(ax, s.t, s.target_width_mm, color="#d2691e", lw=1.6, ls=(0, (3, 2)), drawstyle="steps-post",
          label="MPC target width")
    ax.set_ylabel("width (mm)")
    _min_span(ax, MIN_HALF_SPAN["mm"])
    _legend(ax, loc="upper right")


def _extension(ax: Any, s: RunSeries) -> None:
    _line(ax, s.t, s.left_mm, color="#1f6fd1", lw=1.2, label="left extension")
    _line(ax, s.t, s.right_mm, color="#7aa9e8", lw=1.2, ls="-.", label="right extension")
    ax.set_ylabel("extension (mm)")
    _min_span(ax, MIN_HALF_SPAN["mm"])
    _legend(ax, loc="upper left", ncol=2)


def _angle(ax: Any, s: RunSeries) -> None:
    _line(ax, s.t, s.left_deg, color="#c0392b", lw=1.2, label="left angle")
    _line(ax, s.t, s.right_deg, color="#e69a8f", lw=1.2, ls=":", label="right angle")
    ax.set_ylabel("angle (deg)")
    _min_span(ax, MIN_HALF_SPAN["deg"])
    _legend(ax, loc="upper left", ncol=2)


def _grip(ax: Any, s: RunSeries) -> None:
    _line(ax, s.t, s.width_mm, color="#1f6fd1", lw=1.2, label="grip width")
    ax.set_ylabel("grip width (mm)")
    _min_span(ax, MIN_HALF_SPAN["mm"])
    _legend(ax, loc="upper right")


def _compute(ax: Any, s: RunSeries) -> None:
    _line(ax, s.t, s.compute_ms, color="#444444", lw=0.8, label="tick compute time")
    if s.rate_hz:
        period = 1e3 / s.rate_hz
        ax.axhline(period, color="#d23b3b", lw=1, ls="--", label=f"tick period ({period:.1f} ms)")
        if len(s.overrun_t):
            pick = np.linspace(0, len(s.overrun_t) - 1, min(len(s.overrun_t), 500)).astype(int)
            ax.plot(s.overrun_t[pick], np.full(len(pick), period), "v", color="#d23b3b",
                    label=f"overruns ({s.overruns})")
    finite = s.compute_ms[np.isfinite(s.compute_ms)]
    if len(finite) and finite.min() > 0:
        ax.set_yscale("log")
    ax.set_ylabel("compute (ms)")
    _legend(ax, loc="upper right")


def _timeline(ax: Any, s: RunSeries) -> None:
    """One row per skill node that ran, a bar for each of its runs, coloured by how it ended."""
    rows = list(dict.fromkeys(p.path for p in s.skills))[:MAX_TIMELINE_ROWS]
    names = [p.rsplit("/", 1)[-1] for p in rows]
    labels = [_name(p) if names.count(n) > 1 else n for p, n in zip(rows, names, strict=True)]
    least = 0.004 * max(s.end_s, 1e-9)  # a skill done within a tick still shows
    bars: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for p in s.skills:
        bars.setdefault((p.result, p.path), []).append((p.start_s, max(p.end_s - p.start_s, least)))
    for result, colour, text in RESULTS:
        for row, path in enumerate(rows):
            if (result, path) in bars:
                ax.broken_barh(bars[result, path], (row - 0.35, 0.7), facecolors=colour, lw=0, label=text)
                text = "_" + text  # one legend entry per result
    ax.set_yticks(range(len(rows)), labels, fontsize=7.5)
    ax.set_ylim(len(rows) - 0.5, -0.5)
    ax.set_ylabel("skill")
    ax.grid(False, axis="y")
    _legend(ax, loc="upper right", ncol=4)


def _edge(ax: Any, s: RunSeries) -> None:
    """The contact edge of the digits at each reading, and each exploration's target."""
    axes = [(e.axis, e.start_s, e.end_s) for e in s.explorations]
    which = ["?"] * len(s.edge_t)
    for i, t in enumerate(s.edge_t):
        which[i] = next((a for a, start, end in axes if start <= t <= end), "?")
    colours = {"x": "#1f6fd1", "y": "#8e44ad", "?": "#444444"}
    for axis in dict.fromkeys(which):
        pick = np.array([w == axis for w in which])
        text = "contact edge" + ("" if axis == "?" else f" ({axis})")
        ax.plot(s.edge_t[pick], s.edge_px[pick], "o-", ms=4, lw=0.8, color=colours.get(axis, "#444444"),
                label=text)
    named: set[str] = set()
    for e in s.explorations:
        if e.target_px is None:
            continue
        colour = colours.get(e.axis, "#444444")
        first = e.axis not in named
        named.add(e.axis)
        if e.tolerance_px:
            ax.fill_between([e.start_s, e.end_s], e.target_px - e.tolerance_px, e.target_px + e.tolerance_px,
                            color=colour, alpha=0.12, lw=0,
                            label=f"target {e.axis} ±{e.tolerance_px:g} px" if first else "_")
        ax.plot([e.start_s, e.end_s], [e.target_px] * 2, color=colour, lw=1.4, ls="--",
                label=f"target {e.axis} ({e.target_px:g} px)" if first else "_")
    ax.set_ylabel("edge (image px)")
    _min_span(ax, MIN_HALF_SPAN["edge_px"])
    _legend(ax, loc="upper right", ncol=2)


def _pushes(ax: Any, s: RunSeries) -> None:
    """Pushes so far along each axis, a marker at each."""
    colours = {"x": "#1f6fd1", "y": "#8e44ad"}
    by_axis: dict[str, list[Exploration]] = {}
    for e in s.explorations:
        by_axis.setdefault(e.axis, []).append(e)
    top = 0
    for axis, runs in by_axis.items():
        times = sorted(t for e in runs for t in e.push_t)
        x = [runs[0].start_s, *times, max(e.end_s for e in runs)]
        y = [0, *range(1, len(times) + 1), len(times)]
        colour = colours.get(axis, "#444444")
        ax.plot(x, y, drawstyle="steps-post", color=colour, lw=1.4, label=f"{axis}: {len(times)} push(es)")
        if times:
            ax.plot(times, range(1, len(times) + 1), "o", color=colour, ms=4)
        top = max(top, len(times))
    ax.set_ylim(-0.3, top + 0.7)
    from matplotlib.ticker import MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("pushes")
    _legend(ax, loc="upper left")


@dataclass(frozen=True)
class Panel:
    draw: Callable[[Any, RunSeries], None]
    has: Callable[[RunSeries], bool]
    height: float = 1.0


SINGULATION_PANELS = (
    Panel(_area, lambda s: _has(s.area_px, s.c_desired_px)),
    Panel(_width, lambda s: _has(s.width_mm, s.target_width_mm)),
    Panel(_extension, lambda s: _has(s.left_mm, s.right_mm), 0.8),
    Panel(_angle, lambda s: _has(s.left_deg, s.right_deg), 0.7),
    Panel(_compute, lambda s: _has(s.compute_ms)),
)
CARD_PANELS = (
    Panel(_timeline, lambda s: bool(s.skills), 1.6),
    Panel(_edge, lambda s: len(s.edge_t) > 0),
    Panel(_pushes, lambda s: bool(s.explorations), 0.7),
    Panel(_grip, lambda s: _has(s.width_mm)),
    Panel(_compute, lambda s: _has(s.compute_ms)),
)


def panels_of(series: RunSeries) -> list[Panel]:
    """The panels of the series' task that have something to draw."""
    return [p for p in (CARD_PANELS if series.task == "card" else SINGULATION_PANELS) if p.has(series)]


def run_figure(series: RunSeries) -> Any:
    """The figure of one run (a matplotlib Figure): the panels of its task that have data."""
    s = series
    panels = panels_of(s)
    if not panels:
        raise ValueError("nothing to draw")
    heights = [p.height for p in panels]
    fig, axes = _pyplot().subplots(len(panels), 1, figsize=(11, 1.4 + 2.3 * sum(heights)), sharex=True,
                             constrained_layout=True, gridspec_kw={"height_ratios": heights}, squeeze=False)
    fig.suptitle(s.title, fontsize=12)
    for i, (panel, ax) in enumerate(zip(panels, axes[:, 0], strict=True)):
        _shade(ax, s.phases, label=i == 0, total_s=s.end_s)
        ax.grid(True, color="#cccccc", lw=0.5, alpha=0.7)
        panel.draw(ax, s)
    ax = axes[-1, 0]
    ax.set_xlabel("tree time (s)")
    start = float(np.nanmin(s.t)) if np.isfinite(s.t).any() else 0.0
    if s.end_s > start:
        ax.set_xlim(min(start, 0.0), s.end_s)
    return fig


def write_run_plots(run_dir: Path, out_dir: Path, formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """Write ``run.<fmt>`` of ``run_dir`` into ``out_dir``; returns the files written."""
    return save_run_figure(load_run(run_dir), out_dir, formats)


def save_run_figure(series: RunSeries, out_dir: Path, formats: Sequence[str]) -> list[Path]:
    """``run.<fmt>`` of ``series`` into ``out_dir``; an :class:`InputError` naming the record
    when it has nothing to draw."""
    if not panels_of(series):
        raise InputError.at(str(series.folder), "nothing to plot: the record holds no events with readings "
                                                "and no ticks.csv rows")
    return _save(run_figure(series), out_dir, "run", formats)


def _save(fig: Any, out_dir: Path, stem: str, formats: Sequence[str]) -> list[Path]:
    """Each format of ``fig`` into ``out_dir``, every file replaced whole or not at all."""
    from .inputs import make_folder, write_output

    make_folder(out_dir, "figure folder")
    written = []
    try:
        for fmt in formats:
            buf = io.BytesIO()
            fig.savefig(buf, format=fmt, dpi=110)
            written.append(write_output(out_dir / f"{stem}.{fmt}", buf.getvalue(), "figure"))
    finally:
        _pyplot().close(fig)
    return written


# -- trials ------------------------------------------------------------------------------------
def wilson_interval(successes: int, trials: int) -> tuple[float, float]:
    """The Wilson score 95 % interval of a success rate (fractions from 0 to 1)."""
    from scipy.stats import binomtest

    ci = binomtest(successes, trials).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


def success_bars(
    per_object: Mapping[str, Mapping[str, tuple[int, int]]],
    paper: Mapping[str, tuple[int, int]] | None = None,
    *,
    paper_label: str = "paper (Table I)",
    title: str = "Successes per object",
) -> Any:
    """Bars of success rate per object, one per tree, with the paper's figures beside, each with
    its Wilson 95 % interval and its count (successes/trials) above.

    Args:
        per_object: object -> tree -> (successes, trials), in the order to draw.
        paper: object -> (successes, trials) of the paper (objects missing: no bar).
        paper_label: the paper's bars in the legend: "paper (Table I)", "paper (V-B)".
    """
    objects = list(per_object)
    trees = list(dict.fromkeys(t for v in per_object.values() for t in v))
    cells: dict[str, list[tuple[int, int] | None]] = {
        tree: [per_object[o].get(tree) for o in objects] for tree in trees
    }
    cells[paper_label] = [(paper or {}).get(o) for o in objects]
    groups = [g for g, row in cells.items() if any(c is not None and c[1] > 0 for c in row)]
    width = 0.8 / max(1, len(groups))
    x = np.arange(len(objects))
    fig, ax = _pyplot().subplots(figsize=(max(6.5, 0.45 * len(objects) * max(1, len(groups)) + 4), 4.6),
                           constrained_layout=True)
    colours = ["#1f6fd1", "#d2691e", "#2e9d48", "#8e44ad", "#7f8c8d"]
    interval_label = "Wilson 95 % interval"
    for gi, group in enumerate(groups):
        rates, low, high, labels = [], [], [], []
        for cell in cells[group]:
            if cell is None or cell[1] <= 0:
                rates.append(np.nan)
                low.append(np.nan)
                high.append(np.nan)
                labels.append("")
                continue
            lo, hi = wilson_interval(*cell)
            rates.append(100.0 * cell[0] / cell[1])
            low.append(100.0 * lo)
            high.append(100.0 * hi)
            labels.append(f"{cell[0]}/{cell[1]}")
        rate, lo_pct, hi_pct = np.array(rates), np.array(low), np.array(high)
        colour = "#b0b0b0" if group == paper_label else colours[gi % len(colours)]
        at = x + (gi - (len(groups) - 1) / 2) * width
        ax.bar(at, rate, width, label=group, color=colour)
        ok = np.isfinite(rate)
        ax.errorbar(at[ok], rate[ok], yerr=[rate[ok] - lo_pct[ok], hi_pct[ok] - rate[ok]], fmt="none",
                    ecolor="#333333", elinewidth=0.9, capsize=2.5, label=interval_label)
        interval_label = "_" + interval_label  # one legend entry for the intervals
        for xi, top, text in zip(at, hi_pct, labels, strict=True):
            if text:
                ax.text(xi, top + 1.5, text, ha="center", va="bottom", fontsize=6.5, rotation=90)
    many = len(objects) > 1
    ax.set_xticks(x, objects, rotation=30 if many else 0, ha="right" if many else "center")
    ax.set_xlim(-0.6, len(objects) - 0.4)
    ax.set_ylim(0, 122)
    ax.set_yticks(range(0, 101, 20))
    ax.set_ylabel("success (%)")
    ax.set_title(title, fontsize=10)
    handles, labels_ = ax.get_legend_handles_labels()
    order = sorted(range(len(labels_)), key=lambda i: labels_[i] == interval_label.lstrip("_"))
    if handles:  # outside, right: the bars and their counts reach the top
        ax.legend([handles[i] for i in order], [labels_[i] for i in order], fontsize=8, loc="upper left",
                  bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    ax.grid(True, axis="y", color="#cccccc", lw=0.5)
    return fig


def confusion_figure(rows: Sequence[str], cols: Sequence[str], counts: Any, *, title: str = "") -> Any:
    """A confusion matrix: true objects down, predicted labels across, counts in the cells."""
    m = np.asarray(counts, dtype=float)
    size = (0.55 * len(cols) + 3, 0.5 * len(rows) + 2.2)
    fig, ax = _pyplot().subplots(figsize=size, constrained_layout=True)
    totals = m.sum(axis=1, keepdims=True)
    share = np.divide(m, totals, out=np.zeros_like(m), where=totals > 0)
    ax.imshow(share, cmap="viridis", vmin=0, vmax=1, aspect="auto")  # colour-blind safe, as every map here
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
                    color="black" if share[i, j] > 0.6 else "white",  # viridis: light at the top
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
    *,
    paper_label: str = "paper (Table I)",
    title: str = "Successes per object",
) -> list[Path]:
    """``successes.<fmt>`` and ``confusion-<tree>.<fmt>`` of a trials series into ``run_dir``.

    ``confusions``: tree -> (rows, cols, counts) of its confusion matrix.
    """
    bars = success_bars(per_object, paper, paper_label=paper_label, title=title)
    written = _save(bars, run_dir, "successes", formats)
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
    "save_run_figure",
    "success_bars",
    "thin",
    "wilson_interval",
    "write_run_plots",
    "write_trials_figures",
]
