"""The Table I report of a series of trials, written into its run directory.

Files:

- ``table.md`` / ``table.csv``: successes/trials and % per object and tree (trees side by side
  when compared), with the paper's summary rows: the sphere-like objects (seeds, soft ball,
  PLA balls, golf ball), the non-spherical ones (nuts, strawberry) and all;
- ``successes.png`` / ``.svg``: success rate per object and tree with its Wilson 95 % interval,
  beside the paper's figure (Table I; for the card, V-B's 10/10);
- ``confusion-<tree>.csv`` / ``.png``: true object vs label of the trials that held the object;
- ``failures.md`` / ``failures.csv``: every trial that did not hold the object, with the
  failing node and its reason;
- ``trials.jsonl``: one line per trial (:class:`TrialResult`), in plan order;
- ``report.md``: all of the above for a person; ``summary.json``: the counts and the settings.

For the card insertion (``meta["task"] == "card"``) the one object is ``card``, success is the
card inserted into the reader, and instead of the confusion matrices the report shows the tree
time per phase, the pushes per exploration axis and the side the card showed first
(``card.md``), next to the paper's 10/10.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import inputs
from . import confusion as cm
from .plan import GROUPS, TABLE_I, TABLE_I_NOTE, TABLE_I_TRIALS, shape_group
from .trial import TrialResult

#: Other published figures, by object: the card insertion's 10 consecutive successes (V-B).
PAPER_OTHER: dict[str, tuple[int, int]] = {"card": (10, 10)}
PAPER_OTHER_NOTE = "paper (V-B): the card insertion succeeded in 10 of 10 consecutive trials."
PAPER_LABEL, PAPER_LABEL_OTHER = "paper (Table I)", "paper (V-B)"


@dataclass(frozen=True)
class Count:
    successes: int
    trials: int

    @property
    def percent(self) -> float | None:
        return 100.0 * self.successes / self.trials if self.trials else None

    def cell(self) -> str:
        pct = self.percent
        return "-" if pct is None else f"{self.successes}/{self.trials} ({pct:.1f}%)"


def count(results: Sequence[TrialResult], tree: str, objects: Sequence[str]) -> Count:
    """Held trials / finished trials of ``tree`` over ``objects``."""
    mine = [r for r in results if r.counted and r.tree == tree and r.object in objects]
    return Count(sum(r.held for r in mine), len(mine))


def table_rows(
    results: Sequence[TrialResult], trees: Sequence[str], objects: Sequence[str]
) -> list[tuple[str, str, str, dict[str, Count]]]:
    """(scope, name, class, {tree: count}) for each object, each shape group present, and all."""
    rows = [
        ("object", o, TABLE_I.get(o, ("",))[0], {t: count(results, t, [o]) for t in trees}) for o in objects
    ]
    for group in (*GROUPS, "other"):
        members = [o for o in objects if shape_group(o) == group]
        if members and len(members) < len(objects):
            counts = {t: count(results, t, members) for t in trees}
            rows.append(("group", group, _objects(len(members)), counts))
    rows.append(("all", "all", _objects(len(objects)), {t: count(results, t, objects) for t in trees}))
    return rows


def _objects(n: int) -> str:
    return f"{n} object{'s' if n != 1 else ''}"


def paper_count(scope: str, name: str, objects: Sequence[str]) -> Count | None:
    """The paper's Table I figure for a row, when every object it covers is in Table I."""
    if scope == "object":
        members = [name]
    elif scope == "group":
        members = [o for o in objects if shape_group(o) == name]
    else:
        members = list(objects)
    if members and all(o in PAPER_OTHER for o in members):
        return Count(sum(PAPER_OTHER[o][0] for o in members), sum(PAPER_OTHER[o][1] for o in members))
    if not members or any(o not in TABLE_I for o in members):
        return None
    return Count(sum(TABLE_I[o][1] for o in members), TABLE_I_TRIALS * len(members))


def fisher_p(a: Count, b: Count) -> float | None:
    """Two-sided Fisher exact p-value that two success rates differ (None without trials)."""
    if not a.trials or not b.trials:
        return None
    from scipy.stats import fisher_exact

    table = [[a.successes, a.trials - a.successes], [b.successes, b.trials - b.successes]]
    return float(fisher_exact(table).pvalue)


