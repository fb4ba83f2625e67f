"""Sweep tree parameters and config keys over objects and seeds in the simulated cell.

    python main.py sweep --tree singulation.yaml --grid rub_speed_mm_s=2,4,8 --grid kp=0.1,0.2,0.4
                         --grid hold_during_rub=true,false --object all --n 15
                         [--jobs J | --cluster local:N | --cluster tcp://HOST:8786 [--cluster-timeout S]]
                         [--out DIR | --resume DIR] [--seed S] [--config FILE] [--set K=V]

Each ``--grid KEY=V1,V2,...`` is a tree parameter (the tree file's ``params:``) or a config key
(``mpc.c_desired_px``, or ``kp`` for the one key ending in it, ``rub.kp``); the cells are every
combination, each run on the same seeds for every object, plus the defaults when no cell is.
Bad keys and values are located errors (exit 2) before anything runs.

The folder (``runs/<UTC stamp>-sweep-<tree>/`` or --out) receives sweep.json (the plan),
results.csv (one line per trial, written as each finishes), report.md, cells.csv, heatmap.png,
heatmap-grid.png and summary.json. ``--resume DIR`` runs only the trials missing from DIR.

Exit status: 0 every trial ran; 1 some trial broke (outcome error) or lost its worker twice
(infrastructure); 2 bad input (a bad option, grid, sweep.json or results.csv header, a cluster
that cannot be reached, another process working on the same folder); 130 interrupted by SIGINT,
143 by SIGTERM (the report covers the finished trials).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as dt
import sys
from pathlib import Path
from typing import Any

from .. import inputs
from ..engine.config import Config
from ..engine.runner import EXIT_FAILURE, EXIT_INPUT, EXIT_SUCCESS, interrupted_exit
from ..errors import InputError
from ..interrupts import held
from ..options import describe
from .trials import DEFAULT_MAX_SECONDS, _cores, add_cluster_options, jobs_option, open_cluster

OPTION_GROUPS = ("config", "sim", "limit")
EXIT_CODES = {
    EXIT_SUCCESS: "every trial ran",
    EXIT_FAILURE: "some trial broke (outcome error) or lost its worker twice (infrastructure)",
    EXIT_INPUT: "bad input (an option, the grid, sweep.json, results.csv, a cluster that cannot be reached, "
    "another process working on the same folder)",
}


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --tree, --grid, --n, --jobs, --cluster, --cluster-timeout, --out, --resume and the help
    of the shared --object, --seed and --max-seconds."""
    parser.add_argument("--tree", help="the tree file: a name in trees/ or a path (not with --resume)")
    parser.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="a tree parameter or config key and its values (repeatable: the cells are every combination)",
    )
    parser.add_argument(
        "--n",
        type=inputs.number_option(ge=1, integer=True),
        default=15,
        metavar="N",
        help="seeds (trials) per object and cell (default 15)",
    )
    parser.add_argument(
        "--jobs",
        type=jobs_option(),
        default=None,
        metavar="J",
        help=f"worker processes of the local pool (default: the cores, here {_cores()})",
    )
    add_cluster_options(parser, "run on Dask distributed")
    parser.add_argument("--out", metavar="DIR", help="the sweep's folder (default runs/<stamp>-sweep-<tree>)")
    parser.add_argument("--resume", metavar="DIR", help="run the trials missing from an earlier sweep's DIR")
    describe(parser, "--object", "'all' (the default), one name or a comma-separated list", metavar="NAMES")
    describe(parser, "--seed", "the series seed (the config's seed)")
    describe(parser, "--max-seconds", f"stop each trial after S seconds of tree time (default "
             f"{DEFAULT_MAX_SECONDS:g})")
    parser.epilog = (
        "Every trial ticks on the virtual clock, with the faults of the config's faults: section (a sweep "
        "takes no --realtime, --fault or --step). Multi-node clusters: docs/sweeps.md."
    )


#: Where the sweep's counts come from, for located errors: options, or keys of sweep.json.
CLI_PLACES = {"grid": "--grid", "n": "--n", "objects": "--object"}


