"""Engine benchmark: tick overhead of a generated 100-node tree, load+validate time, CLI start-up.

    python bench/engine.py [--ticks 20000]

Prints median and p99 of each figure. Goals (issue 2): tick median <= 200 us, load+validate
<= 50 ms, `python main.py validate` <= 1 s.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bt_gripper.engine.loader import TreeLoader  # noqa: E402
from bt_gripper.engine.records import Recorder  # noqa: E402
from bt_gripper.engine.registry import SkillRegistry  # noqa: E402
from bt_gripper.engine.runner import Runner  # noqa: E402

BRANCHES = 9


def branch(i: int) -> str:
    """Eleven nodes that are all ticked on every tick: conditions, decorators, a running wait."""
    return f"""
      - reactive_sequence:
          name: branch_{i}
          children:
            - check: {{key: cell.ready, equals: true}}
            - check: {{key: cell.level, greater: 0}}
            - inverter: {{child: {{check: {{key: cell.estop, equals: true}}}}}}
            - timeout:
                seconds: 1000
                child:
                  parallel:
                    children:
                      - set: {{key: branch_{i}.tick, value: "{{cell.ready}}"}}
                      - wait: {{seconds: 1000}}
                      - force_success: {{child: {{check: {{key: cell.level, less: 10}}}}}}"""


def tree_text() -> str:
    body = "".join(branch(i) for i in range(BRANCHES))
    return (
        "name: bench\nblackboard: {cell.ready: true, cell.estop: false, cell.level: 3}\nroot:\n"
        "  parallel:\n    name: all\n    children:" + body + "\n"
    )


def pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=20_000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(tree_text(), encoding="utf-8")
        loads = []
        for _ in range(50):
            t0 = time.perf_counter()
            tree = TreeLoader(SkillRegistry(), {}).load(str(path))
            loads.append(time.perf_counter() - t0)
        nodes = sum(1 for _ in tree.iter_nodes())
        runner = Runner(tree, recorder=Recorder())
        runner.setup()
        ticks = []
        for _ in range(args.ticks):
            t0 = time.perf_counter()
            runner.step()
            ticks.append(time.perf_counter() - t0)
        ticked = sum(1 for n in tree.iter_nodes() if n.status.name != "INVALID")
        starts = []
        for _ in range(5):
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, str(ROOT / "main.py"), "validate", str(path)],
                check=True,
                capture_output=True,
                cwd=tmp,
            )
            starts.append(time.perf_counter() - t0)
    print(f"tree: {nodes} nodes, {ticked} active each tick, {args.ticks} ticks")
    print(
        f"tick overhead (runner.step, incl. status diff and events):"
        f" median {statistics.median(ticks) * 1e6:.1f} us, p99 {pct(ticks, 0.99) * 1e6:.1f} us"
        f"  (goal median <= 200 us)"
    )
    print(
        f"load+validate of the file: median {statistics.median(loads) * 1e3:.2f} ms,"
        f" p99 {pct(loads, 0.99) * 1e3:.2f} ms  (goal <= 50 ms)"
    )
    print(
        f"`python main.py validate` wall time: median {statistics.median(starts):.3f} s,"
        f" max {max(starts):.3f} s  (goal <= 1 s)"
    )


if __name__ == "__main__":
    main()
