"""Run seeded trials of a tree over objects and write a Table I-style report.

    python main.py trials --tree singulation.yaml --n 15 --object all [--seed S] [--jobs J]
                          [--compare singulation_no_hold.yaml] [--out DIR] [--record failed]
    python main.py trials --tree card_insertion.yaml --n 10 [--compare card_insertion_no_explore.yaml]

In the simulated cell, trial i of object o runs with a seed derived from (--seed, o, i), in
parallel over --jobs worker processes; the results do not depend on the number of jobs. On the
real backend (``backend: real``) the trials run one by one with the operator in the loop: the
command asks to reset the scene before each trial and to confirm the outcome after it.

A tree with card skills (``scoop``, ``insert_card``: the card insertion) runs on the one object
``card`` (the seed draws its start pose and side, the rice bin stays empty) and its report adds
the tree time per phase and the pushes per exploration axis.

The run directory (``runs/<UTC stamp>-trials-<tree>/`` or --out) receives report.md, table.md,
table.csv, confusion-<tree>.csv/.png, failures.md/.csv, trials.jsonl and summary.json.

Exit status: 0 every trial ran (whatever its outcome); 1 a trial broke (outcome ``error``,
listed in the report); 2 bad input; 130 interrupted by SIGINT, 143 by SIGTERM (the report
covers the finished trials).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as dt
import os
import sys
import time
from pathlib import Path
from typing import Any

from .. import inputs
from ..engine.config import Config
from ..engine.runner import EXIT_FAILURE, EXIT_INPUT, EXIT_INTERRUPTED, EXIT_SUCCESS, interrupted_exit
from ..errors import InputError
from ..interrupts import held, pending, raising
from ..options import describe, renamed
from ..trials.executor import CONNECT_TIMEOUT_S, MAX_LOCAL_WORKERS, cluster_option

OPTION_GROUPS = ("config", "sim", "trial")
EXIT_CODES = {
    EXIT_SUCCESS: "every trial ran, whatever its outcome",
    EXIT_FAILURE: "a trial broke (outcome error, listed in the report)",
    EXIT_INPUT: "bad input",
}
RECORD_MODES = ("none", "failed", "all")
DEFAULT_MAX_SECONDS = 180.0  # tree time per trial before it is stopped (a singulation takes ~30 s)
#: Worker processes of --jobs at most (a typo of 10000 would start 10000 Python processes).
MAX_JOBS = MAX_LOCAL_WORKERS


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --tree, --n, --jobs, --compare, --out, --record (formerly --records), --no-record and
    the help of the shared --object, --seed and --max-seconds."""
    parser.add_argument("--tree", required=True, help="the tree file: a name in trees/ or a path")
    parser.add_argument(
        "--n", type=inputs.number_option(ge=1, integer=True), default=15, metavar="N",
        help="trials per object (default 15)",
    )
    parser.add_argument(
        "--jobs",
        type=jobs_option(),
        default=None,
        metavar="J",
        help=f"worker processes in the simulated cell (default: the cores, here {_cores()}); "
        "the real backend always runs one trial at a time",
    )
    add_cluster_options(parser, "run the simulated trials on Dask distributed")
    parser.add_argument(
        "--compare",
        metavar="TREE",
        help="a second tree (e.g. the no-hold variant) run on the same seeds, shown side by side",
    )
    parser.add_argument(
        "--out", metavar="DIR", help="write the report into DIR (default runs/<stamp>-trials-<tree>)"
    )
    record = parser.add_argument(
        "--record",
        type=record_mode,
        default="none",
        metavar="{none,failed,all}",
        help="also keep the run record of no trial (the default), of the failed ones or of all, under "
        "DIR/records/",
    )
    renamed(parser, record, "--records")
    parser.add_argument("--no-record", action="store_true",
                        help="write no report folder (and no trial's record): print the table only")
    describe(parser, "--object", "'all' (the config's objects: catalogue, the default), one name or a "
             "comma-separated list", metavar="NAMES")
    describe(parser, "--seed", "the series seed (the config's seed): trial i of object o runs with a seed "
             "derived from it, o and i")
    describe(parser, "--max-seconds", f"stop each trial after S seconds of tree time (default "
             f"{DEFAULT_MAX_SECONDS:g})")


def record_mode(text: str) -> str:
    """``--record``: which trials' run records to keep; the report's folder is ``--out DIR``."""
    if text not in RECORD_MODES:
        raise argparse.ArgumentTypeError(
            f"expected none, failed or all, got '{inputs.printable(text, 60)}' "
            "(the report's folder is --out DIR)"
        )
    return text


