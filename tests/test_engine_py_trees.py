"""The engine on py_trees: plain py_trees behaviours in every kind, clients, bounded ticks, records."""

from __future__ import annotations

import textwrap
from collections.abc import Iterator
from typing import Any

import pytest
from doubles import JOURNAL, FakeRobot, registry
from py_trees import behaviour, common, trees

from bt_gripper.engine.harness import DryRun
from bt_gripper.engine.nodes.decorators import MAX_RESTARTS_PER_TICK
from bt_gripper.engine.records import RECENT_EVENTS, Recorder
from bt_gripper.engine.registry import Registry
from bt_gripper.engine.runner import Runner
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import Manifest
from bt_gripper.fields import DeviceError

Status = common.Status
R, S, F, INV = Status.RUNNING, Status.SUCCESS, Status.FAILURE, Status.INVALID


@pytest.fixture(autouse=True)
def clear_journal() -> Iterator[None]:
    JOURNAL.clear()
    yield
    JOURNAL.clear()


class Counter(behaviour.Behaviour):
    """A behaviour as py_trees' documentation teaches it: RUNNING twice, then SUCCESS.

    It writes its count to the blackboard through its own client, as py_trees users do.
    """

    def __init__(self, name: str) -> None:
        super().__init__(name=name)
        self.blackboard = self.attach_blackboard_client(name=name)
        self.blackboard.register_key(key="plain_count", access=common.Access.WRITE)
        self.count = 0
        self.lifecycle: list[str] = []

    def initialise(self) -> None:
        self.count = 0
        self.lifecycle.append("initialise")

    def update(self) -> Status:
        self.count += 1
        self.blackboard.plain_count = self.count
        self.lifecycle.append("update")
        return Status.SUCCESS if self.count >= 3 else Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        self.lifecycle.append(f"terminate {new_status.name}")


class PlainSkill:
    """The thin adapter that registers a plain py_trees behaviour as a skill."""

    MANIFEST = Manifest("plain_counter", "a plain py_trees behaviour")

    def __new__(cls, name: str, **_: Any) -> Counter:  # type: ignore[misc]
        return Counter(name)


def plain_registry() -> Registry:
    reg = registry()
    reg.register(PlainSkill)  # type: ignore[arg-type]
    return reg


def dry(root: str, blackboard: str = "{ok: true}") -> DryRun:
    body = textwrap.indent(textwrap.dedent(root).strip("\n"), "  ")
    return DryRun.from_text(f"name: t\nblackboard: {blackboard}\nroot:\n{body}\n", registry=plain_registry())


PLAIN = "{skill: plain_counter, name: plain}"


@pytest.mark.parametrize(
    ("root", "result", "ticks"),
    [
        (f"sequence: {{children: [{PLAIN}]}}", S, 3),
        (f"reactive_sequence: {{children: [{{check: {{key: ok, equals: true}}}}, {PLAIN}]}}", S, 3),
        (f"selector: {{children: [{{check: {{key: ok, equals: false}}}}, {PLAIN}]}}", S, 3),
        (f"reactive_selector: {{children: [{{check: {{key: ok, equals: false}}}}, {PLAIN}]}}", S, 3),
        (f"parallel: {{children: [{PLAIN}, {{wait: {{seconds: 0.01}}}}]}}", S, 3),
        (f"parallel: {{success: one, children: [{PLAIN}, {{wait: {{seconds: 10}}}}]}}", S, 3),
        (f"guard: {{condition: {{check: {{key: ok, equals: true}}}}, child: {PLAIN}}}", S, 3),
        (f"retry: {{attempts: 2, child: {PLAIN}}}", S, 3),
        (f"repeat: {{times: 2, child: {PLAIN}}}", S, 6),
        (f"timeout: {{seconds: 1, child: {PLAIN}}}", S, 3),
        (f"delay: {{seconds: 0.05, child: {PLAIN}}}", S, 6),
        (f"inverter: {{child: {PLAIN}}}", F, 3),
        (f"force_success: {{child: {PLAIN}}}", S, 3),
        (f"force_failure: {{child: {PLAIN}}}", F, 3),
        (f"oneshot: {{child: {PLAIN}}}", S, 3),
    ],
)
def test_a_plain_py_trees_behaviour_runs_in_every_composite_and_decorator(
    root: str, result: Status, ticks: int
) -> None:
    run = dry(root)
    plain = run.node("plain")
    assert type(plain) is Counter
    for n in range(1, ticks + 1):
        status = run.tick()
        if n < ticks:
            assert status is R, f"tick {n}"
    assert status is result
    assert plain.lifecycle[:4] == ["initialise", "update", "update", "update"]
    assert plain.lifecycle[4] == "terminate SUCCESS"
    assert run.bb["plain_count"] == 3
    assert any(e["kind"] == "bb" and e["key"] == "plain_count" for e in run.events)  # activity stream