def _plan(
    tree_arg: str,
    grid: list[str],
    objects_arg: str | None,
    n: int,
    paths: tuple[str, ...],
    sets: tuple[str, ...],
    seed: int | None,
    max_seconds: float,
    places: dict[str, str],
) -> Any:
    """The checked plan; raises InputError (located at ``places`` for the counts and objects).

    The cells are counted (the axes' lengths multiplied) and the trials (cells x objects x n)
    before any cell is made or checked.
    """
    from ..compose import load_config
    from ..sweep import grid as g
    from ..sweep.run import SweepPlan
    from ..trials.plan import PlanError, card_objects, select_objects

    inputs.check_count(
        g.count_cells(grid), "grid_cells", "cells of the grid (the axes' lengths multiplied)", places["grid"]
    )
    overrides = {"seed": seed} if seed is not None else {}
    cfg = load_config(list(paths) or None, list(sets), overrides)
    tree = g.tree_info(tree_arg, cfg.data)
    try:
        catalogue = cfg.settings.objects
        objects = card_objects(objects_arg) if tree.card else select_objects(objects_arg, catalogue)
    except PlanError as exc:  # "--object ...: why": the place is given here
        why = str(exc).partition(": ")[2] if str(exc).startswith("--object") else str(exc)
        raise InputError.at(places["objects"], why) from None
    inputs.check_count(
        g.count_cells(grid) * len(objects) * n,
        "trials",
        f"trials (cells x {len(objects)} object(s) x n={n})",
        places["n"],
    )
    axes = g.parse_axes(grid, tree, cfg.data)
    cells = g.make_cells(axes)
    inputs.check_count(
        len(cells) * len(objects) * n,
        "trials",
        f"trials ({len(cells)} cells x {len(objects)} object(s) x n={n})",
        places["n"],
    )
    g.check_cells(g.CellChecker(tree, axes, paths, sets, overrides), cells)
    return SweepPlan(
        tree_arg=tree_arg,
        tree=tree,
        grid=list(grid),
        axes=axes,
        cells=cells,
        objects=objects,
        n=n,
        seed=cfg.settings.seed,
        config_paths=paths,
        sets=sets,
        max_seconds=max_seconds,
        base_config=cfg.data,
    )


def _refuse_options(args: argparse.Namespace, settings: Any) -> None:
    if args.cluster is not None and args.jobs is not None:
        raise InputError.at("--jobs", "the local pool's; with --cluster the cluster's workers run the trials")
    if settings.backend != "sim":
        raise InputError.at("backend", "sweeps run in the simulated cell only (backend: sim)")


def _resumed(args: argparse.Namespace) -> tuple[Any, Path]:
    """The plan of ``--resume DIR``, re-made from DIR/sweep.json and compared with its cells."""
    from ..sweep import store

    if args.tree or args.grid or args.out:
        raise InputError.at(
            "--resume",
            "DIR takes the tree, grid, objects and seeds from DIR/sweep.json; drop --tree, --grid and --out",
        )
    folder = Path(args.resume)
    m = store.read_manifest(folder)
    plan = _plan(
        m["tree_file"],  # as found when the sweep began: --resume may run elsewhere
        m["grid"],
        ",".join(m["objects"]),
        m["n"],
        tuple(m["config_paths"]),
        tuple(m["sets"]),
        m["seed"],
        float(m["max_seconds"]),
        {key: m.place(key) for key in ("grid", "n", "objects")},
    )
    plan.tree_arg = m["tree"]
    planned = [(c["id"], c["settings"]) for c in m["cells"]]
    now = [(c.id, dict(c.settings)) for c in plan.cells]
    if planned != now:
        raise InputError.at(
            m.place("cells"),
            "the tree or the config changed since the sweep began: its cells were "
            f"{inputs.printable(str(planned), 300)}, they are now {inputs.printable(str(now), 300)}",
        )
    return plan, folder


def _check_out(folder: Path) -> None:
    """``--out DIR`` can become the sweep's folder: no file in the way, no sweep there yet."""
    from ..sweep import store

    for place in (folder, *folder.parents):
        if place.exists():
            if not place.is_dir():
                where = "it is a file" if place == folder else f"'{place}' is a file, not a folder"
                raise InputError.at(str(folder), f"--out: cannot create the sweep's folder: {where}")
            break
    if (folder / store.MANIFEST).exists():
        raise InputError.at(
            str(folder), f"--out: that folder holds a sweep already; --resume {folder} completes it"
        )


