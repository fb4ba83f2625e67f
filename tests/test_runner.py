"""The runner: containment of exceptions, halting, safe stop, signals, records, isolation."""

from __future__ import annotations

import json
import os
import signal
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest
from doubles import JOURNAL, FakeRobot, registry
from py_trees import behaviour, common
from py_trees.blackboard import Blackboard as PyTreesBlackboard

from bt_gripper.engine.clock import WallClock
from bt_gripper.engine.harness import DryRun
from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.records import Recorder, read_events
from bt_gripper.engine.runner import Runner

R, S, F, INV = common.Status.RUNNING, common.Status.SUCCESS, common.Status.FAILURE, common.Status.INVALID


@pytest.fixture(autouse=True)
def clear_journal() -> Iterator[None]:
    JOURNAL.clear()
    yield


def load(text: str) -> object:
    return TreeLoader(registry(), {}).load_text(textwrap.dedent(text), "<test>")


PARALLEL_WITH_BOOM = """\
    name: t
    root:
      parallel:
        children:
          - skill: mover
            name: arm
            with: {ticks: 100}
          - sequence:
              children:
                - wait: {seconds: 0.05}
                - skill: boom
"""


def test_exception_in_a_skill_fails_that_node_with_a_report_and_halts_the_running_ones() -> None:
    robot = FakeRobot()
    run = DryRun(load(PARALLEL_WITH_BOOM), robot=robot)
    result = run.run(max_ticks=100)
    assert result.outcome == "failure" and result.exit_code == 1
    report = result.failure
    assert report is not None
    assert report.node == "parallel/sequence/boom" and report.skill == "boom"
    assert report.reason == "RuntimeError: boom while running"
    assert report.tick == 3 and report.time_s == pytest.approx(3 / 60)
    assert "Traceback" in (report.traceback or "")
    assert ("stop", "arm") in robot.commands  # the running mover was halted ...
    assert robot.commands[-1] == ("safe_stop", "robot")  # ... then the robot safe-stopped
    assert robot.commands.index(("stop", "arm")) < robot.commands.index(("safe_stop", "robot"))
    assert all(n.status is not R for n in run.tree.iter_nodes())


def test_exception_in_a_plain_py_trees_behaviour_never_escapes() -> None:
    class Explodes(behaviour.Behaviour):
        def update(self) -> common.Status:
            raise ZeroDivisionError("division by zero in update")

    tree = load("name: t\nroot: {sequence: {children: [{wait: {seconds: 1}}]}}\n")
    tree.root.add_child(Explodes(name="plain"))
    tree.root.children[0].status = S
    robot = FakeRobot()
    runner = Runner(tree, robot=robot)
    result = runner.run()
    assert result.outcome == "failure"
    assert result.failure is not None and result.failure.node == "sequence/plain"
    assert "ZeroDivisionError" in result.failure.reason
    assert robot.safe_stops == 1


def test_exception_while_halting_is_reported_and_the_rest_still_halts() -> None:
    tree = load("""\
        name: t
        root:
          parallel:
            children:
              - {skill: boom, with: {where: halt}}
              - {skill: mover, with: {ticks: 100}}
              - {sequence: {children: [{wait: {seconds: 0.1}}, {skill: scripted, with: {script: F}}]}}
        """)
    robot = FakeRobot()
    result = Runner(tree, robot=robot).run()
    assert result.outcome == "failure"
    assert result.failure is not None and "scripted failure" in result.failure.reason
    assert ("stop", "mover") in robot.commands and robot.safe_stops == 1
    assert JOURNAL.of("halt") == ["boom"]


def test_device_error_stops_the_run_with_exit_status_3() -> None:
    tree = load("""\
        name: t
        root:
          selector:
            children:
              - skill: faulty
              - skill: scripted
        """)
    robot = FakeRobot()
    result = Runner(tree, robot=robot).run()
    assert result.outcome == "device_fault" and result.exit_code == 3
    assert result.failure is not None and result.failure.device == "gripper"
    assert JOURNAL.of("start") == []  # the fallback never ran after a device fault
    assert robot.safe_stops == 1


def test_safe_stop_failure_is_reported_not_raised() -> None:
    robot = FakeRobot()
    robot.fail_safe_stop = True
    result = Runner(load("name: t\nroot: {wait: {seconds: 0.1}}\n"), robot=robot).run()
    assert result.outcome == "success"
    assert result.safe_stop_error == "RuntimeError: arm did not answer"


def test_max_seconds_stops_on_tree_time_and_halts() -> None:
    robot = FakeRobot()
    runner = Runner(
        load("name: t\nroot: {skill: mover, with: {ticks: 100000}}\n"), robot=robot, max_seconds=2.0
    )
    result = runner.run()
    assert result.outcome == "max_seconds" and result.exit_code == 1
    assert result.tree_time_s == pytest.approx(2.0)
    assert result.ticks == 121
    assert ("stop", "mover") in robot.commands and robot.safe_stops == 1
    assert robot.steps == 120  # the world is stepped before every tick but the first


