"""Trials benchmark: wall time of singulation and card trials in the simulated cell, one by one and
as a table.

    python bench/trials.py [--tree singulation.yaml] [--object golf_ball] [--single 10]
                           [--n 15] [--jobs 2] [--no-table] [--card-single 5] [--card-n 10]
                           [--only singulation|card]

1. ``--single`` trials of one object, one after the other (``--jobs 1``): wall time per trial
   (config, tree, robot, run; everything but the process start-up), median and p99.
2. The full table: ``main.py trials --n 15 --object all --jobs 2`` as a process, its total
   wall time, and the median and p99 of its trials.

3. The card insertion (``card_insertion.yaml``): ``--card-single`` trials one after the other,
   then the ``--card-n`` trial table with ``--jobs``.

All go through the ``trials`` command exactly as a user runs it, into a temporary folder. The
process's CPU time is printed next to the wall time: on a shared machine the wall time also
holds the waits for a core.
Goals (issue 6): <= 1.5 s per singulation trial; <= 3 minutes for the 150-trial table with
--jobs 2. (issue 12): <= 2 s per card trial; <= 30 s for the 10-trial card table with --jobs 2.

4. ``--executors R``: the same trials on the local process pool (2 processes) and on a local
   Dask cluster of 2 workers, R rounds side by side (pool, cluster, pool, ...): trials per
   second with start-up included, the start-up (time to the first result), and the ratio of
   the cluster's wall time to the pool's (goal, issue 14: <= 1.2).

5. ``--baseline REV [--rounds R]``: REV (a commit, a branch) is checked out into a temporary
   ``git worktree`` (removed afterwards, also on Ctrl-C or SIGTERM) and the same trials (``--tree``,
   ``--object``, ``--n`` per process, ``--seed``) run on REV and on this folder's code, R rounds
   interleaved (the side that goes first alternates), each as ``main.py trials --jobs 1`` run from
   that side's folder. Printed: each side's median and p99 wall time per trial, their ratio
   (this / baseline; goal, issue 25: <= 0.6 for singulation), each round's ratio, the two sides'
   CPU time, of their processes and (the same trials run once more in one process per side and
   round) per trial, start-up excluded: the figure least swayed by the load; and whether the
   outcomes of the same seeds agree. Only figures side by side mean much on a shared machine.
   ``--only card`` compares the card trials (``card_insertion.yaml``; REV must have it, e.g.
   ``--baseline main``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
GOAL_TRIAL_S = 1.5
GOAL_TABLE_S = 180.0
GOAL_CARD_TRIAL_S = 2.0
GOAL_CARD_TABLE_S = 30.0
GOAL_BASELINE_RATIO = 0.6  # issue 25: a singulation trial against 180515e's
GOAL_CARD_TRIAL_25_S = 0.7  # issue 25: one card trial


def pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


LAST_CPU_S = 0.0


def run_command(args: list[str], out: Path, root: Path = ROOT) -> tuple[float, list[dict[str, Any]]]:
    """Run ROOT's ``main.py trials ARGS --out OUT`` from ROOT; (wall seconds, the trials of trials.jsonl)."""
    global LAST_CPU_S
    cmd = [sys.executable, str(root / "main.py"), "trials", *args, "--out", str(out)]
    before = os.times()
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=root, env=_env_for(root), capture_output=True, text=True, check=False)
    wall_s = time.perf_counter() - t0
    after = os.times()
    LAST_CPU_S = after.children_user + after.children_system - before.children_user - before.children_system
    if proc.returncode not in (0, 1):
        sys.exit(f"{' '.join(cmd)} exited {proc.returncode}:\n{proc.stderr[-2000:]}")
    with open(out / "trials.jsonl", encoding="utf-8") as fh:
        return wall_s, [json.loads(line) for line in fh if line.strip()]


def describe(label: str, trials: list[dict[str, Any]], goal_s: float = GOAL_TRIAL_S) -> None:
    walls = [float(t["wall_time_s"]) for t in trials]
    tree = [float(t["tree_time_s"]) for t in trials]
    held = sum(bool(t["held"]) for t in trials)
    verdict = "ok" if statistics.median(walls) <= goal_s else "ABOVE GOAL"
    print(
        f"{label}: {len(trials)} trials, wall per trial median {statistics.median(walls):.3f} s, "
        f"p99 {pct(walls, 0.99):.3f} s, max {max(walls):.3f} s (goal <= {goal_s} s: {verdict}); "
        f"tree time median {statistics.median(tree):.1f} s; held {held}/{len(trials)}"
    )


GOAL_CLUSTER_RATIO = 1.2


