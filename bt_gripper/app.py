"""Running a tree from the command line: robot, clock, record, the ``--step`` prompt, the report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .clock import VirtualClock, WallClock
from .config import Config, located
from .errors import InputError
from .records import Recorder, new_run_dir
from .runner import EXIT_DEVICE, Runner, RunResult


def make_robot(cfg: Config, now: Any) -> Any:
    """The device bundle of the configured backend (``drivers.make_robot``)."""
    import drivers

    try:
        return drivers.make_robot(cfg.data, now=now)
    except ValueError as exc:  # DeviceConfigError and kin: a bad config value, located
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
    robot = None
    try:
        try:
            robot = make_robot(cfg, clock.now)
            robot.connect()
        except InputError:
            raise
        except Exception as exc:
            device = getattr(exc, "device", None)
            print(f"DEVICE FAULT: {'device ' + str(device) + ': ' if device else ''}{exc}", file=sys.stderr)
            recorder.event("fault", device=device, detail=str(exc))
            if robot is not None:
                _safe_stop_quietly(robot)
            return EXIT_DEVICE
        runner = Runner(
            tree, config=cfg.data, robot=robot, clock=clock, recorder=recorder, max_seconds=args.max_seconds
        )
        result = runner.run(on_tick=_Stepper() if args.step else None)
        recorder.write_json("summary.json", runner.summary())
        _report(result, runner)
        return result.exit_code
    finally:
        recorder.close()
        if robot is not None:
            try:
                robot.close()
            except Exception as exc:
                print(f"warning: closing the devices failed: {exc}", file=sys.stderr)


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