def test_sigint_stops_the_run_with_a_complete_record(tmp_path: Path) -> None:
    tree = load("""\
        name: t
        root:
          parallel:
            children:
              - {skill: mover, with: {ticks: 100000}}
              - sequence:
                  children:
                    - wait: {seconds: 0.5}
                    - set: {key: sent, value: true}
                    - wait: {seconds: 100}
        """)
    robot = FakeRobot()
    recorder = Recorder(tmp_path)

    def on_tick(runner: Runner) -> None:
        if runner.blackboard.get("sent") and not runner.blackboard.get("signalled"):
            runner.blackboard.set("signalled", True)
            os.kill(os.getpid(), signal.SIGINT)

    runner = Runner(tree, robot=robot, recorder=recorder)
    result = runner.run(on_tick=on_tick)
    recorder.write_json("summary.json", runner.summary())
    recorder.close()
    assert result.outcome == "interrupted" and result.exit_code == 130
    assert result.tree_time_s == pytest.approx(0.5)
    assert ("stop", "mover") in robot.commands and robot.safe_stops == 1
    events = read_events(tmp_path)
    kinds = [e["kind"] for e in events]
    assert kinds[0] == "start" and kinds[-1] == "end" and "safe_stop" in kinds
    assert any(
        e["kind"] == "status" and e["node"] == "parallel/mover" and e["new"] == "INVALID" for e in events
    )
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["outcome"] == "interrupted" and summary["ticks"] == result.ticks
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored


def test_events_are_flushed_every_tick(tmp_path: Path) -> None:
    recorder = Recorder(tmp_path)
    run = DryRun(
        load("name: t\nroot: {sequence: {children: [{set: {key: a, value: 1}}, {wait: {seconds: 1}}]}}\n"),
        recorder=recorder,
    )
    run.tick()
    on_disk = read_events(tmp_path)  # readable while the run goes on
    assert {"kind": "bb", "key": "a", "value": 1}.items() <= on_disk[1].items()
    assert any(
        e["kind"] == "status" and e["node"] == "sequence/wait" and e["new"] == "RUNNING" for e in on_disk
    )
    recorder.close()


def test_blackboard_is_isolated_between_two_runs_in_one_process() -> None:
    first = DryRun(load("name: a\nblackboard: {left.over: 1}\nroot: {set: {key: x, value: 1}}\n"))
    first.run()
    assert first.bb["x"] == 1
    second = DryRun(load("name: b\nroot: {check: {key: x, exists: false}}\n"))
    assert "left.over" not in second.bb and "x" not in second.bb
    assert second.run().outcome == "success"


def test_blackboard_keys_are_not_py_trees_nested_attributes() -> None:
    run = DryRun(load("name: t\nroot: {set: {key: grasp.width_mm, value: 12.5}}\n"))
    run.tick()
    assert run.bb["grasp.width_mm"] == 12.5
    assert PyTreesBlackboard.storage["/grasp.width_mm"] == 12.5


def test_root_cause_is_the_first_failure_of_the_last_tick() -> None:
    run = DryRun(
        load("""\
        name: t
        root:
          sequence:
            children:
              - selector:
                  children:
                    - {skill: scripted, name: first_try, with: {script: F}}
                    - {skill: scripted, name: recovered}
              - retry:
                  attempts: 2
                  child: {skill: scripted, name: stubborn, with: {script: RF}}
        """)
    )
    result = run.run()
    assert result.failure is not None
    assert result.failure.node == "sequence/retry/stubborn"
    assert result.failure.reason == "scripted failure at step 2"


class LateClock(WallClock):
    """A wall clock whose every wait is already too late (an overloaded machine)."""

    def __init__(self) -> None:
        super().__init__()
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def wait_until(self, t_s: float) -> bool:
        self.t = t_s + 0.01
        return False


def test_wall_clock_overruns_are_counted() -> None:
    result = Runner(load("name: t\nroot: {wait: {seconds: 0.1}}\n"), clock=LateClock()).run()
    assert result.outcome == "success"
    assert result.overruns == result.ticks - 1 > 0


class OnceLateClock(WallClock):
    """On time except one tick that comes 0.5 s late; records every deadline asked for."""

    def __init__(self) -> None:
        super().__init__()
        self.t = 0.0
        self.deadlines: list[float] = []

    def now(self) -> float:
        return self.t

    def wait_until(self, t_s: float) -> bool:
        self.deadlines.append(t_s)
        if len(self.deadlines) == 3:
            self.t = t_s + 0.5
            return False
        self.t = t_s
        return True


def test_an_overrun_reanchors_the_schedule_instead_of_bursting() -> None:
    clock = OnceLateClock()
    robot = FakeRobot()
    steps: list[float] = []
    robot.step = steps.append  # type: ignore[method-assign]
    result = Runner(
        load("name: t\nrate_hz: 10\nroot: {wait: {seconds: 1}}\n"), robot=robot, clock=clock
    ).run()
    assert result.overruns == 1
    assert clock.deadlines[:4] == pytest.approx([0.1, 0.2, 0.3, 0.9])  # late tick at 0.8, then 0.8 + 0.1
    assert steps[:4] == pytest.approx([0.1, 0.1, 0.6, 0.1])  # the world is stepped by the time that passed