def test_a_delay_holds_a_plain_behaviour_back_and_a_timeout_halts_it() -> None:
    run = dry(f"delay: {{seconds: 0.05, child: {PLAIN}}}")
    run.tick(3)
    assert run.node("plain").lifecycle == [] and run.status("plain") is INV
    run = dry(f"timeout: {{seconds: 0.02, child: {PLAIN}}}")
    assert run.tick() is R and run.tick() is R
    assert run.tick() is F
    assert run.node("plain").lifecycle == ["initialise", "update", "update", "terminate INVALID"]


def test_our_nodes_run_under_py_trees_own_tree_and_composites() -> None:
    run = dry("sequence: {children: [{set: {key: a, value: 1}}, {skill: scripted, with: {script: RS}}]}")
    tree = trees.BehaviourTree(run.root)  # a second, bare py_trees tree over the same nodes
    tree.tick()
    assert run.root.status is R and run.bb["a"] == 1
    tree.tick()
    assert run.root.status is S and JOURNAL.of("tick") == ["scripted", "scripted"]


def test_a_skill_reading_an_undeclared_key_fails_naming_the_node_and_the_key() -> None:
    class Snoop(Skill):
        MANIFEST = Manifest("snoop", "reads a key it never declared")

        def on_running(self) -> Status:
            return Status.SUCCESS if self.bb.get("secret.key", None) else Status.FAILURE

    reg = plain_registry()
    reg.register(Snoop)
    run = DryRun.from_text("name: t\nblackboard: {secret.key: 1}\nroot: {skill: snoop}\n", registry=reg)
    assert run.tick() is F
    reason = run.runner.ctx.failures[-1].reason
    assert "node 'snoop'" in reason and "'secret.key'" in reason and "did not declare" in reason


def test_nodes_register_their_keys_with_py_trees_read_and_write_access() -> None:
    run = dry(
        """
        sequence:
          children:
            - check: {key: ok, equals: "{want}"}
            - set: {key: grasp.width_mm, value: "{src.mm}"}
            - skill: typed
              with: {depth_mm: 3}
              out: {label: result.label}
        """,
        blackboard="{ok: true, want: true, src.mm: 4, tactile.reference: x}",
    )
    check, set_, typed = run.root.children
    assert check.bb.client.read == {"/ok", "/want"} and check.bb.client.write == set()
    assert set_.bb.client.read == {"/src.mm"} and set_.bb.client.write == {"/grasp.width_mm"}
    assert typed.bb.client.read == {"/tactile.reference"}
    assert typed.bb.client.write == {"/result.label", "/typed.depth_mm"}
    assert run.tick() is S
    assert run.bb["grasp.width_mm"] == 4 and run.bb["result.label"] == "seen-x"


def test_a_retry_of_a_child_that_fails_at_once_does_bounded_work_per_tick() -> None:
    # 10**18 attempts (the loader refuses integers beyond int64): each tick returns after a
    # bounded number of restarts instead of looping through the attempts inside one tick.
    run = dry(
        """
        retry:
          attempts: 1000000000000000000
          child: {skill: scripted, with: {script: F}}
        """
    )
    for n in range(1, 6):
        assert run.tick() is R
        assert len(JOURNAL.of("start")) == n * (MAX_RESTARTS_PER_TICK + 1)


def test_a_retry_restarted_within_a_tick_is_seen_by_the_record() -> None:
    run = dry("retry: {attempts: 3, child: {skill: flaky, with: {failures: 1}}}")
    assert run.tick() is S
    changes = [(e["node"], e["new"]) for e in run.events if e["kind"] == "status"]
    assert ("retry/flaky", "SUCCESS") in changes and ("retry", "SUCCESS") in changes