def executor_comparison(tree: str, objects: list[str], n: int, rounds: int, seed: int) -> None:
    """Trials per second on the pool and on a local 2-worker Dask cluster, side by side."""
    sys.path.insert(0, str(ROOT))
    from bt_gripper.trials.executor import Cluster, run_series
    from bt_gripper.trials.plan import plan_trials

    specs = plan_trials([(tree, Path(tree).stem)], objects, n, seed)
    runs: dict[str, list[tuple[float, float, list[float]]]] = {"pool": [], "cluster": []}
    for _ in range(rounds):
        for name, kw in (("pool", {"jobs": 2}), ("cluster", {"cluster": Cluster(None, 2)})):
            first: list[float] = []
            t0 = time.perf_counter()

            def seen(spec: Any, result: Any, first: list[float] = first, t0: float = t0) -> None:
                if not first:
                    first.append(time.perf_counter() - t0)

            out = run_series(specs, on_result=seen, **kw)  # type: ignore[arg-type]
            wall_s = time.perf_counter() - t0
            runs[name].append((wall_s, first[0] if first else wall_s, [r.wall_time_s for r in out.results]))
    shown = ", ".join(objects)
    print(f"executors: {len(specs)} trials ({shown} x {n}), {rounds} round(s) each, side by side")
    for name, label in (("pool", "process pool, 2 processes"), ("cluster", "Dask local cluster, 2 workers")):
        walls = [w for w, _, _ in runs[name]]
        starts = [s for _, s, _ in runs[name]]
        per_trial = [t for _, _, ts in runs[name] for t in ts]
        print(
            f"  {label:30s}: {len(specs) / statistics.median(walls):.2f} trials/s "
            f"(wall median {statistics.median(walls):.1f} s, p99 {pct(walls, 0.99):.1f} s; "
            f"first result after {statistics.median(starts):.1f} s; "
            f"per trial median {statistics.median(per_trial):.2f} s, "
            f"p99 {pct(per_trial, 0.99):.2f} s)"
        )
    ratios = [c[0] / p[0] for p, c in zip(runs["pool"], runs["cluster"], strict=True)]
    verdict = "ok" if statistics.median(ratios) <= GOAL_CLUSTER_RATIO else "ABOVE GOAL"
    print(
        f"  cluster / pool wall time: median {statistics.median(ratios):.2f}, per round "
        f"{', '.join(f'{r:.2f}' for r in ratios)} (goal <= {GOAL_CLUSTER_RATIO}: {verdict})"
    )


def _env_for(root: Path) -> dict[str, str]:
    """The environment of a run of ROOT's code: ROOT first on the path, before the venv's editable install."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH", "")])])
    return env


def _check_code_of(root: Path) -> None:
    """Exit unless ROOT's own packages are what a run from ROOT imports (not the installed ones)."""
    probe = "import bt_gripper as b, drivers as d, skills as s; print(b.__file__, d.__file__, s.__file__)"
    proc = subprocess.run(
        [sys.executable, "-c", probe], cwd=root, env=_env_for(root), capture_output=True, text=True,
        check=False,
    )
    files = proc.stdout.split()
    if proc.returncode != 0 or len(files) != 3 or not all(Path(f).is_relative_to(root) for f in files):
        sys.exit(f"bench: a run from {root} does not import its own code: {proc.stdout}{proc.stderr[-500:]}")


@contextmanager
def _worktree(rev: str) -> Iterator[Path]:
    """REV checked out into a temporary detached git worktree, removed afterwards (also on a signal)."""
    tmp = Path(tempfile.mkdtemp(prefix="bench-baseline-"))
    path = tmp / "tree"
    add = subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), rev],
        capture_output=True, text=True, check=False,
    )
    if add.returncode != 0:
        shutil.rmtree(tmp, ignore_errors=True)
        sys.exit(f"bench: cannot check out {rev!r}: {add.stderr.strip()}")
    # SIGTERM unwinds like Ctrl-C, so the worktree is removed either way.
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        yield path
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(path)],
                       capture_output=True, check=False)
        shutil.rmtree(tmp, ignore_errors=True)
        subprocess.run(["git", "-C", str(ROOT), "worktree", "prune"], capture_output=True, check=False)
        signal.signal(signal.SIGTERM, previous)


# The same trials in one process of ROOT's code, each timed by the process's CPU time (a waiting
# process uses none: the figure least swayed by the machine's load). plan_trials and run_trial
# have kept their signatures since the trials command came (issue 6).
_CPU_PROBE = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
from bt_gripper.trials.plan import plan_trials
from bt_gripper.trials.trial import run_trial
tree, obj, n, seed = sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5])
# The card trials as the trials command plans them: the card on the table, the rice bin empty.
card = {"overrides": {"sim.object": "none"}, "sim_object": False} if obj == "card" else {}
spent = []
for spec in plan_trials([(tree, tree.rsplit(".", 1)[0])], [obj], n, seed, **card):
    start = time.process_time()
    run_trial(spec)
    spent.append(time.process_time() - start)
