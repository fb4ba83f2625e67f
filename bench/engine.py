"""Engine benchmark: our tick against a bare py_trees tree of the same shape, load+validate, start-up.

    python bench/engine.py [--ticks 20000]

1. The tick of a generated 100-node tree (every node active every tick) through our runner
   (``Runner.step``: clock, ``BehaviourTree.tick``, blackboard clients and activity stream,
   status changes and events), and side by side, interleaved in the same run, a bare
   ``py_trees.trees.BehaviourTree`` of the same shape built from py_trees' own behaviours.
   Median and p99 of each, and the ratio of the medians. Goal (issue 9): ours <= 1.10 x bare.
2. Load+validate of the file (goal <= 50 ms) and ``python main.py validate`` (goal <= 1 s).
"""

from __future__ import annotations

import argparse
import itertools
import operator
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import py_trees  # noqa: E402
from py_trees import behaviours, common, composites, decorators  # noqa: E402
from py_trees.blackboard import Blackboard as PyTreesBlackboard  # noqa: E402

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


def _check(name: str, key: str, value: object, op: object) -> behaviours.CheckBlackboardVariableValue:
    return behaviours.CheckBlackboardVariableValue(
        name=name, check=common.ComparisonExpression(variable=key, value=value, operator=op)
    )


def bare_tree() -> py_trees.trees.BehaviourTree:
    """The same shape from py_trees' own behaviours (py_trees keys: no dots, which it splits)."""
    branches = []
    for i in range(BRANCHES):
        work = composites.Parallel(
            name="parallel",
            policy=common.ParallelPolicy.SuccessOnAll(synchronise=True),
            children=[
                behaviours.SetBlackboardVariable(
                    name="set", variable_name=f"branch_{i}_tick", variable_value=True, overwrite=True
                ),
                py_trees.timers.Timer(name="wait", duration=1000.0),
                decorators.FailureIsSuccess(
                    name="force_success", child=_check("check", "cell_level", 10, operator.lt)
                ),
            ],
        )
        branches.append(
            composites.Sequence(
                name=f"branch_{i}",
                memory=False,
                children=[
                    _check("check", "cell_ready", True, operator.eq),
                    _check("check", "cell_level", 0, operator.gt),
                    decorators.Inverter(
                        name="inverter", child=_check("check", "cell_estop", True, operator.eq)
                    ),
                    decorators.Timeout(name="timeout", child=work, duration=1000.0),
                ],
            )
        )
    root = composites.Parallel(
        name="all", policy=common.ParallelPolicy.SuccessOnAll(synchronise=True), children=branches
    )
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup()
    return tree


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
        # Both trees share py_trees' (global) blackboard under different keys; the activity
        # stream, which our runner records from, is on only while ours ticks (a bare py_trees
        # user has it off).
        stream = PyTreesBlackboard.activity_stream
        bare = bare_tree()
        bare_nodes = sum(1 for _ in bare.root.iterate())
        for key, value in (("cell_ready", True), ("cell_estop", False), ("cell_level", 3)):
            PyTreesBlackboard.storage["/" + key] = value
        ours, base = [], []

        def tick_ours() -> None:
            PyTreesBlackboard.activity_stream = stream
            t0 = time.perf_counter()
            runner.step()
            ours.append(time.perf_counter() - t0)

        def tick_bare() -> None:
            PyTreesBlackboard.activity_stream = None
            t0 = time.perf_counter()
            bare.tick()
            base.append(time.perf_counter() - t0)

        # Interleaved, so that load on the machine hits both alike, and in alternating order, so
        # that neither always runs with the caches the other left.
        for n in range(args.ticks):
            first, second = (tick_ours, tick_bare) if n % 2 == 0 else (tick_bare, tick_ours)
            first()
            second()
        PyTreesBlackboard.activity_stream = stream
        ticked = sum(1 for n in tree.iter_nodes() if n.status.name != "INVALID")
        bare_ticked = sum(1 for n in bare.root.iterate() if n.status.name != "INVALID")
        events = len(runner.recorder.events)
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
    print(
        f"tree: {nodes} nodes, {ticked} active each tick; bare py_trees tree: {bare_nodes} nodes,"
        f" {bare_ticked} active; {args.ticks} ticks each, interleaved ({events} recent events kept)"
    )
    ratio = statistics.median(ours) / statistics.median(base)
    print(
        f"our tick (runner.step, incl. handlers, visitor, clients, events):"
        f" median {statistics.median(ours) * 1e6:.1f} us, p99 {pct(ours, 0.99) * 1e6:.1f} us"
    )
    print(
        f"bare py_trees BehaviourTree.tick:"
        f" median {statistics.median(base) * 1e6:.1f} us, p99 {pct(base, 0.99) * 1e6:.1f} us"
    )
    print(f"ratio of medians: {ratio:.3f}  (goal <= 1.10)")
    print(
        f"load+validate of the file: median {statistics.median(loads) * 1e3:.2f} ms,"
        f" p99 {pct(loads, 0.99) * 1e3:.2f} ms  (goal <= 50 ms)"
    )
    print(
        f"`python main.py validate` wall time: median {statistics.median(starts):.3f} s,"
        f" max {max(starts):.3f} s  (goal <= 1 s)"
    )
    bench_monitor()  # issue 13: the monitor's tick cost and jitter (function below)