def table_markdown(results: Sequence[TrialResult], trees: Sequence[str], objects: Sequence[str]) -> str:
    rows = table_rows(results, trees, objects)
    other = bool(objects) and all(o in PAPER_OTHER for o in objects)
    with_paper = other or any(o in TABLE_I for o in objects)
    compare = len(trees) == 2
    head = ["object", "class", "shape", *trees]
    if compare:
        head += [f"Δ {trees[0]} - {trees[1]}", "p (Fisher)"]
    if with_paper:
        head.append(PAPER_LABEL_OTHER if other else PAPER_LABEL)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for scope, name, klass, counts in rows:
        shown = name if scope == "object" else f"**{name}**"
        shape = shape_group(name) if scope == "object" else ""
        cells = [shown, klass, shape, *(counts[t].cell() for t in trees)]
        if compare:
            a, b = counts[trees[0]], counts[trees[1]]
            diff = "-" if a.percent is None or b.percent is None else f"{a.percent - b.percent:+.1f} pp"
            p = fisher_p(a, b)
            cells += [diff, "-" if p is None else f"{p:.3g}"]
        if with_paper:
            paper = paper_count(scope, name, objects)
            cells.append(paper.cell() if paper else "-")
        lines.append("| " + " | ".join(cells) + " |")
    if with_paper:
        lines += ["", f"_{PAPER_OTHER_NOTE if other else TABLE_I_NOTE}_"]
    return "\n".join(lines) + "\n"