print(json.dumps(spent))
"""


def _cpu_per_trial(root: Path, tree: str, obj: str, n: int, seed: int) -> list[float]:
    """CPU seconds of each of the trials, run in one process of ROOT's code (start-up excluded)."""
    proc = subprocess.run(
        [sys.executable, "-c", _CPU_PROBE, str(root), tree, obj, str(n), str(seed)],
        cwd=root, env=_env_for(root), capture_output=True, text=True, check=False,
    )
    if proc.returncode != 0:
        sys.exit(f"bench: the CPU probe of {root} exited {proc.returncode}:\n{proc.stderr[-2000:]}")
    return [float(v) for v in json.loads(proc.stdout.strip().splitlines()[-1])]


def _outcome(trial: dict[str, Any]) -> tuple[Any, ...]:
    """What a trial ended with (its tick count differs between revisions whose trees differ)."""
    return (trial.get("object"), trial.get("index"), trial.get("outcome"), trial.get("label"))


def baseline_comparison(args: argparse.Namespace) -> None:
    """The same trials on REV and on this code, interleaved round by round, side by side."""
    card = args.only == "card"  # the card trials: their tree, and no --object (the card is the object)
    tree = "card_insertion.yaml" if card else args.tree
    with _worktree(args.baseline) as base, tempfile.TemporaryDirectory() as tmp:
        if not (base / "trees" / tree).is_file():
            sys.exit(f"bench: {args.baseline} has no trees/{tree}")
        sides = {"baseline": base, "this": ROOT}
        for root in sides.values():
            _check_code_of(root)
        common = ["--tree", tree, "--seed", str(args.seed), "--n", str(args.n), "--jobs", "1",
                  *([] if card else ["--object", args.object])]
        what = "card" if card else args.object
        walls: dict[str, list[float]] = {name: [] for name in sides}
        cpu_s: dict[str, float] = dict.fromkeys(sides, 0.0)
        cpu_trial_s: dict[str, list[float]] = {name: [] for name in sides}
        outcomes: dict[str, list[tuple[Any, ...]]] = {name: [] for name in sides}
        round_ratios: list[float] = []
        for r in range(args.rounds):
            order = list(sides) if r % 2 == 0 else list(reversed(sides))
            medians: dict[str, float] = {}
            for name in order:
                _, trials = run_command(common, Path(tmp) / f"{name}-{r}", sides[name])
                cpu_s[name] += LAST_CPU_S
                walls[name] += [float(t["wall_time_s"]) for t in trials]
                medians[name] = statistics.median(float(t["wall_time_s"]) for t in trials)
                if r == 0:
                    outcomes[name] = [_outcome(t) for t in trials]
                cpu_trial_s[name] += _cpu_per_trial(sides[name], tree, what, args.n, args.seed)
            round_ratios.append(medians["this"] / medians["baseline"])
            print(f"  round {r + 1}: baseline {medians['baseline']:.3f} s, this {medians['this']:.3f} s, "
                  f"ratio {round_ratios[-1]:.2f}", flush=True)
        print(f"{tree} on {what}, {args.rounds} round(s) x {args.n} trial(s) per side, "
              f"interleaved, seed {args.seed}:")
        for name, label in (("baseline", f"baseline {args.baseline}"), ("this", f"this ({ROOT.name})")):
            print(f"  {label:24s}: wall per trial median {statistics.median(walls[name]):.3f} s, "
                  f"p99 {pct(walls[name], 0.99):.3f} s ({len(walls[name])} trials)")
        ratio = statistics.median(walls["this"]) / statistics.median(walls["baseline"])
        if card:
            ok = statistics.median(walls["this"]) <= GOAL_CARD_TRIAL_25_S
            goal = f"goal: one card trial <= {GOAL_CARD_TRIAL_25_S} s: {'ok' if ok else 'ABOVE GOAL'}"
        else:
            goal = f"goal <= {GOAL_BASELINE_RATIO}: {'ok' if ratio <= GOAL_BASELINE_RATIO else 'ABOVE GOAL'}"
        print(f"  ratio this / baseline (medians): {ratio:.2f}; per round "
              f"{', '.join(f'{x:.2f}' for x in round_ratios)} ({goal})")
        print(f"  CPU time of the processes (start-up included): baseline {cpu_s['baseline']:.1f} s, "
              f"this {cpu_s['this']:.1f} s, ratio {cpu_s['this'] / max(cpu_s['baseline'], 1e-9):.2f}")
        base_cpu, this_cpu = (statistics.median(cpu_trial_s[n]) for n in ("baseline", "this"))
        print(f"  CPU per trial (in one process, start-up excluded; least swayed by the load): median "
              f"baseline {base_cpu:.3f} s, this {this_cpu:.3f} s, ratio {this_cpu / base_cpu:.2f}")
        same = outcomes["this"] == outcomes["baseline"]
        print("  outcomes of the same seeds (outcome, label): " + ("the same" if same else "DIFFER"))
        if not same:
            for a, b in zip(outcomes["baseline"], outcomes["this"], strict=False):
                if a != b:
                    print(f"    baseline {a} / this {b}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tree", default="singulation.yaml")
    p.add_argument("--object", default="golf_ball", help="object of the single-trial measurement")
    p.add_argument("--single", type=int, default=10, help="trials of the single-trial measurement")
    p.add_argument("--n", type=int, default=None,
                   help="trials per object of the table (default 15); per process of --baseline (default 3)")
    p.add_argument("--jobs", type=int, default=2, help="worker processes of the table")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-table", action="store_true", help="only the single-trial measurements")
    p.add_argument("--card-single", type=int, default=5, help="card trials of the single-trial measurement")
    p.add_argument("--card-n", type=int, default=10, help="card trials of the card table")
    p.add_argument("--only", choices=("singulation", "card"), help="measure only one task")
    p.add_argument(
        "--executors",
        type=int,
        default=0,
        metavar="R",
        help="only the pool vs local Dask cluster comparison, R rounds (trials: --object x --n)",
    )
    p.add_argument("--baseline", metavar="REV", help="compare with REV side by side (see the docstring)")
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds of --baseline")
    args = p.parse_args()
    if args.n is None:
        args.n = 3 if args.baseline else 15
    if args.baseline:
        try:
            baseline_comparison(args)
        except KeyboardInterrupt:
            sys.exit("bench: interrupted (the temporary worktree is removed)")
        return
    if args.executors:
        executor_comparison(args.tree, args.object.split(","), args.n, args.executors, args.seed)
        return
    if args.only != "card":
        singulation(args)
    if args.only != "singulation":
        card(args)


