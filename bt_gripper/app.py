"""Running a tree from the command line: robot, clock, record, the ``--step`` prompt, the report."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .compose import build_robot, make_robot, make_runner, tree_loader
from .engine.clock import VirtualClock, WallClock
from .engine.config import Config
from .engine.context import FailureReport, describe_exception
from .engine.harness import DryRun
from .engine.loader import LoadedTree
from .engine.records import Recorder, new_run_dir
from .engine.runner import EXIT_DEVICE, Runner, RunResult
from .errors import InputError
from .interrupts import Interrupted, exit_status, raising, signal_of


def dry_run(tree: LoadedTree, config: dict[str, Any], **kwargs: Any) -> DryRun:
    """A :class:`DryRun` of ``tree`` against the robot the config describes (the simulated cell
    by default), built on the run's virtual clock and connected."""
    from .engine.config import settings_of

    clock = VirtualClock()
    settings = settings_of(config)
    robot = build_robot(settings, clock.now)
    robot.connect()
    return DryRun(tree, config=config, settings=settings, robot=robot, clock=clock, **kwargs)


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
    return new_run_dir(Path(cfg.settings.records.dir), tree_name)


STEP_PROMPT = "[Enter] tick  [n N]  [until PATH]  [c] continue  [q] halt > "
STEP_HELP = "Enter: one tick; n N: N ticks; until PATH: until that node changes; c: continue; q: halt"


def parse_step(answer: str) -> tuple[str, Any]:
    """One answer at the ``--step`` prompt: ``("tick", n)``, ``("until", path)``, ``("continue",
    None)``, ``("halt", None)``, or ``("help", why)`` for anything else."""
    words = answer.strip().split()
    if not words:
        return "tick", 1
    key, rest = words[0].lower(), words[1:]
    if key == "c" and not rest:
        return "continue", None
    if key == "q" and not rest:
        return "halt", None
    if key == "n" and len(rest) == 1 and rest[0].isdigit() and int(rest[0]) >= 1:
        return "tick", int(rest[0])
    if key == "until" and len(rest) == 1:
        return "until", rest[0]
    return "help", f"not understood: {answer.strip()!r}"


class _Stepper:
    """The ``--step`` prompt after each tick; prints the whole tree once, then only what changed.

    The changes are the tick's ``status`` events from the record (the runner's visitor), not a
    poll of the nodes.
    """

    def __init__(self, ask: Callable[[str], str] | None = None) -> None:
        self.ask = ask or (lambda prompt: input(prompt))
        self.stepping = True
        self.shown_tree = False
        self.ticks_left = 0  # more ticks to run before the next prompt
        self.until: str | None = None  # run until this node's status changes

    def __call__(self, runner: Runner) -> None:
        if not self.stepping:
            return
        tick = runner.ticks - 1
        changes = [e for e in runner.recorder.events if e.get("kind") == "status" and e.get("tick") == tick]
        if self.until is not None:
            if not any(e["node"] == self.until or e["node"].endswith("/" + self.until) for e in changes):
                return
            self.until = None
        elif self.ticks_left > 0:
            self.ticks_left -= 1
            if self.ticks_left > 0:
                return
        if not self.shown_tree:
            import py_trees

            print(py_trees.display.unicode_tree(runner.root, show_status=True))
            self.shown_tree = True
        else:
            for e in changes:
                msg = f"  ({e['msg']})" if e.get("msg") else ""
                print(f"  {e['node']}: {e['old']} -> {e['new']}{msg}")
        print(f"tick {tick}  t = {runner.clock.now():.3f} s")
        while True:
            try:
                action, arg = parse_step(self.ask(STEP_PROMPT))
            except EOFError:
                action, arg = "halt", None
            if action != "help":
                break
            print(f"{arg}; {STEP_HELP}")
        if action == "continue":
            self.stepping = False
        elif action == "halt":
            runner.request_stop("interrupted at the --step prompt")
        elif action == "until":
            try:
                runner.tree.find(arg)
            except KeyError as exc:
                print(f"until: {exc.args[0]}; stepping one tick")
            else:
                self.until = arg
        else:
            self.ticks_left = arg


@dataclass
class Execution:
    """What :func:`execute` gives back: the result, and the runner (None if it never ran).

    ``connect_error`` says why connecting failed (a device fault, or a signal).
    """

    result: RunResult
    runner: Runner | None
    connect_error: str | None = None