def _stats(values: Sequence[float]) -> str:
    if not values:
        return "-"
    ordered = sorted(values)
    median = ordered[len(ordered) // 2] if len(ordered) % 2 else 0.5 * (
        ordered[len(ordered) // 2 - 1] + ordered[len(ordered) // 2])
    return f"{median:.1f} ({ordered[0]:.1f}-{ordered[-1]:.1f})"


#: The card insertion's failures by phase, from the failing skill and its words (first match).
CARD_FAILURE_PHASES: tuple[tuple[str, str, str], ...] = (
    ("calibrate_gel", "", "calibration failed"),
    ("scoop", "did not turn up", "scoop did not turn"),
    ("scoop", "", "scoop missed the card"),
    ("flip", "", "flip failed"),
    ("detect_card_side", "", "card dropped"),
    ("explore_push", "lost the card", "card dropped"),
    ("explore_push", "no digits", "no digits at the sensor"),
    ("explore_push", "", "exploration did not converge"),
    ("rotate_card", "", "card dropped"),
    ("insert_card", "no card in hand", "card dropped"),
    ("insert_card", "jammed", "jam"),
    ("insert_card", "back of the card", "wrong face to the reader"),
)


def card_failure_phase(result: TrialResult) -> str:
    """Which phase of the card insertion a failed trial failed in (``other`` when no rule names
    its skill: a device fault, a time limit, a node that is not a card skill)."""
    cause = result.cause or result.reason or ""
    for skill, words, phase in CARD_FAILURE_PHASES:
        if result.skill == skill and words in cause:
            return phase
    return f"other ({result.skill or result.outcome})"


def card_failure_counts(results: Sequence[TrialResult], tree: str) -> dict[str, int]:
    """Failed trials of ``tree`` per phase (:func:`card_failure_phase`), most first."""
    counts: dict[str, int] = {}
    for r in results:
        if r.counted and r.tree == tree and not r.held:
            phase = card_failure_phase(r)
            counts[phase] = counts.get(phase, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def card_markdown(results: Sequence[TrialResult], trees: Sequence[str]) -> str:
    """Per tree: tree time per phase, pushes per exploration axis, and success by the side the
    card showed first (median (min-max) over the finished trials)."""
    lines: list[str] = []
    for tree in trees:
        mine = [r for r in results if r.counted and r.tree == tree]
        if not mine:
            continue
        phases: dict[str, list[float]] = {}
        axes: dict[str, list[float]] = {}
        for r in mine:
            for name, t in (r.phases_s or {}).items():
                phases.setdefault(name, []).append(t)
            for axis, n in (r.explore_steps or {}).items():
                axes.setdefault(axis, []).append(float(n))
        lines += [f"**{tree}** ({len(mine)} trials)", ""]
        lines += ["| phase | tree time, s: median (min-max) | trials |", "|---|---|---|"]
        lines += [f"| {name} | {_stats(ts)} | {len(ts)} |" for name, ts in phases.items()]
        lines.append("")
        if axes:
            lines += ["| exploration axis | pushes: median (min-max) | total |", "|---|---|---|"]
            lines += [f"| {axis} | {_stats(ns)} | {int(sum(ns))} |" for axis, ns in sorted(axes.items())]
            lines.append("")
        sides = sorted({r.card_side for r in mine if r.card_side})
        if sides:
            cells = []
            for side in sides:
                group = [r for r in mine if r.card_side == side]
                cells.append(f"{side} first: {sum(r.held for r in group)}/{len(group)} inserted")
            lines += ["; ".join(cells) + ".", ""]
        failed = card_failure_counts(results, tree)
        lines += ["| failed in | trials |", "|---|---|"]
        lines += [f"| {phase} | {n} |" for phase, n in failed.items()] or ["| (none) | 0 |"]
        lines.append("")
    return "\n".join(lines) + ("\n" if lines else "")


def table_csv(results: Sequence[TrialResult], trees: Sequence[str], objects: Sequence[str]) -> str:
    """Long format: one row per (tree, object or group)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["tree", "scope", "name", "class", "shape", "successes", "trials", "success_pct"])
    for tree in trees:
        for scope, name, klass, counts in table_rows(results, trees, objects):
            c = counts[tree]
            pct = "" if c.percent is None else f"{c.percent:.1f}"
            shape = shape_group(name) if scope == "object" else ""
            writer.writerow([tree, scope, name, klass, shape, c.successes, c.trials, pct])
    return buf.getvalue()


def failures(results: Sequence[TrialResult]) -> list[TrialResult]:
    """Finished trials that did not hold the object through the rub, in plan order."""
    return [r for r in results if r.counted and not r.held]


def failed_after_rub(results: Sequence[TrialResult]) -> list[TrialResult]:
    """Trials that held the object through the rub, but whose tree then failed (classify, place)."""
    return [r for r in results if r.counted and r.held and r.outcome != "success"]


def _item(r: TrialResult) -> str:
    where = f" at {r.failure_time_s:.2f} s" if r.failure_time_s is not None else ""
    return f"- `{r.trial_id}` (seed {r.seed}): {r.outcome}{where}: {r.reason or 'no reason given'}"


def failures_markdown(results: Sequence[TrialResult]) -> str:
    bad = failures(results)
    lines = [_item(r) for r in bad] or ["No failures: every trial succeeded."
                                        if results and all(r.object in PAPER_OTHER for r in results) else
                                        "No failures: every trial held its object through the rub."]
    later = failed_after_rub(results)
    if later:
        lines += ["", "Held through the rub (a success above), but the tree failed afterwards:", ""]
        lines += [_item(r) for r in later]
    return "\n".join(lines) + "\n"


def failures_csv(results: Sequence[TrialResult]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["tree", "object", "index", "seed", "outcome", "node", "skill", "time_s", "reason"])
    for r in failures(results):
        writer.writerow(
            [
                r.tree,
                r.object,
                r.index,
                r.seed,
                r.outcome,
                r.node or "",
                r.skill or "",
                r.failure_time_s,
                r.reason,
            ]
        )
    return buf.getvalue()


def reason_summary(results: Sequence[TrialResult], trees: Sequence[str]) -> list[tuple[str, dict[str, int]]]:
    """Failure causes per tree, most frequent first.

    A cause is the failing skill (or node) and its words with the numbers blanked ("rub: object
    dropped during rub stroke N"), so that the same failure in two trees lands in one row.
    """
    import re

    tally: dict[str, dict[str, int]] = {}
    for r in failures(results):
        where = r.skill or (r.node or "").rsplit("/", 1)[-1] or r.outcome
        words = re.sub(r"\d+(\.\d+)?", "N", r.cause or r.reason or r.outcome)
        row = tally.setdefault(f"{where}: {words}", dict.fromkeys(trees, 0))
        row[r.tree] = row.get(r.tree, 0) + 1
    return sorted(tally.items(), key=lambda kv: (-sum(kv[1].values()), kv[0]))


def reason_markdown(results: Sequence[TrialResult], trees: Sequence[str]) -> str:
    rows = reason_summary(results, trees)
    if not rows:
        return ""
    lines = ["| cause | " + " | ".join(trees) + " |", "|" + "---|" * (len(trees) + 1)]
    lines += [f"| {cause} | " + " | ".join(str(n[t]) for t in trees) + " |" for cause, n in rows]
    return "\n".join(lines) + "\n"


def confusion_of(results: Sequence[TrialResult], tree: str, objects: Sequence[str]) -> cm.Confusion:
    held = [r for r in results if r.counted and r.tree == tree and r.held]
    return cm.confusion(((r.object, r.label) for r in held), objects)


def operator_notes(results: Sequence[TrialResult]) -> list[str]:
    """Where the operator's judgement differed from what the run recorded (real backend)."""
    notes = []
    for r in results:
        op = r.operator or {}
        if not op.get("answered"):
            continue
        if op["held"] != op.get("auto_held"):
            notes.append(
                f"- `{r.trial_id}`: the operator said held = {op['held']}, the run said {op.get('auto_held')}"
            )
        if op.get("label_correct") is not None and op["label_correct"] != (r.label == r.object):
            notes.append(
                f"- `{r.trial_id}`: the operator said the label '{r.label}' is "
                f"{'correct' if op['label_correct'] else 'wrong'}"
            )
    return notes


def _write_figures(
    run_dir: Path,
    results: Sequence[TrialResult],
    trees: Sequence[str],
    objects: Sequence[str],
    matrices: dict[str, cm.Confusion],
) -> None:
    """``successes.png/svg`` (bars per object with Wilson 95 % intervals, beside the paper's
    Table I, or for the card its 10/10 of V-B) and the confusion matrices as
    ``confusion-<tree>.png/svg`` (matplotlib)."""
    from ..plots import write_trials_figures

    per_object = {}
    for o in objects:
        counts = {t: count(results, t, [o]) for t in trees}
        per_object[o] = {t: (c.successes, c.trials) for t, c in counts.items()}
    paper = {o: (TABLE_I[o][1], TABLE_I_TRIALS) for o in objects if o in TABLE_I}
    paper |= {o: PAPER_OTHER[o] for o in objects if o in PAPER_OTHER}
    card = bool(objects) and all(o in PAPER_OTHER for o in objects)
    title = "Card inserted into the reader" if card else "Held through the rub, per object"
    confusions = {t: (m.rows, m.cols, m.counts) for t, m in matrices.items()}
    write_trials_figures(run_dir, per_object, paper, confusions, paper_label=PAPER_LABEL_OTHER if card
                         else PAPER_LABEL, title=title)


def write_report(
    run_dir: Path,
    results: Sequence[TrialResult],
    trees: Sequence[str],
    objects: Sequence[str],
    meta: dict[str, Any],
) -> str:
    """Write every file of the module docstring; returns the markdown table (for printing)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    table = table_markdown(results, trees, objects)
    (run_dir / "table.md").write_text(table, encoding="utf-8")
    (run_dir / "table.csv").write_text(table_csv(results, trees, objects), encoding="utf-8")
    (run_dir / "failures.md").write_text(failures_markdown(results), encoding="utf-8")
    (run_dir / "failures.csv").write_text(failures_csv(results), encoding="utf-8")
    write_jsonl(run_dir / "trials.jsonl", results)
    card = meta.get("task") == "card"
    classification = []
    matrices = {} if card else {tree: confusion_of(results, tree, objects) for tree in trees}
    _write_figures(run_dir, results, trees, objects, matrices)
    for tree, matrix in matrices.items():
        (run_dir / f"confusion-{tree}.csv").write_text(cm.to_csv(matrix), encoding="utf-8")
        accuracy = f"{100.0 * matrix.correct / matrix.total:.1f}%" if matrix.total else "-"
        classification.append(
            f"- {tree}: {matrix.correct}/{matrix.total} correct ({accuracy}), `confusion-{tree}.png`"
        )
    lines = [f"# Trials: {' vs '.join(trees)}", "", _settings_line(meta), ""]
    if meta.get("interrupted"):
        lines += [
            "**Interrupted**: the series was stopped before every trial ran; counts are of the "
            "trials that finished.",
            "",
        ]
    if card:
        details = card_markdown(results, trees)
        (run_dir / "card.md").write_text(details, encoding="utf-8")
        lines += [
            "Success: the card went into the reader (the tree succeeded).",
            "",
            table,
            "## Phases and exploration steps",
            "",
            details,
            "## Failures",
            "",
        ]
    else:
        lines += [
            "Success: the object stayed held through the rub (the rub reached its cycle count).",
            "",
            table,
            "## Classification of the trials that held the object",
            "",
            *classification,
            "",
            "## Failures",
            "",
        ]
    causes = reason_markdown(results, trees)
    if causes:
        lines += [causes]
    lines += [failures_markdown(results)]
    notes = operator_notes(results)
    if notes:
        lines += ["## Operator notes", "", *notes, ""]
    (run_dir / "report.md").write_text("\n".join(lines), encoding="utf-8")
    summary = {
        **meta,
        "trees": list(trees),
        "objects": list(objects),
        "table": [
            {
                "scope": s,
                "name": n,
                **{t: {"successes": c[t].successes, "trials": c[t].trials} for t in trees},
            }
            for s, n, _, c in table_rows(results, trees, objects)
        ],
        "failures": len(failures(results)),
        "errors": sum(r.outcome == "error" for r in results),
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return table


def _settings_line(meta: dict[str, Any]) -> str:
    bits = [
        f"{meta.get('n')} trial(s) per object",
        f"series seed {meta.get('seed')}",
        f"backend {meta.get('backend')}",
    ]
    if meta.get("jobs"):
        bits.append(f"{meta['jobs']} job(s)")
    if meta.get("wall_time_s") is not None:
        bits.append(f"{meta['wall_time_s']:.1f} s wall")
    if meta.get("started_utc"):
        bits.append(f"started {meta['started_utc']}")
    return ", ".join(bits) + "."


def write_jsonl(path: Path, results: Sequence[TrialResult]) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        for r in results:
            fh.write(json.dumps(r.to_json(), separators=(",", ":")) + "\n")


def read_jsonl(path: Path) -> list[TrialResult]:
    """The trials of a ``trials.jsonl`` (bounded like every file read; a line cut short by a
    crash is skipped)."""
    return [TrialResult.from_json(item) for item in inputs.read_jsonl(path, what="trial results").items]