def card(args: argparse.Namespace) -> None:
    common = ["--tree", "card_insertion.yaml", "--seed", str(args.seed)]
    with tempfile.TemporaryDirectory() as tmp:
        single = ["--n", str(args.card_single), "--jobs", "1"]
        wall_s, trials = run_command([*common, *single], Path(tmp) / "single")
        describe("one card trial (sequential)", trials, GOAL_CARD_TRIAL_S)
        print(f"  (the process took {wall_s:.1f} s wall, {LAST_CPU_S:.1f} s CPU, start-up included: "
              f"{LAST_CPU_S / max(1, len(trials)):.2f} s CPU per trial)")
        if args.no_table:
            return
        table = ["--n", str(args.card_n), "--jobs", str(args.jobs)]
        wall_s, trials = run_command([*common, *table], Path(tmp) / "table")
        verdict = "ok" if wall_s <= GOAL_CARD_TABLE_S else "ABOVE GOAL"
        print(f"card table ({len(trials)} trials, --jobs {args.jobs}): {wall_s:.1f} s wall in all, "
              f"{LAST_CPU_S:.1f} s CPU (goal <= {GOAL_CARD_TABLE_S:.0f} s: {verdict})")
        describe("  its trials", trials, GOAL_CARD_TRIAL_S)


def singulation(args: argparse.Namespace) -> None:
    common = ["--tree", args.tree, "--seed", str(args.seed)]
    with tempfile.TemporaryDirectory() as tmp:
        single = ["--n", str(args.single), "--object", args.object, "--jobs", "1"]
        wall_s, trials = run_command([*common, *single], Path(tmp) / "single")
        describe(f"one trial ({args.object}, sequential)", trials)
        print(f"  (the process took {wall_s:.1f} s in all, start-up included)")
        if args.no_table:
            return
        table = ["--n", str(args.n), "--object", "all", "--jobs", str(args.jobs)]
        wall_s, trials = run_command([*common, *table], Path(tmp) / "table")
        verdict = "ok" if wall_s <= GOAL_TABLE_S else "ABOVE GOAL"
        print(
            f"table ({len(trials)} trials, --jobs {args.jobs}): {wall_s:.1f} s wall in all "
            f"(goal <= {GOAL_TABLE_S:.0f} s: {verdict})"
        )
        describe("  its trials", trials)


if __name__ == "__main__":
    main()