def _interrupted(
    recorder: Recorder, tree: str, file: str, phase: str, signum: int, *, safe_stopped: bool = False
) -> RunResult:
    """Record a run that a signal ended before it ticked: the end event and its summary."""
    reason = f"interrupted by {signal.Signals(signum).name} while {phase}"
    code = exit_status(signum)
    recorder.event("end", outcome="interrupted", reason=reason)
    recorder.write_json(
        "summary.json",
        {
            "tree": tree,
            "file": file,
            "outcome": "interrupted",
            "exit_code": code,
            "reason": reason,
            "failure": None,
            "phase": phase,
            "ticks": 0,
            "safe_stop": safe_stopped,
        },
    )
    recorder.flush()
    return RunResult(outcome="interrupted", exit_code=code, ticks=0, tree_time_s=0.0, wall_time_s=0.0)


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
    that cannot connect gives outcome ``device_fault`` without ticking; a signal while
    connecting gives ``interrupted`` after a safe stop of what is connected; devices are closed
    on every path.
    """
    robot = None
    try:
        try:
            robot = make_robot(cfg, clock.now)
            robot.connect()
        except InputError:
            raise
        except (Interrupted, KeyboardInterrupt) as exc:
            stopped = False
            if robot is not None:
                stopped = _safe_stop_quietly(robot)
                recorder.event("safe_stop", **({} if stopped else {"error": "safe stop failed"}))
            signum = signal_of(exc)
            result = _interrupted(recorder, tree.name, tree.file, "connecting", signum, safe_stopped=stopped)
            return Execution(result, None, f"interrupted by {signal.Signals(signum).name} while connecting")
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
        runner = make_runner(tree, cfg, robot=robot, clock=clock, recorder=recorder, max_seconds=max_seconds)
        result = runner.run(on_tick=on_tick)
        recorder.write_json("summary.json", runner.summary())
        return Execution(result, runner)
    finally:
        recorder.flush()
        if robot is not None:
            _close(robot)


def _close(robot: Any) -> None:
    try:
        robot.close()
    except Exception as exc:
        print(f"warning: closing the devices failed: {exc}", file=sys.stderr)


def run_tree(args: argparse.Namespace, cfg: Config) -> int:
    """``main.py --tree TREE``: load, connect, run, record, report; returns the exit status.

    SIGINT and SIGTERM end it in every phase with exit status 130 and 143: while loading or
    connecting with a record of that outcome (and a safe stop of what is connected), while
    ticking at the end of the tick (halt, safe stop, record), while shutting down at once.
    """
    if args.record and not args.no_record:
        _check_record_dir(args.record)
    with raising():
        try:
            return _run_tree(args, cfg)
        except (Interrupted, KeyboardInterrupt) as exc:  # shutting down: the record is written
            print(f"INTERRUPTED while shutting down ({signal.Signals(signal_of(exc)).name})", file=sys.stderr)
            return exit_status(signal_of(exc))


def _check_record_dir(value: str) -> None:
    """``--record DIR`` must name a folder that exists or can be made (a probe folder is made
    and removed), so that a bad place is an input error before anything connects."""
    import tempfile

    where = f"--record {value}"
    path = Path(value)
    if path.exists() and not path.is_dir():
        raise InputError.at(where, f"'{value}' is a file, not a folder for the run record")
    ancestor = path if path.exists() else next((p for p in path.absolute().parents if p.exists()), Path("/"))
    if not ancestor.is_dir():
        raise InputError.at(where, f"'{ancestor}' is a file, not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".bt-gripper-probe-", dir=ancestor))
    except OSError as exc:
        reason = exc.strerror or str(exc)
        message = f"cannot create the run record under '{ancestor}': {reason}"
        raise InputError.at(where, message) from None


def _run_tree(args: argparse.Namespace, cfg: Config) -> int:
    try:
        tree = tree_loader(cfg.data, settings=cfg.settings, command_line=True).load(args.tree)
    except (Interrupted, KeyboardInterrupt) as exc:
        name = Path(str(args.tree)).stem or "tree"
        run_dir = _run_dir(args, cfg, name)
        recorder = Recorder(run_dir)
        try:
            result = _interrupted(recorder, name, str(args.tree), "loading the tree", signal_of(exc))
        finally:
            recorder.close()
        print(f"INTERRUPTED while loading the tree {args.tree}" + (f", record {run_dir}" if run_dir else ""))
        return result.exit_code
    from .monitor import RunHooks

    RunHooks.check_args(args)  # a monitor that cannot listen fails before a record is begun
    backend = cfg.settings.backend
    clock: Any = WallClock() if (args.realtime or backend == "real") else VirtualClock()
    run_dir = _run_dir(args, cfg, tree.name)
    recorder = Recorder(run_dir)
    # -- monitor and record extras (issue 13; bt_gripper/monitor) --
    stepper = _Stepper() if args.step else None
    hooks = RunHooks.from_args(args, cfg.data, tree, recorder, run_dir, then=stepper)
    clock = hooks.clock(clock)
    # -- end monitor --
    try:
        try:
            print(
                f"bt-gripper: running '{tree.name}' ({tree.file}) on the {backend} backend"
                f" at {tree.rate_hz:g} Hz" + (f", record {run_dir}" if run_dir else ""),
                flush=True,
            )
            if run_dir is not None:
                recorder.write_text("tree.yaml", tree.resolved_text())
                recorder.write_yaml("config.yaml", cfg.data)
        except (Interrupted, KeyboardInterrupt) as exc:  # before connecting
            result = _interrupted(recorder, tree.name, tree.file, "starting", signal_of(exc))
            print("INTERRUPTED before the run started")
            return result.exit_code
        done = execute(  # a signal while it closes the devices reaches run_tree (shutting down)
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
        if done.result.outcome == "interrupted":
            print(f"INTERRUPTED: {done.connect_error}")
            return done.result.exit_code
        failure = done.result.failure
        device = failure.device if failure else None
        print(
            f"DEVICE FAULT: {'device ' + device + ': ' if device else ''}{done.connect_error}",
            file=sys.stderr,
        )
        return done.result.exit_code
    _report(done.result, done.runner)
    return done.result.exit_code


def _safe_stop_quietly(robot: Any) -> bool:
    try:
        robot.safe_stop()
        return True
    except Exception as exc:
        print(f"warning: safe stop failed: {exc}", file=sys.stderr)
        return False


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
    truth = _simulated_object(runner.ctx.checked_settings())
    for key, value in results.items():
        aside = f"  (the simulated cell's object: {truth})" if key == "result.label" and truth else ""
        print(f"  {key} = {value}{aside}")


def _simulated_object(settings: Any) -> str | None:
    """The object the simulated cell buried (``sim.object``), so a person can judge a label."""
    if settings.backend != "sim":
        return None
    name = settings.sim.object
    return str(name) if name not in (None, "none") else None