def _new_folder(args: argparse.Namespace, records_dir: str, plan: Any) -> Path:
    from ..engine.records import new_run_dir

    if args.out:
        return inputs.make_folder(Path(args.out), "sweep's folder")
    root = Path(records_dir)
    try:
        return new_run_dir(root, f"sweep-{plan.tree.name}")
    except OSError as exc:
        why = exc.strerror or exc
        raise InputError.at(str(root), f"cannot create the sweep's folder here: {why}") from None


def run(args: argparse.Namespace, cfg: Config) -> int:
    """Check, plan, run and report the sweep; returns the exit status (module docstring)."""
    from ..sweep import store
    from ..sweep.run import describe_cells, execute

    _refuse_options(args, cfg.settings)
    max_seconds = args.max_seconds if args.max_seconds is not None else DEFAULT_MAX_SECONDS
    if args.resume:
        plan, folder = _resumed(args)
    else:
        if not args.tree:
            raise InputError.at("--tree", "a sweep needs --tree TREE (or --resume DIR)")
        if args.out:
            _check_out(Path(args.out))
        paths = tuple(str(Path(p).resolve()) for p in args.config or ())
        plan = _plan(
            args.tree,
            args.grid,
            args.object,
            args.n,
            paths,
            tuple(args.sets or ()),
            args.seed,
            max_seconds,
            CLI_PLACES,
        )
    total = len(plan.cells) * len(plan.objects) * plan.n
    # From here on a signal stops the series at once and waits anywhere else: the sweep's
    # folder, lock, report and cluster are left whole (the exit status says which signal came).
    # The cluster before the folder: a scheduler that is not there leaves nothing behind.
    with held() as hold, open_cluster(args) or contextlib.nullcontext() as cluster:
        jobs = 1 if cluster else min(args.jobs or _cores(), total)
        pool = f"the local pool ({jobs} process{'es' if jobs > 1 else ''})"
        executor = cluster.describe() if cluster else pool
        if not args.resume:
            folder = _new_folder(args, cfg.settings.records.dir, plan)
        with store.locked(folder):
            if not args.resume:
                _check_out(folder)  # again, now that no other process can start a sweep there
                store.write_manifest(folder, plan.manifest(" ".join(sys.argv)))
            print(f"sweep: cells {describe_cells(plan.cells)}")
            started = dt.datetime.now(dt.timezone.utc)
            done = execute(plan, folder, jobs=jobs, cluster=cluster, executor=executor)
        t = done.tally
        wall_s = (dt.datetime.now(dt.timezone.utc) - started).total_seconds()
        print()
        _print_summary(plan, t)
        print(f"\n{done.ran} trial(s) run now in {wall_s:.1f} s; report: {folder / 'report.md'}")
    signum = hold.signum or done.signum
    if signum:
        rest = f"; --resume {folder} runs the rest" if t.finished < total else ""
        print(f"interrupted: {t.finished} of {total} trials finished{rest}", file=sys.stderr)
        return interrupted_exit(signum)
    if t.errors or t.infrastructure:
        print(
            f"{t.errors} broken trial(s), {t.infrastructure} infrastructure failure(s): "
            f"see {folder / 'results.csv'}",
            file=sys.stderr,
        )
        return EXIT_FAILURE
    return EXIT_SUCCESS


def _print_summary(plan: Any, t: Any) -> None:
    from ..sweep.report import ALL
    from ..sweep.stats import best

    for c in plan.cells:
        mark = " (defaults)" if c.baseline and c.id != "defaults" else ""
        print(f"  {c.id}{mark}: {c.label()}: {t.rates[(c.id, ALL)].cell()}")
    for o in (*plan.objects, ALL):
        top = best([(c.id, t.rates[(c.id, o)]) for c in plan.cells])
        if top is not None:
            print(f"  best for {o}: {top[0]} {top[1].cell()}" + (f" (tied with {top[2]})" if top[2] else ""))
