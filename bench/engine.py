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
import gc
import itertools
import operator
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import py_trees  # noqa: E402
from py_trees import behaviours, common, composites, decorators  # noqa: E402
from py_trees.blackboard import Blackboard as PyTreesBlackboard  # noqa: E402

from bt_gripper.engine.loader import TreeLoader  # noqa: E402
from bt_gripper.engine.records import Recorder  # noqa: E402
from bt_gripper.engine.registry import Registry  # noqa: E402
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
    parser.add_argument("--monitor-only", action="store_true", help="only the monitor's figures (issue 13)")
    args = parser.parse_args()
    if args.monitor_only:
        bench_monitor()
        return
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(tree_text(), encoding="utf-8")
        loads = []
        for _ in range(50):
            t0 = time.perf_counter()
            tree = TreeLoader(Registry(), {}).load(str(path))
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
WARM_UP_TICKS = 30
_CLIENT = """
import asyncio, sys, websockets
async def read():
    async with websockets.connect(f"ws://127.0.0.1:{sys.argv[1]}/ws", max_size=None) as ws:
        print("connected", flush=True)
        async for _ in ws:
            pass
asyncio.run(read())
"""


def _ws_client(port: int) -> subprocess.Popen[bytes]:
    """A page's websocket in another process (as a browser is), reading all the monitor sends."""
    client = subprocess.Popen(
        [sys.executable, "-c", _CLIENT, str(port)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL
    )
    assert client.stdout is not None
    client.stdout.readline()  # connected: its start-up is over before the ticks are timed
    return client


def _monitored(recorder: Any, tree: Any, config: dict[str, Any], on: bool) -> tuple[Any, Any]:
    """(hooks, closer) of a run with the monitor on (a page connected) or off (None)."""
    from bt_gripper.monitor import RunHooks

    if not on:
        return None, lambda: None
    quiet = open(os.devnull, "w")  # noqa: SIM115  (the URL line)
    hooks = RunHooks(recorder, None, config, tree, monitor_port=0, speed=None, out=quiet)
    client = _ws_client(hooks.server.port)
    time.sleep(0.3)

    def close() -> None:
        hooks.close()
        client.terminate()
        client.wait(5)

    return hooks, close


def _sim_tree() -> tuple[Any, dict[str, Any]]:
    from bt_gripper.engine.config import load_config
    from bt_gripper.engine.registry import builtin_registry

    cfg = load_config(None, [], {"seed": 7}).data
    return TreeLoader(builtin_registry(), cfg).load("singulation"), cfg


def _sim_runner(tree: Any, cfg: dict[str, Any], recorder: Any, clock: Any) -> Any:
    """The simulated cell's runner (made after the monitor started: a wall clock starts now)."""
    import drivers

    robot = drivers.make_robot(cfg, now=clock.now)
    robot.connect()
    return Runner(tree, config=cfg, robot=robot, clock=clock, recorder=recorder)


def _wall_block(
    load: Callable[[], tuple[Any, dict[str, Any]]],
    make: Callable[[Any, dict[str, Any], Any, Any], Any],
    on: bool,
    ticks: int,
    computes: list[float],
) -> tuple[list[float], list[float], int, int]:
    """One run on the wall clock for ``ticks`` ticks after :data:`WARM_UP_TICKS`: (tick start
    deviations from the period, on_tick times, overruns, monitor ticks dropped); the ticks'
    compute times are appended to ``computes``."""
    from bt_gripper.engine.clock import WallClock

    tree, cfg = load()
    recorder = Recorder()
    hooks, close = _monitored(recorder, tree, cfg, on)
    runner = make(tree, cfg, recorder, WallClock())
    starts: list[float] = []
    added: list[float] = []
    overruns_before = [0]

    def mark(r: Any) -> None:
        starts.append(r.recorder.time_s)  # when this tick started, on the wall clock
        if hooks is not None:
            t0 = time.perf_counter()
            hooks.on_tick(r)
            added.append(time.perf_counter() - t0)
        if r.ticks == WARM_UP_TICKS:  # the first ticks (first renders, caches) are late alike
            overruns_before[0] = r.overruns
            starts.clear()
            added.clear()
        if len(starts) >= ticks:
            r.request_stop("bench done")

    gc.collect()  # each block starts with the same garbage: none
    runner.run(on_tick=mark)
    dropped = hooks.server.dropped_ticks if hooks is not None else 0
    close()
    if getattr(runner, "robot", None) is not None:
        runner.robot.close()
    period = 1.0 / float(tree.rate_hz)
    deviations = [abs((b - a) - period) for a, b in itertools.pairwise(starts)]
    computes.extend(runner.tick_s[WARM_UP_TICKS:])  # every tick's, in a run this short
    return deviations, added, runner.overruns - overruns_before[0], dropped


def _unchanged(off: list[float], on: list[float], overruns_off: int, overruns_on: int) -> tuple[bool, str]:
    """The rule "tick jitter is unchanged" is judged by (printed with the verdict)."""
    p99_off, p99_on = pct(off, 0.99), pct(on, 0.99)
    med_off, med_on = statistics.median(off), statistics.median(on)
    ok = (
        p99_on <= max(2 * p99_off, p99_off + 0.5e-3)
        and med_on <= max(2 * med_off, med_off + 0.1e-3)
        and overruns_on <= overruns_off
    )
    return ok, (
        "p99 on <= max(2 x off, off + 0.5 ms), median on <= max(2 x off, off + 0.1 ms),"
        " overruns on <= off"
    )


def bench_monitor(ticks: int = 1500, jitter_ticks: int = 150, jitter_blocks: int = 4) -> bool:
    """The monitor's cost in the run's process, side by side with the monitor off (same run).

    1. The simulated singulation on the virtual clock (pacing off, a page connected): the
       median time of what the monitor adds after each tick (its ``on_tick``: the snapshot and
       the hand-over), and step + on_tick against step alone.
    2. Tick jitter at 60 Hz on the wall clock, in interleaved blocks with the monitor off and
       on: the 100-node bench tree, and the simulated singulation (tactile frames, contact
       masks and JPEG for the page, from 1.9 s on). Returns whether every verdict passed.
    """
    from bt_gripper.engine.clock import VirtualClock
    from bt_gripper.monitor import server_available

    if not server_available():
        print("monitor: skipped (pip install -e '.[monitor]')")
        return True
    added: list[float] = []
    step_s: dict[bool, list[float]] = {False: [], True: []}
    dropped = 0
    for on in (False, True, False, True):
        tree, cfg = _sim_tree()
        recorder = Recorder()
        hooks, close = _monitored(recorder, tree, cfg, on)
        on_tick = hooks.on_tick if hooks is not None else None
        runner = _sim_runner(tree, cfg, recorder, VirtualClock())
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
        if hooks is not None:
            dropped += hooks.server.dropped_ticks
        close()
    print(
        f"monitor on_tick (snapshot + hand-over), singulation on the virtual clock, {len(added)} ticks:"
        f" median {statistics.median(added) * 1e6:.1f} us, mean {statistics.fmean(added) * 1e6:.1f} us,"
        f" p99 {pct(added, 0.99) * 1e6:.1f} us  (goal median <= 20 us; {dropped} ticks dropped: the"
        f" ticks come back to back here, far faster than 60 Hz)"
    )
    off, on_ = statistics.median(step_s[False]), statistics.median(step_s[True])
    print(
        f"tick incl. monitor: median {on_ * 1e6:.1f} us on vs {off * 1e6:.1f} us off"
        f" (+{(on_ - off) * 1e6:.1f} us, ratio {on_ / off:.2f})"
    )
    all_ok = True
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(tree_text(), encoding="utf-8")

        def bench_tree() -> tuple[Any, dict[str, Any]]:
            return TreeLoader(Registry(), {}).load(str(path)), {}

        def bench_runner(tree: Any, cfg: dict[str, Any], recorder: Any, clock: Any) -> Any:
            return Runner(tree, recorder=recorder, clock=clock)

        workloads = (
            ("100-node tree", bench_tree, bench_runner, jitter_ticks, jitter_blocks),
            ("singulation on the sim", _sim_tree, _sim_runner, 6 * 60, 2),
        )
        for name, load, make, n, blocks in workloads:
            dev: dict[bool, list[float]] = {False: [], True: []}
            block_p99: dict[bool, list[float]] = {False: [], True: []}
            overruns = {False: 0, True: 0}
            wall_added: list[float] = []
            wall_dropped = 0
            computes: dict[bool, list[float]] = {False: [], True: []}
            for on in (False, True) * blocks:  # interleaved: the machine's load hits both alike
                d, a, o, dr = _wall_block(load, make, on, n, computes[on])
                dev[on] += d
                block_p99[on].append(pct(d, 0.99))
                overruns[on] += o
                wall_added += a
                wall_dropped += dr
            for on in (False, True):
                lo, hi = min(block_p99[on]) * 1e6, max(block_p99[on]) * 1e6
                med, p99 = statistics.median(dev[on]) * 1e6, pct(dev[on], 0.99) * 1e6
                print(
                    f"60 Hz wall clock, {name}, monitor {'on ' if on else 'off'}: tick start deviation"
                    f" median {med:.0f} us, p99 {p99:.0f} us (blocks {lo:.0f}-{hi:.0f}),"
                    f" overruns {overruns[on]} in {len(dev[on])} ticks"
                )
            med, mean = statistics.median(wall_added) * 1e6, statistics.fmean(wall_added) * 1e6
            c_off, c_on = (statistics.median(computes[on]) * 1e6 for on in (False, True))
            print(
                f"  on_tick at 60 Hz: median {med:.1f} us, mean {mean:.1f} us,"
                f" p99 {pct(wall_added, 0.99) * 1e6:.1f} us, max {max(wall_added) * 1e6:.0f} us;"
                f" {wall_dropped} ticks dropped (the tick itself, for scale: median {c_off:.0f} us off,"
                f" {c_on:.0f} us on; after a sleep a tick runs on cold caches)"
            )
            ok, rule = _unchanged(dev[False], dev[True], overruns[False], overruns[True])
            all_ok = all_ok and ok
            print(f"  jitter unchanged: {'PASS' if ok else 'FAIL'}  ({rule})")
    return all_ok


if __name__ == "__main__":
    main()
