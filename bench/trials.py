"""Trials benchmark: wall time of singulation trials in the simulated cell, one by one and as a table.

    python bench/trials.py [--tree singulation.yaml] [--object golf_ball] [--single 10]
                           [--n 15] [--jobs 2] [--no-table]

1. ``--single`` trials of one object, one after the other (``--jobs 1``): wall time per trial
   (config, tree, robot, run; everything but the process start-up), median and p99.
2. The full table: ``main.py trials --n 15 --object all --jobs 2`` as a process, its total
   wall time, and the median and p99 of its trials.

Both go through the ``trials`` command exactly as a user runs it, into a temporary folder.
Goals (issue 6): <= 1.5 s per trial; <= 3 minutes for the 150-trial table with --jobs 2.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
GOAL_TRIAL_S = 1.5
GOAL_TABLE_S = 180.0


def pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def run_command(args: list[str], out: Path) -> tuple[float, list[dict[str, Any]]]:
    """Run ``main.py trials ARGS --out OUT``; (wall seconds, the trials of trials.jsonl)."""
    cmd = [sys.executable, str(ROOT / "main.py"), "trials", *args, "--out", str(out)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
    wall_s = time.perf_counter() - t0
    if proc.returncode not in (0, 1):
        sys.exit(f"{' '.join(cmd)} exited {proc.returncode}:\n{proc.stderr[-2000:]}")
    with open(out / "trials.jsonl", encoding="utf-8") as fh:
        return wall_s, [json.loads(line) for line in fh if line.strip()]


def describe(label: str, trials: list[dict[str, Any]]) -> None:
    walls = [float(t["wall_time_s"]) for t in trials]
    tree = [float(t["tree_time_s"]) for t in trials]
    held = sum(bool(t["held"]) for t in trials)
    verdict = "ok" if statistics.median(walls) <= GOAL_TRIAL_S else "ABOVE GOAL"
    print(
        f"{label}: {len(trials)} trials, wall per trial median {statistics.median(walls):.3f} s, "
        f"p99 {pct(walls, 0.99):.3f} s, max {max(walls):.3f} s (goal <= {GOAL_TRIAL_S} s: {verdict}); "
        f"tree time median {statistics.median(tree):.1f} s; held {held}/{len(trials)}"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tree", default="singulation.yaml")
    p.add_argument("--object", default="golf_ball", help="object of the single-trial measurement")
    p.add_argument("--single", type=int, default=10, help="trials of the single-trial measurement")
    p.add_argument("--n", type=int, default=15, help="trials per object of the table")
    p.add_argument("--jobs", type=int, default=2, help="worker processes of the table")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-table", action="store_true", help="only the single-trial measurement")
    args = p.parse_args()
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