def test_a_timeout_does_not_tick_its_child_in_the_tick_it_expires() -> None:
    run = dry("timeout: {seconds: 0.05, child: {skill: scripted, with: {script: R, then: R}}}")
    assert [run.tick() for _ in range(4)] == [R, R, R, F]
    assert JOURNAL.of("tick") == ["scripted"] * 3 and JOURNAL.entries[-1] == ("halt", "scripted")


def test_a_record_without_a_folder_keeps_only_the_latest_events() -> None:
    tree = DryRun.from_text(
        "name: t\nroot: {repeat: {times: forever, child: {set: {key: n, value: 1}}}}\n", registry=registry()
    ).tree
    runner = Runner(tree, recorder=Recorder(None), max_seconds=60)
    runner.run()
    assert runner.ticks > 3 * RECENT_EVENTS
    assert len(runner.recorder.events) == RECENT_EVENTS
    assert runner.recorder.events[-1]["kind"] == "end"
    kept = Recorder(None, keep_in_memory=True)
    Runner(tree, recorder=kept, max_seconds=60).run()
    assert len(kept.events) > 3 * RECENT_EVENTS


def test_a_device_fault_in_a_plain_behaviour_ends_the_run_before_any_other_branch() -> None:
    class Unplugged(behaviour.Behaviour):
        def update(self) -> Status:
            raise DeviceError("fingers", "servo controller unplugged")

    tree = DryRun.from_text(
        "name: t\nroot: {parallel: {children: [{wait: {seconds: 1}}, {skill: scripted, name: later}]}}\n",
        registry=registry(),
    ).tree
    tree.root.insert_child(Unplugged(name="plain"), 1)  # between the wait and the scripted skill
    robot = FakeRobot()
    result = Runner(tree, robot=robot).run()
    assert result.outcome == "device_fault" and result.exit_code == 3
    assert result.failure is not None
    assert (result.failure.node, result.failure.device) == ("parallel/plain", "fingers")
    assert JOURNAL.of("start") == [] and robot.safe_stops == 1  # the later branch never ran


def test_the_recorded_status_changes_give_every_node_status_after_every_tick() -> None:
    run = dry(
        """
        sequence:
          children:
            - repeat:
                times: 3
                child:
                  reactive_sequence:
                    children:
                      - check: {key: ok, equals: true}
                      - selector:
                          children:
                            - {skill: scripted, name: fails, with: {script: RF}}
                            - parallel:
                                children:
                                  - {skill: scripted, name: slow, with: {script: RRS}}
                                  - retry: {attempts: 2, child: {skill: flaky, with: {failures: 1}}}
                                  - {wait: {seconds: 0.02}}
            - timeout: {seconds: 0.05, child: {skill: scripted, name: stuck, with: {script: R, then: R}}}
            - {skill: scripted, name: never}
        """
    )
    nodes = list(run.tree.iter_nodes())

    def recorded_equals_actual() -> bool:
        recorded = {e["node"]: e["new"] for e in run.events if e["kind"] == "status"}
        actual = {n.path: n.status.name for n in nodes}
        return {p: recorded.get(p, "INVALID") for p in actual} == actual

    for _ in range(40):
        status = run.tick()
        assert recorded_equals_actual(), f"tick {run.ticks}"
        if status is not R:
            break
    assert status is F and run.status("never") is INV
    assert JOURNAL.of("start").count("slow") == 3 and ("halt", "stuck") in JOURNAL.entries
    run.finish()
    assert recorded_equals_actual()


def test_a_long_run_keeps_its_tick_times_in_bounded_memory(monkeypatch: pytest.MonkeyPatch) -> None:
    import bt_gripper.engine.runner as runner_module

    monkeypatch.setattr(runner_module, "TICK_SAMPLES", 16)
    tree = DryRun.from_text("name: t\nroot: {wait: {seconds: 100}}\n", registry=registry()).tree
    runner = Runner(tree, max_seconds=10)
    result = runner.run()
    assert result.ticks == 601 and len(runner.tick_s) < 16
    assert result.tick_ms["max"] >= result.tick_ms["p99"] >= result.tick_ms["median"] > 0
