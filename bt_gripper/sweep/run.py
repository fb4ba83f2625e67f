"""Plan a sweep (cells x objects x seeds), run what is missing, record each trial, report.

A trial of cell C runs the cell's wrapper tree (:func:`.grid.wrapper_text`). The wrapper's
text travels with the task (:class:`CellTask`) and is written into a cache folder of the worker
machine, so that a worker on another node needs the repository and the config files at the
same paths, not the sweep's folder: results come back to the process that runs ``sweep`` and
land in its folder only.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import os
import sys
import tempfile
import time
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..interrupts import held
from ..trials.executor import Cluster, DaskSession, run_series
from ..trials.plan import TrialSpec, trial_seed
from ..trials.trial import TrialResult, run_trial
from . import report, store
from .grid import Axis, Cell, TreeInfo, config_overrides, show, wrapper_text

CELL_PREFIX = "cell:"


class CellTask:
    """Run a sweep trial on a worker: its cell's wrapper tree from a local cache file, then the trial.

    It is sent with every trial: the wrappers, which differ in a few values only, travel
    compressed (50 cells: about 2 kB instead of 15 kB).
    """

    def __init__(self, texts: dict[str, str]) -> None:
        self.packed = zlib.compress(json.dumps(texts, sort_keys=True).encode(), 9)

    def texts(self) -> dict[str, str]:
        texts = _UNPACKED.get(self.packed)
        if texts is None:
            texts = _UNPACKED[self.packed] = json.loads(zlib.decompress(self.packed))
        return texts

    def __call__(self, spec: TrialSpec) -> TrialResult:
        cell = spec.tree.removeprefix(CELL_PREFIX)
        return run_trial(replace(spec, tree=str(_cached(self.texts()[cell]))))


_UNPACKED: dict[bytes, dict[str, str]] = {}


def _cached(text: str) -> Path:
    folder = Path(tempfile.gettempdir()) / "bt-gripper-sweep"
    path = folder / f"{hashlib.blake2b(text.encode(), digest_size=10).hexdigest()}.yaml"
    if not path.exists():
        folder.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)  # whole or absent: several workers may write it at once
    return path


@dataclass
class SweepPlan:
    """Everything a sweep runs; stored in ``sweep.json`` for ``--resume``."""

    tree_arg: str
    tree: TreeInfo
    grid: list[str]  # the --grid arguments
    axes: list[Axis]
    cells: list[Cell]
    objects: list[str]
    n: int
    seed: int
    config_paths: tuple[str, ...]
    sets: tuple[str, ...]
    max_seconds: float
    base_config: dict[str, Any]

    def texts(self) -> dict[str, str]:
        return {c.id: wrapper_text(self.tree, c, self.axes) for c in self.cells}

    def specs(self) -> list[TrialSpec]:
        """Cell-major, then object, then seed index; every cell on the same seeds."""
        out = []
        for c in self.cells:
            overrides = config_overrides(self.tree, c, self.axes, self.base_config)
            if self.tree.card:  # the card lies on the table; the rice bin stays empty
                overrides = {"sim.object": "none", **overrides}
            for obj in self.objects:
                for i in range(self.n):
                    out.append(
                        TrialSpec(
                            tree=CELL_PREFIX + c.id,
                            tree_name=self.tree.name,
                            object_name=obj,
                            index=i,
                            seed=trial_seed(self.seed, obj, i),
                            config_paths=self.config_paths,
                            sets=self.sets,
                            overrides=overrides,
                            max_seconds=self.max_seconds,
                            sim_object=not self.tree.card,
                        )
                    )
        return out

    def manifest(self, command: str) -> dict[str, Any]:
        return {
            "version": 1,
            "command": command,
            "created_utc": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "tree": self.tree_arg,
            "tree_file": str(self.tree.path),
            "tree_name": self.tree.name,
            "grid": self.grid,
            "axes": [
                {
                    "key": a.key,
                    "kind": a.kind,
                    "asked": a.asked,
                    "values": list(a.values),
                    "default": a.default,
                }
                for a in self.axes
            ],
            "cells": [{"id": c.id, "settings": dict(c.settings), "defaults": c.baseline} for c in self.cells],
            "wrappers": self.texts(),
            "objects": self.objects,
            "n": self.n,
            "seed": self.seed,
            "config_paths": list(self.config_paths),
            "sets": list(self.sets),
            "max_seconds": self.max_seconds,
        }

    def expected(self) -> dict[store.TrialKey, dict[str, str]]:
        """Each trial of the plan and the values its row in results.csv must hold."""
        out = {}
        for c in self.cells:
            grid = {f"grid.{k}": store.text(show(v)) for k, v in c.settings}
            for obj in self.objects:
                for i in range(self.n):
                    out[store.trial_key(c.id, obj, i)] = {"seed": str(trial_seed(self.seed, obj, i)), **grid}
        return out


def _row(cell: Cell, spec: TrialSpec, r: TrialResult) -> dict[str, Any]:
    row: dict[str, Any] = {"cell": cell.id, **{f"grid.{k}": show(v) for k, v in cell.settings}}
    for name in store.TRIAL_COLUMNS:
        row[name] = r.counted if name == "counted" else getattr(r, name)
    return row


@dataclass
class SweepRun:
    """What :func:`execute` did: the tally of every finished trial, the trials run now, whether
    a signal cut the run short (trials are missing), and the first signal that came while it ran
    (0: none; one that came after the last trial cut nothing but still decides the exit status)."""

    tally: report.Tally
    ran: int
    interrupted: bool
    signum: int


def _key(spec: TrialSpec) -> store.TrialKey:
    return store.trial_key(spec.tree.removeprefix(CELL_PREFIX), spec.object_name, spec.index)


def execute(
    plan: SweepPlan,
    folder: Path,
    *,
    jobs: int,
    cluster: Cluster | DaskSession | None = None,
    executor: str,
    task: Any = None,
    quiet: bool = False,
) -> SweepRun:
    """Run the trials missing from ``folder/results.csv``, then write the report.

    The caller holds the folder's lock (:func:`.store.locked`). The lines of results.csv that
    are no finished trial of the plan are set aside first (:func:`.store.repair`, with a
    warning naming each line); each trial of the plan then runs at most once. ``cluster``: a
    :class:`~bt_gripper.trials.executor.DaskSession` or ``Cluster``; ``task``: what runs a
    spec on a worker (default :class:`CellTask`; tests wrap it to fake the robot).

    A signal stops the series (:func:`~bt_gripper.trials.executor.run_series`); anywhere else
    here it is held until the report is written, so that the report counts every row of
    results.csv: one that comes before the series begins runs none of it.
    """
    with held() as hold:
        done = _execute(plan, folder, jobs, cluster, executor, task, quiet)
    done.signum = hold.signum or done.signum
    return done


def _execute(
    plan: SweepPlan,
    folder: Path,
    jobs: int,
    cluster: Cluster | DaskSession | None,
    executor: str,
    task: Any,
    quiet: bool,
) -> SweepRun:
    from ..trials.progress import ProgressBar

    cells = {c.id: c for c in plan.cells}
    header = store.columns([a.key for a in plan.axes])
    results_path = folder / store.RESULTS
    found = store.read_results(results_path, header, plan.expected())
    for line in store.notes(results_path, found):
        print(line, file=sys.stderr)
    store.repair(results_path, header, found)
    rows = dict(found.rows)
    specs = plan.specs()
    todo = [s for s in specs if _key(s) not in rows]
    if not quiet:
        print(
            f"sweep: {len(plan.cells)} cells x {len(plan.objects)} object(s) x {plan.n} = {len(specs)} trials"
            + (f", {len(rows)} already in {results_path}" if rows else "")
            + f"; running {len(todo)} on {executor}; folder {folder}",
            flush=True,
        )
    results = store.ResultsFile(results_path, header)
    bar = ProgressBar(len(todo)) if todo and not quiet else None

    def on_result(spec: TrialSpec, r: TrialResult) -> None:
        rows[_key(spec)] = results.append(_row(cells[spec.tree.removeprefix(CELL_PREFIX)], spec, r))
        if bar is not None:
            bar.update(r.held)

    t0 = time.monotonic()  # reported wall time, not logic
    try:
        outcome = run_series(
            todo, jobs=jobs, cluster=cluster, task=task or CellTask(plan.texts()), on_result=on_result
        )
    finally:
        if bar is not None:
            bar.close()
        results.close()
    meta = {
        "tree": plan.tree_arg,
        "tree_name": plan.tree.name,
        "n": plan.n,
        "seed": plan.seed,
        "planned": len(specs),
        "folder": str(folder),
        "executor": executor,
        "wall_time_s": round(time.monotonic() - t0, 3),
        "ran_now": len(outcome.results),
        "interrupted": outcome.interrupted,
        "command": " ".join(sys.argv),
    }
    t = report.write(folder, list(rows.values()), plan.cells, plan.axes, plan.objects, meta)
    return SweepRun(t, len(outcome.results), outcome.interrupted, outcome.signum)


def describe_cells(cells: Sequence[Cell]) -> str:
    return "; ".join(f"{c.id}: {c.label()}" for c in cells)