# -- monitor overhead (issue 13; self-contained: bench_monitor and its helpers) ---------------
_CLIENT = """
import asyncio, sys, websockets
async def read():
    async with websockets.connect(f"ws://127.0.0.1:{sys.argv[1]}/ws", max_size=None) as ws:
        async for _ in ws:
            pass
asyncio.run(read())
"""


def _ws_client(port: int) -> subprocess.Popen[bytes]:
    """A page's websocket in another process (as a browser is), reading all the monitor sends."""
    return subprocess.Popen([sys.executable, "-c", _CLIENT, str(port)], stderr=subprocess.DEVNULL)


def _monitored(runner: Any, tree: Any, config: dict[str, Any], on: bool) -> tuple[Any, Any, Any]:
    """(on_tick, closer, client process) of a run with the monitor on (page connected) or off."""
    from bt_gripper.monitor import RunHooks

    if not on:
        return None, lambda: None, None
    quiet = open(os.devnull, "w")  # noqa: SIM115  (the URL line)
    hooks = RunHooks(runner.recorder, None, config, tree, monitor_port=0, speed=None, out=quiet)
    client = _ws_client(hooks.server.port)
    time.sleep(0.5)

    def close() -> None:
        hooks.close()
        client.terminate()
        client.wait(5)

    return hooks.on_tick, close, client


def _sim_runner(clock: Any) -> tuple[Any, Any, dict[str, Any]]:
    import drivers
    from bt_gripper.engine.config import load_config
    from bt_gripper.engine.registry import builtin_registry

    cfg = load_config(None, [], {"seed": 7}).data
    tree = TreeLoader(builtin_registry(), cfg).load("singulation")
    robot = drivers.make_robot(cfg, now=clock.now)
    robot.connect()
    return Runner(tree, config=cfg, robot=robot, clock=clock, recorder=Recorder()), tree, cfg


def bench_monitor(ticks: int = 1500, jitter_ticks: int = 120, jitter_blocks: int = 4) -> None:
    """The monitor's cost on the tick thread, side by side with the monitor off (same run).

    1. The simulated singulation on the virtual clock: the median time of what the monitor adds
       after each tick (its ``on_tick``: the snapshot hand-over; pacing off), and the median of
       step + on_tick against step alone, with a page connected to the server.
    2. Tick jitter of the 100-node tree at 60 Hz on the wall clock, monitor off and on.
    """
    from bt_gripper.engine.clock import VirtualClock, WallClock
    from bt_gripper.monitor import server_available

    if not server_available():
        print("monitor: skipped (pip install -e '.[monitor]')")
        return
    added: list[float] = []
    step_s: dict[bool, list[float]] = {False: [], True: []}
    for on in (False, True, False, True):
        runner, tree, cfg = _sim_runner(VirtualClock())
        on_tick, close, _ = _monitored(runner, tree, cfg, on)
        runner.setup()
        for _ in range(ticks // 2):
            t0 = time.perf_counter()
            runner.step()
            t1 = time.perf_counter()
            if on_tick is not None:
                on_tick(runner)
                added.append(time.perf_counter() - t1)
            step_s[on].append(time.perf_counter() - t0)
        runner.finish()
        runner.robot.close()
        close()
    print(
        f"monitor on_tick (snapshot hand-over), singulation on the sim:"
        f" median {statistics.median(added) * 1e6:.1f} us,"
        f" p99 {pct(added, 0.99) * 1e6:.1f} us  (goal median <= 20 us)"
    )
    off, on_ = statistics.median(step_s[False]), statistics.median(step_s[True])
    print(
        f"tick incl. monitor: median {on_ * 1e6:.1f} us on vs {off * 1e6:.1f} us off"
        f" (+{(on_ - off) * 1e6:.1f} us, ratio {on_ / off:.2f})"
    )
    dev: dict[bool, list[float]] = {False: [], True: []}
    block_medians: dict[bool, list[float]] = {False: [], True: []}
    overruns = {False: 0, True: 0}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(tree_text(), encoding="utf-8")
        # interleaved blocks, so that the machine's changing load hits both alike
        for on in (False, True) * jitter_blocks:
            tree = TreeLoader(SkillRegistry(), {}).load(str(path))
            runner = Runner(tree, recorder=Recorder(), clock=WallClock())
            on_tick, close, _ = _monitored(runner, tree, {}, on)
            starts: list[float] = []

            def mark(r: Any, on_tick: Any = on_tick, starts: list[float] = starts) -> None:
                starts.append(r.recorder.time_s)  # when this tick started, on the wall clock
                if on_tick is not None:
                    on_tick(r)
                if len(starts) >= jitter_ticks:
                    r.request_stop("bench done")

            runner.run(on_tick=mark)
            close()
            block = [abs((b - a) - 1 / 60) for a, b in itertools.pairwise(starts)]
            dev[on] += block
            block_medians[on].append(statistics.median(block))
            overruns[on] += runner.overruns
    for on in (False, True):
        lo, hi = min(block_medians[on]), max(block_medians[on])
        print(
            f"60 Hz wall clock, monitor {'on ' if on else 'off'}: tick start deviation median"
            f" {statistics.median(dev[on]) * 1e6:.0f} us (blocks {lo * 1e6:.0f}-{hi * 1e6:.0f}),"
            f" p99 {pct(dev[on], 0.99) * 1e6:.0f} us, overruns {overruns[on]} in {len(dev[on])} ticks"
        )

if __name__ == "__main__":
    main()
