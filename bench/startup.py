"""Start-up benchmark: how long a person waits before anything happens.

    python bench/startup.py [--rounds 15]

Measured as whole processes, interleaved round by round (so a busy moment of the machine hits
every figure alike), beside a bare ``python -c "import py_trees"`` in the same run:

- ``--help``: ``main.py --help`` from process start to exit (goal, issue 19: <= 0.25 s);
- first tick: ``main.py --tree TREE --no-record --max-seconds 0.001`` from process start to
  exit, for the main job and the card task. The run stops after its first tick, so this is the
  time to the first tick plus one tick and the shutdown: an upper bound (goal: <= 0.5 s).

Prints the median and p99 of each, and each median's ratio to the bare import's.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MAIN = str(ROOT / "main.py")
GOAL_HELP_S = 0.25
GOAL_FIRST_TICK_S = 0.5

CASES: dict[str, list[str]] = {
    "python -c 'import py_trees'": [sys.executable, "-c", "import py_trees"],
    "main.py --help": [sys.executable, MAIN, "--help"],
    "first tick, singulation": [sys.executable, MAIN, "--tree", "singulation.yaml", "--no-record",
                                "--max-seconds", "0.001"],
    "first tick, card_insertion": [sys.executable, MAIN, "--tree", "card_insertion.yaml", "--no-record",
                                   "--max-seconds", "0.001"],
}
GOALS = {"main.py --help": GOAL_HELP_S, "first tick, singulation": GOAL_FIRST_TICK_S,
         "first tick, card_insertion": GOAL_FIRST_TICK_S}


def timed(command: list[str]) -> float:
    start = time.perf_counter()
    proc = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    took = time.perf_counter() - start
    if proc.returncode not in (0, 1):  # a run stopped at --max-seconds ends with status 1
        raise SystemExit(f"{' '.join(command)} failed ({proc.returncode}):\n{proc.stderr}")
    return took


def pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=15, help="runs of each command (interleaved)")
    args = parser.parse_args()
    for command in CASES.values():  # warm the file cache once
        timed(command)
    times: dict[str, list[float]] = {name: [] for name in CASES}
    for _ in range(args.rounds):
        for name, command in CASES.items():
            times[name].append(timed(command))
    base = statistics.median(times["python -c 'import py_trees'"])
    print(f"{'':30s} {'median':>8s} {'p99':>8s} {'x import':>9s}  goal")
    for name, values in times.items():
        median = statistics.median(values)
        goal = GOALS.get(name)
        verdict = "" if goal is None else f"<= {goal:.2f} s {'met' if median <= goal else 'NOT MET'}"
        print(f"{name:30s} {median:7.3f}s {pct(values, 0.99):7.3f}s {median / base:8.1f}x  {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
