"""Sweep tree parameters and config keys over objects and seeds in the simulated cell.

    python main.py sweep --tree singulation.yaml --grid rub_speed_mm_s=2,4,8 --grid kp=0.1,0.2,0.4
                         --grid hold_during_rub=true,false --object all --n 15
                         [--jobs J | --cluster local:N | --cluster tcp://HOST:8786]
                         [--out DIR | --resume DIR] [--seed S] [--config FILE] [--set K=V]

Each ``--grid KEY=V1,V2,...`` is a tree parameter (the tree file's ``params:``) or a config key
(``mpc.c_desired_px``, or ``kp`` for the one key ending in it, ``rub.kp``); the cells are every
combination, each run on the same seeds for every object, plus the defaults when no cell is.
Bad keys and values are located errors (exit 2) before anything runs.

The folder (``runs/<UTC stamp>-sweep-<tree>/`` or --out) receives sweep.json (the plan),
results.csv (one line per trial, written as each finishes), report.md, cells.csv, heatmap.png,
heatmap-grid.png and summary.json. ``--resume DIR`` runs only the trials missing from DIR.

Exit status: 0 every trial ran; 1 some trial broke (outcome error) or lost its worker twice
(infrastructure); 2 bad input; 130 interrupted (the report covers the finished trials).
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
from pathlib import Path
from typing import Any

from ..engine.runner import EXIT_FAILURE, EXIT_INPUT, EXIT_INTERRUPTED, EXIT_SUCCESS
from ..errors import InputError
from .trials import DEFAULT_MAX_SECONDS, _cores


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --tree, --grid, --n, --jobs, --cluster, --out, --resume."""
    parser.add_argument("--tree", help="tree file: a name in trees/ or a path (not with --resume)")
    parser.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="a tree parameter or config key and its values (repeatable: the cells are every combination)",
    )
    parser.add_argument("--n", type=int, default=15, metavar="N", help="seeds (trials) per object and cell")
    parser.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="J",
        help=f"worker processes of the local pool (default: the cores, here {_cores()})",
    )
    parser.add_argument(
        "--cluster",
        metavar="local:N|ADDRESS",
        help="run on Dask distributed: a local cluster of N workers, or the scheduler at ADDRESS",
    )
    parser.add_argument("--out", metavar="DIR", help="the sweep's folder (default runs/<stamp>-sweep-<tree>)")
    parser.add_argument("--resume", metavar="DIR", help="run the trials missing from an earlier sweep's DIR")
    parser.epilog = (
        "--object takes 'all' (the default), a name or a comma-separated list; --seed seeds the series; "
        f"--max-seconds limits each trial's tree time (default {DEFAULT_MAX_SECONDS:g} s). "
        "Multi-node clusters: docs/sweeps.md."
    )


def _bad(message: str) -> int:
    print(f"sweep: error: {message}", file=sys.stderr)
    return EXIT_INPUT


def _plan(
    tree_arg: str,
    grid: list[str],
    objects_arg: str | None,
    n: int,
    paths: tuple[str, ...],
    sets: tuple[str, ...],
    seed: int | None,
    max_seconds: float,
) -> Any:
    """The checked plan; raises InputError (located) or PlanError."""
    from ..engine.config import load_config
    from ..sweep import grid as g
    from ..sweep.run import SweepPlan
    from ..trials.plan import select_objects

    overrides = {"seed": seed} if seed is not None else {}
    cfg = load_config(list(paths) or None, list(sets), overrides)
    objects = select_objects(objects_arg, cfg.data.get("objects"))
    tree = g.tree_info(tree_arg, cfg.data)
    axes = g.parse_axes(grid, tree, cfg.data)
    cells = g.make_cells(axes)
    g.check_cells(g.CellChecker(tree, axes, paths, sets, overrides), cells)
    return SweepPlan(
        tree_arg=tree_arg,
        tree=tree,
        grid=list(grid),
        axes=axes,
        cells=cells,
        objects=objects,
        n=n,
        seed=int(cfg.data.get("seed", 0)),
        config_paths=paths,
        sets=sets,
        max_seconds=max_seconds,
        base_config=cfg.data,
    )