def jobs_option() -> Any:
    """``--jobs``: an integer in 1..MAX_JOBS."""
    return inputs.number_option(ge=1, le=MAX_JOBS, integer=True)


def add_cluster_options(parser: argparse.ArgumentParser, what: str) -> None:
    """``--cluster`` and ``--cluster-timeout`` (trials and sweep)."""
    parser.add_argument(
        "--cluster",
        type=cluster_option,
        metavar="local:N|ADDRESS",
        help=f"{what}: a local cluster of N workers, or the scheduler at ADDRESS (docs/sweeps.md)",
    )
    parser.add_argument(
        "--cluster-timeout",
        type=inputs.number_option(gt=0, le=600),
        default=CONNECT_TIMEOUT_S,
        metavar="S",
        help=f"seconds a Dask scheduler at ADDRESS has to answer (default {CONNECT_TIMEOUT_S:g})",
    )


def open_cluster(args: argparse.Namespace) -> Any:
    """The Dask session of ``--cluster`` (None without it); an unreachable scheduler, a local
    cluster that does not start or no Dask installed is an :class:`InputError` at ``--cluster``."""
    from ..trials.executor import ClusterError, DaskSession, cluster_available

    if args.cluster is None:
        return None
    if not cluster_available():
        raise InputError.at("--cluster", "Dask distributed is not installed: pip install -e '.[cluster]'")
    try:
        return DaskSession(args.cluster, timeout_s=args.cluster_timeout, verbose=args.verbose > 0)
    except ClusterError as exc:
        raise InputError.at("--cluster", str(exc)) from None


def _bad(message: str) -> int:
    print(f"trials: error: {message}", file=sys.stderr)
    return EXIT_INPUT


def _load(tree: str, cfg: Config) -> Any:
    from ..compose import tree_loader

    return tree_loader(cfg.data, settings=cfg.settings).load(tree)


def _out_dir(args: argparse.Namespace, records_dir: str, label: str) -> Path | None:
    """The report folder: --out, else a fresh runs/<stamp>-<label>; None with --no-record.

    Raises FileExistsError when --out already holds a trials report.
    """
    from ..engine.records import new_run_dir

    if args.no_record:
        return None
    if args.out:
        path = Path(args.out)
        if (path / "trials.jsonl").exists():
            raise FileExistsError(str(path))
        path.mkdir(parents=True, exist_ok=True)
        return path
    return new_run_dir(Path(records_dir), label)


def run(args: argparse.Namespace, cfg: Config) -> int:
    """Plan, run and report the trials; returns the exit status (module docstring)."""
    from ..trials.plan import PlanError, card_objects, is_card_tree, plan_trials, select_objects

    settings = cfg.settings
    backend = settings.backend
    real = backend == "real"
    if args.cluster is not None and real:
        return _bad("--cluster runs simulated trials; the real backend runs one at a time")
    try:
        first = _load(args.tree, cfg)
        trees = [(args.tree, first.name)]
        if args.compare:
            trees.append((args.compare, _load(args.compare, cfg).name))
    except InputError as exc:
        print(exc, file=sys.stderr)
        return EXIT_INPUT
    card = is_card_tree(first)
    try:
        objects = card_objects(args.object) if card else select_objects(args.object, settings.objects)
    except PlanError as exc:
        return _bad(str(exc))
    if len(trees) == 2 and trees[0][1] == trees[1][1]:
        return _bad(f"--compare {args.compare}: that tree has the same name '{trees[0][1]}' as --tree")
    inputs.check_count(args.n * len(objects) * len(trees), "trials", "trials (objects x trees x --n)", "--n")
    label = "trials-" + "-vs-".join(name for _, name in trees)
    # From here on a signal stops the series at once and waits anywhere else: the report and the
    # cluster are left whole (the exit status says which signal came).
    # The cluster before the report folder: a scheduler that is not there leaves nothing behind.
    with held() as hold, open_cluster(args) or contextlib.nullcontext() as cluster:
        try:
            out = _out_dir(args, settings.records.dir, label)
        except FileExistsError:
            return _bad(f"--out {args.out}: that folder already holds a trials report; choose another")
        jobs = 1 if real else min(args.jobs or _cores(), args.n * len(objects) * len(trees))
        overrides: dict[str, Any] = {}
        if getattr(args, "fault", None):  # the config's faults and those --fault added, for each trial
            overrides["faults"] = [fault.as_dict() for fault in settings.faults]
        if card and not real:
            overrides["sim.object"] = "none"  # the card lies on the table; the rice bin stays empty
        series_seed = settings.seed
        try:
            specs = plan_trials(
                trees,
                objects,
                args.n,
                series_seed,
                config_paths=tuple(args.config or ()),
                sets=tuple(args.sets or ()),
                overrides=overrides,
                max_seconds=args.max_seconds if args.max_seconds is not None else DEFAULT_MAX_SECONDS,
                record_root=str(out / "records") if out is not None else None,
                record_mode=args.record if out is not None else "none",
                wall_clock=real or bool(args.realtime),
                sim_object=not real and not card,
            )
        except PlanError as exc:
            return _bad(str(exc))
        print(
            f"trials: {' vs '.join(repr(n) for _, n in trees)} on the {backend} backend: "
            f"{len(objects)} object(s) x {args.n} trial(s){' x 2 trees' if len(trees) == 2 else ''} "
            f"= {len(specs)} trials, "
            + ("operator in the loop" if real else cluster.describe() if cluster else f"{jobs} job(s)")
            + f", series seed {series_seed}"
            + (f", report {out}" if out is not None else "")
        )
        status = _execute(
            specs, trees, objects, out, jobs=jobs, real=real, n=args.n, seed=series_seed, backend=backend,
            card=card,
            cluster=cluster,
        )
    return interrupted_exit(hold.signum) if hold.signum else status  # also one while the cluster closed


