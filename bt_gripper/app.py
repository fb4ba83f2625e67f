"""Running a tree from the command line: robot, clock, record, the ``--step`` prompt, the report."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .engine.clock import VirtualClock, WallClock
from .engine.config import Config, located
from .engine.context import FailureReport, describe_exception
from .engine.loader import LoadedTree
from .engine.records import Recorder, new_run_dir
from .engine.runner import EXIT_DEVICE, Runner, RunResult
from .errors import InputError


def make_robot(cfg: Config, now: Any) -> Any:
    """The device bundle of the configured backend (``drivers.make_robot``)."""
    import drivers

    try:
        return drivers.make_robot(cfg.data, now=now)
    except ValueError as exc:  # ConfigFieldError and kin: a bad config value, located
        if getattr(exc, "key", None):
            raise located(cfg, exc) from None
        raise


def _run_dir(args: argparse.Namespace, cfg: Config, tree_name: str) -> Path | None:
    if args.no_record:
        return None
    if args.record:
        path = Path(args.record)
        if (path / "events.jsonl").exists():
            raise InputError(
                [
                    cfg.locate("records").error(
                        f"--record {path}: that folder already holds a run record; choose another"
                    )
                ]
            )
        path.mkdir(parents=True, exist_ok=True)
        return path
    return new_run_dir(Path((cfg.data.get("records") or {}).get("dir", "runs")), tree_name)


class _Stepper:
    """The ``--step`` prompt after each tick: Enter = one tick, ``c`` = continue, ``q`` = halt."""

    def __init__(self) -> None:
        self.stepping = True

    def __call__(self, runner: Runner) -> None:
        if not self.stepping:
            return
        import py_trees

        print(py_trees.display.unicode_tree(runner.root, show_status=True))
        print(f"tick {runner.ticks - 1}  t = {runner.clock.now():.3f} s")
        try:
            answer = input("[Enter] tick  [c] continue  [q] halt > ").strip().lower()
        except EOFError:
            answer = "q"
        if answer == "c":
            self.stepping = False
        elif answer == "q":
            runner.request_stop("interrupted at the --step prompt")


@dataclass
class Execution:
    """What :func:`execute` gives back: the result, and the runner (None if connecting failed)."""

    result: RunResult
    runner: Runner | None
    connect_error: str | None = None


def execute(
    tree: LoadedTree,
    cfg: Config,
    *,
    clock: Any,
    recorder: Recorder,
    max_seconds: float | None = None,
    on_tick: Callable[[Runner], None] | None = None,
) -> Execution:
    """Build and connect the configured robot, run ``tree`` on it, close it.

    The one place that runs a tree on a robot (the run command and the trials use it). A device
    that cannot connect gives outcome ``device_fault`` without ticking; devices are closed on
    every path.
    """
    robot = None
    try:
        try:
            robot = make_robot(cfg, clock.now)
            robot.connect()
        except InputError:
            raise
        except Exception as exc:
            device = getattr(exc, "device", None)
            detail = describe_exception(exc)
            recorder.event("fault", device=device, fault="connect", detail=detail)
            if robot is not None:
                _safe_stop_quietly(robot)
            report = FailureReport(
                node="<connect>",
                reason=detail,
                tick=0,
                time_s=0.0,
                device=str(device) if device else None,
                exception=type(exc).__name__,
            )
            result = RunResult(
                outcome="device_fault",
                exit_code=EXIT_DEVICE,
                ticks=0,
                tree_time_s=0.0,
                wall_time_s=0.0,
                failure=report,
            )
            return Execution(result, None, detail)
        runner = Runner(
            tree, config=cfg.data, robot=robot, clock=clock, recorder=recorder, max_seconds=max_seconds
        )
        result = runner.run(on_tick=on_tick)
        recorder.write_json("summary.json", runner.summary())
        return Execution(result, runner)
    finally:
        recorder.flush()
        if robot is not None:
            try:
                robot.close()
            except Exception as exc:
                print(f"warning: closing the devices failed: {exc}", file=sys.stderr)


def run_tree(args: argparse.Namespace, cfg: Config) -> int:
    """``main.py --tree TREE``: load, connect, run, record, report; returns the exit status."""
    from .cli import _loader

    tree = _loader(cfg).load(args.tree)
    backend = cfg.data.get("backend", "sim")
    clock: Any = WallClock() if (args.realtime or backend == "real") else VirtualClock()
    run_dir = _run_dir(args, cfg, tree.name)
    recorder = Recorder(run_dir)
    print(
        f"bt-gripper: running '{tree.name}' ({tree.file}) on the {backend} backend at {tree.rate_hz:g} Hz"
        + (f", record {run_dir}" if run_dir else "")
    )
    if run_dir is not None:
        recorder.write_text("tree.yaml", tree.resolved_text())
        recorder.write_yaml("config.yaml", cfg.data)
    # -- monitor and record extras (issue 13; bt_gripper/monitor) --
    from .monitor import RunHooks

    stepper = _Stepper() if args.step else None
    hooks = RunHooks.from_args(args, cfg.data, tree, recorder, run_dir, then=stepper)
    clock = hooks.clock(clock)
    # -- end monitor --
    try:
        done = execute(
            tree,
            cfg,
            clock=clock,
            recorder=recorder,
            max_seconds=args.max_seconds,
            on_tick=hooks.on_tick,
        )
    finally:
        hooks.close()
        recorder.close()
    if done.runner is None:
        failure = done.result.failure
        device = failure.device if failure else None
        print(
            f"DEVICE FAULT: {'device ' + device + ': ' if device else ''}{done.connect_error}",
            file=sys.stderr,
        )
        return done.result.exit_code
    _report(done.result, done.runner)
    return done.result.exit_code


def _safe_stop_quietly(robot: Any) -> None:
    try:
        robot.safe_stop()
    except Exception as exc:
        print(f"warning: safe stop failed: {exc}", file=sys.stderr)


def _report(result: RunResult, runner: Runner) -> None:
    """What ran and how it ended, for a person; the failing node and reason in one line."""
    stats = (
        f"{result.ticks} ticks, {result.tree_time_s:.2f} s tree time, {result.wall_time_s:.2f} s wall, "
        f"tick median {result.tick_ms.get('median', 0):.3f} ms"
    )
    if result.overruns:
        stats += f", {result.overruns} overrun(s)"
    word = {
        "success": "SUCCESS",
        "failure": "FAILURE",
        "device_fault": "DEVICE FAULT",
        "interrupted": "INTERRUPTED",
        "max_seconds": "STOPPED",
    }.get(result.outcome, result.outcome.upper())
    print(f"{word} ({stats})")
    if result.failure is not None:
        print(f"  {result.failure.one_line()}", file=sys.stderr if not result.succeeded else sys.stdout)
    elif runner.stop_reason and not result.succeeded:
        print(f"  {runner.stop_reason}")
    if result.safe_stop_error:
        print(f"  safe stop failed: {result.safe_stop_error}", file=sys.stderr)
    results = {k: v for k, v in runner.blackboard.snapshot().items() if k.startswith("result.")}
    for key, value in results.items():
        print(f"  {key} = {value}")