def run(args: argparse.Namespace, config: dict[str, Any]) -> int:
    """Check, plan, run and report the sweep; returns the exit status (module docstring)."""
    from ..engine.records import new_run_dir
    from ..sweep import store
    from ..sweep.run import describe_cells, execute
    from ..trials.executor import cluster_available, parse_cluster
    from ..trials.plan import PlanError

    if args.step:
        return _bad("--step is not available for sweeps")
    if args.realtime:
        return _bad("--realtime is not available for sweeps: they tick on the virtual clock")
    if args.fault:
        return _bad("--fault is not available for sweeps: put the faults under 'faults:' in a --config file")
    if args.n < 1:
        return _bad(f"--n: expected an integer >= 1, got {args.n}")
    if args.jobs is not None and args.jobs < 1:
        return _bad(f"--jobs: expected an integer >= 1, got {args.jobs}")
    if str(config.get("backend", "sim")) != "sim":
        return _bad("sweeps run in the simulated cell only (backend: sim)")
    cluster = None
    if args.cluster:
        try:
            cluster = parse_cluster(args.cluster)
        except ValueError as exc:
            return _bad(str(exc))
        if not cluster_available():
            return _bad("--cluster needs Dask distributed: pip install -e '.[cluster]'")
        if args.jobs is not None:
            return _bad("--jobs is the local pool's; with --cluster the cluster's workers run the trials")
    max_seconds = args.max_seconds if args.max_seconds is not None else DEFAULT_MAX_SECONDS
    try:
        if args.resume:
            folder = Path(args.resume)
            if args.tree or args.grid or args.out:
                return _bad(
                    "--resume DIR takes the tree, grid, objects and seeds from DIR/sweep.json; "
                    "drop --tree, --grid and --out"
                )
            try:
                m = store.read_manifest(folder)
            except (OSError, ValueError) as exc:
                return _bad(f"--resume {folder}: no readable sweep.json there ({exc})")
            plan = _plan(
                m["tree_file"],  # as found when the sweep began: --resume may run elsewhere
                m["grid"],
                ",".join(m["objects"]),
                int(m["n"]),
                tuple(m["config_paths"]),
                tuple(m["sets"]),
                int(m["seed"]),
                float(m["max_seconds"]),
            )
            plan.tree_arg = m["tree"]
            planned = [(c["id"], c["settings"]) for c in m["cells"]]
            now = [(c.id, dict(c.settings)) for c in plan.cells]
            if planned != now:
                return _bad(
                    f"--resume {folder}: the tree or the config changed since the sweep began: "
                    f"its cells were {planned}, they are now {now}"
                )
        else:
            if not args.tree:
                return _bad("--tree is required (or --resume DIR)")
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
            )
            if args.out:
                folder = Path(args.out)
                if (folder / store.MANIFEST).exists():
                    return _bad(
                        f"--out {folder}: that folder holds a sweep already; --resume {folder} completes it"
                    )
                folder.mkdir(parents=True, exist_ok=True)
            else:
                folder = new_run_dir(
                    Path((config.get("records") or {}).get("dir", "runs")), f"sweep-{plan.tree.name}"
                )
            store.write_manifest(folder, plan.manifest(" ".join(sys.argv)))
    except PlanError as exc:
        return _bad(str(exc))
    except InputError as exc:
        print(exc, file=sys.stderr)
        return EXIT_INPUT
    total = len(plan.cells) * len(plan.objects) * plan.n
    jobs = 1 if cluster else min(args.jobs or _cores(), total)
    executor = cluster.describe() if cluster else f"the local pool ({jobs} process{'es' if jobs > 1 else ''})"
    print(f"sweep: cells {describe_cells(plan.cells)}")
    started = dt.datetime.now(dt.timezone.utc)
    try:
        t, interrupted, ran = execute(plan, folder, jobs=jobs, cluster=cluster, executor=executor)
    except RuntimeError as exc:  # the cluster could not be reached or started
        return _bad(str(exc))
    except OSError as exc:
        if "Timed out" in str(exc) or "connect" in str(exc).lower():
            return _bad(f"--cluster {args.cluster}: {exc}")
        raise
    wall_s = (dt.datetime.now(dt.timezone.utc) - started).total_seconds()
    print()
    _print_summary(plan, t)
    print(f"\n{ran} trial(s) run now in {wall_s:.1f} s; report: {folder / 'report.md'}")
    if interrupted:
        print(
            f"interrupted: {t.finished} of {total} trials finished; --resume {folder} runs the rest",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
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