def _execute(
    specs: list[Any],
    trees: list[tuple[str, str]],
    objects: list[str],
    out: Path | None,
    *,
    jobs: int,
    real: bool,
    n: int,
    seed: int,
    backend: str,
    card: bool = False,
    cluster: Any = None,
) -> int:
    import json

    from ..trials.operator import run_with_operator
    from ..trials.pool import run_series
    from ..trials.progress import ProgressBar
    from ..trials.report import table_markdown, write_report

    started = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    t0 = time.monotonic()  # reported wall time of the series, not logic
    partial = open(out / "trials.partial.jsonl", "w", encoding="utf-8") if out is not None else None  # noqa: SIM115
    bar = None if real else ProgressBar(len(specs))

    def on_result(spec: Any, result: Any) -> None:
        if partial is not None:  # kept as trials finish, so that a killed series leaves its results
            partial.write(json.dumps(result.to_json(), separators=(",", ":")) + "\n")
            partial.flush()
        if bar is not None:
            bar.update(result.held)

    try:
        if real:
            with raising():  # the operator's prompts end on Ctrl-C
                outcome = run_with_operator(specs, on_result=on_result)
        else:
            outcome = run_series(specs, jobs=jobs, on_result=on_result, cluster=cluster)
    finally:
        if bar is not None:
            bar.close()
        if partial is not None:
            partial.close()
    names = [name for _, name in trees]
    meta = {
        "command": " ".join(sys.argv),
        "tree_files": [t for t, _ in trees],
        "n": n,
        "seed": seed,
        "backend": backend,
        "jobs": jobs,
        "started_utc": started,
        "wall_time_s": round(time.monotonic() - t0, 3),
        "interrupted": outcome.interrupted,
        "trials_planned": len(specs),
        "trials_finished": len(outcome.results),
        "task": "card" if card else "singulation",
    }
    if out is not None:
        table = write_report(out, outcome.results, names, objects, meta)
        (out / "trials.partial.jsonl").unlink(missing_ok=True)
    else:
        table = table_markdown(outcome.results, names, objects)
    print()
    print(table, end="")
    errors = [r for r in outcome.results if r.outcome == "error"]
    held = sum(r.held for r in outcome.results if r.counted)
    counted = sum(r.counted for r in outcome.results)
    if card:
        from ..trials.report import card_markdown

        print()
        print(card_markdown(outcome.results, names), end="")
        print(f"\n{held}/{counted} trials inserted the card; {meta['wall_time_s']:.1f} s wall")
    else:
        print(f"\n{held}/{counted} trials held the object through the rub; {meta['wall_time_s']:.1f} s wall")
    if out is not None:
        print(f"report: {out / 'report.md'}")
    for r in errors[:5]:
        print(f"error: {r.trial_id}: {r.reason}", file=sys.stderr)
    if len(errors) > 5:
        print(f"... and {len(errors) - 5} more broken trial(s), see failures.md", file=sys.stderr)
    signum = outcome.signum or pending()  # also one that came while the report was written
    if outcome.interrupted or signum:
        print(f"interrupted: {len(outcome.results)} of {len(specs)} trials finished", file=sys.stderr)
        return interrupted_exit(signum) if signum else EXIT_INTERRUPTED  # or the operator stopped it
    return EXIT_FAILURE if errors else EXIT_SUCCESS
