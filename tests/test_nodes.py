"""Every node kind, tick by tick on the virtual clock (60 Hz unless a tree says otherwise)."""

from __future__ import annotations

import textwrap
from collections.abc import Iterator

import pytest
from doubles import JOURNAL, registry
from py_trees import common

from bt_gripper.engine.harness import DryRun

R, S, F, INV = common.Status.RUNNING, common.Status.SUCCESS, common.Status.FAILURE, common.Status.INVALID


@pytest.fixture(autouse=True)
def clear_journal() -> Iterator[None]:
    JOURNAL.clear()
    yield
    JOURNAL.clear()


def dry(root: str, *, blackboard: str = "", rate_hz: int = 60) -> DryRun:
    text = f"name: t\nrate_hz: {rate_hz}\n"
    if blackboard:
        text += f"blackboard: {blackboard}\n"
    text += "root:\n" + textwrap.indent(textwrap.dedent(root).strip("\n"), "  ") + "\n"
    return DryRun.from_text(text, registry=registry())


def ticks(run: DryRun, n: int) -> list[common.Status]:
    return [run.tick() for _ in range(n)]


# -- composites ----------------------------------------------------------------------------
def test_sequence_resumes_running_child_without_reticking_earlier_ones() -> None:
    run = dry("""
        sequence:
          children:
            - skill: scripted
              name: a
            - skill: scripted
              name: b
              with: {script: RRS}
            - skill: scripted
              name: c
    """)
    assert ticks(run, 3) == [R, R, S]
    assert JOURNAL.of("tick") == ["a", "b", "b", "b", "c"]
    assert run.status("a") is S and run.status("c") is S


def test_sequence_fails_at_first_failure_and_never_starts_the_rest() -> None:
    run = dry("""
        sequence:
          children:
            - skill: scripted
              name: a
            - skill: scripted
              name: b
              with: {script: F}
            - skill: scripted
              name: c
    """)
    assert run.tick() is F
    assert JOURNAL.of("start") == ["a", "b"]
    assert run.status("c") is INV


def test_sequence_without_memory_option() -> None:
    run = dry("""
        sequence:
          memory: false
          children:
            - skill: scripted
              name: a
            - skill: scripted
              name: b
              with: {script: RRS}
    """)
    assert ticks(run, 3) == [R, R, S]
    assert JOURNAL.of("start") == ["a", "b", "a", "a"]


def test_reactive_sequence_reticks_earlier_children_and_halts_the_running_one() -> None:
    run = dry(
        """
        reactive_sequence:
          children:
            - check: {key: ok, equals: true}
            - skill: scripted
              name: work
              with: {script: R, then: R}
    """,
        blackboard="{ok: true}",
    )
    assert ticks(run, 3) == [R, R, R]
    assert JOURNAL.of("start") == ["work"]
    run.bb.set("ok", False)
    assert run.tick() is F
    assert JOURNAL.entries[-1] == ("halt", "work")
    assert run.status("work") is INV


def test_reactive_sequence_halts_later_runner_when_earlier_child_runs_again() -> None:
    run = dry(
        """
        reactive_sequence:
          children:
            - skill: mirror
              name: first
              with: {key: first}
            - skill: mirror
              name: second
              with: {key: second}
    """,
        blackboard="{first: S, second: R}",
    )
    assert run.tick() is R
    assert run.status("second") is R
    run.bb.set("first", "R")
    assert run.tick() is R
    assert run.status("second") is INV
    assert JOURNAL.entries[-1] == ("halt", "second")
    assert JOURNAL.of("tick")[-1] == "first"  # second was not ticked in that tick


def test_selector_with_memory_resumes_the_running_child() -> None:
    run = dry("""
        selector:
          children:
            - skill: scripted
              name: a
              with: {script: F}
            - skill: scripted
              name: b
              with: {script: RRS}
            - skill: scripted
              name: c
    """)
    assert ticks(run, 3) == [R, R, S]
    assert JOURNAL.of("start") == ["a", "b"]
    assert run.status("c") is INV


@pytest.mark.parametrize("kind", ["selector", "fallback"])
def test_selector_fails_when_all_children_fail(kind: str) -> None:
    run = dry(f"""
        {kind}:
          children:
            - skill: scripted
              name: a
              with: {{script: F}}
            - skill: scripted
              name: b
              with: {{script: F}}
    """)
    assert run.tick() is F
    assert JOURNAL.of("start") == ["a", "b"]


@pytest.mark.parametrize("kind", ["reactive_selector", "reactive_fallback"])
def test_reactive_selector_preempts_lower_priority_child(kind: str) -> None:
    run = dry(
        f"""
        {kind}:
          children:
            - skill: mirror
              name: high
              with: {{key: high}}
            - skill: mirror
              name: low
              with: {{key: low}}
    """,
        blackboard="{high: F, low: R}",
    )
    assert ticks(run, 2) == [R, R]
    assert JOURNAL.of("tick") == ["high", "low", "high", "low"]
    run.bb.set("high", "R")
    assert run.tick() is R
    assert run.status("low") is INV
    assert JOURNAL.entries[-1] == ("halt", "low")
    run.bb.set("high", "S")
    assert run.tick() is S


def test_parallel_all_waits_for_every_child_and_does_not_retick_finished_ones() -> None:
    run = dry("""
        parallel:
          children:
            - skill: scripted
              name: slow
              with: {script: RRS}
            - skill: scripted
              name: fast
              with: {script: RS}
    """)
    assert ticks(run, 3) == [R, R, S]
    assert JOURNAL.of("tick").count("fast") == 2
    assert JOURNAL.of("tick").count("slow") == 3


def test_parallel_one_succeeds_with_the_first_and_halts_the_others() -> None:
    run = dry("""
        parallel:
          success: one
          children:
            - skill: scripted
              name: forever
              with: {script: R, then: R}
            - skill: scripted
              name: quick
              with: {script: RS}
    """)
    assert ticks(run, 2) == [R, S]
    assert ("halt", "forever") in JOURNAL.entries
    assert run.status("forever") is INV


def test_parallel_fails_at_once_halts_runners_and_ticks_no_later_child() -> None:
    run = dry("""
        parallel:
          children:
            - skill: scripted
              name: a
              with: {script: R, then: R}
            - skill: scripted
              name: b
              with: {script: RF}
            - skill: scripted
              name: c
              with: {script: R, then: R}
    """)
    assert run.tick() is R
    JOURNAL.clear()
    assert run.tick() is F
    assert JOURNAL.of("tick") == ["a", "b"]  # c not ticked once b failed
    assert sorted(JOURNAL.of("halt")) == ["a", "c"]
    assert run.status("a") is INV and run.status("c") is INV


# -- decorators ----------------------------------------------------------------------------
def test_retry_starts_the_next_attempt_in_the_same_tick() -> None:
    run = dry("""
        retry:
          attempts: 3
          child: {skill: flaky, with: {failures: 2}}
    """)
    assert run.tick() is S
    assert run.ticks == 1
    assert JOURNAL.of("start") == ["flaky", "flaky", "flaky"]


def test_retry_fails_after_its_attempts() -> None:
    run = dry("""
        retry:
          attempts: 2
          child: {skill: flaky, with: {failures: 2}}
    """)
    assert run.tick() is F
    assert JOURNAL.of("start") == ["flaky", "flaky"]
    assert "failed 2 attempt(s)" in run.feedback("retry")


def test_repeat_runs_the_child_times_one_run_per_tick() -> None:
    run = dry("""
        repeat:
          times: 3
          child: {skill: scripted}
    """)
    assert ticks(run, 3) == [R, R, S]
    assert JOURNAL.of("start") == ["scripted"] * 3


def test_repeat_forever_until_the_child_fails() -> None:
    run = dry(
        """
        repeat:
          times: forever
          child: {check: {key: go, equals: true}}
    """,
        blackboard="{go: true}",
    )
    assert set(ticks(run, 100)) == {R}
    run.bb.set("go", False)
    assert run.tick() is F


def test_timeout_fails_on_tree_time_and_halts_the_child() -> None:
    run = dry("""
        timeout:
          seconds: 1
          child: {skill: scripted, with: {script: R, then: R}}
    """)
    assert set(ticks(run, 60)) == {R}
    assert run.time == pytest.approx(59 / 60)
    assert run.tick() is F
    assert run.time == pytest.approx(1.0)
    assert JOURNAL.entries[-1] == ("halt", "scripted")
    assert "timed out after 1 s" in run.feedback("timeout")


def test_timeout_passes_a_child_that_finishes_in_time() -> None:
    run = dry("""
        timeout:
          seconds: 1
          child: {wait: {seconds: 0.5}}
    """)
    assert run.run_until(status=S) == 31


def test_delay_waits_on_tree_time_before_starting_the_child() -> None:
    run = dry("""
        delay:
          seconds: 0.5
          child: {skill: scripted}
    """)
    assert set(ticks(run, 30)) == {R}
    assert JOURNAL.of("start") == []
    assert run.tick() is S
    assert run.time == pytest.approx(0.5)
    assert JOURNAL.of("start") == ["scripted"]


@pytest.mark.parametrize(
    ("kind", "script", "expected"),
    [
        ("inverter", "S", F),
        ("inverter", "F", S),
        ("inverter", "RS", R),
        ("force_success", "F", S),
        ("force_success", "S", S),
        ("force_failure", "S", F),
        ("force_failure", "F", F),
    ],
)
def test_result_mapping_decorators(kind: str, script: str, expected: common.Status) -> None:
    run = dry(f"""
        {kind}:
          child: {{skill: scripted, with: {{script: {script}}}}}
    """)
    assert run.tick() is expected


def test_parameterless_decorator_shorthand() -> None:
    run = dry("""
        inverter: {skill: scripted, with: {script: F}}
    """)
    assert run.tick() is S


def test_oneshot_returns_the_first_result_without_ticking_again() -> None:
    run = dry("""
        repeat:
          times: 3
          child:
            oneshot:
              child: {skill: scripted}
    """)
    assert ticks(run, 3) == [R, R, S]
    assert JOURNAL.of("start") == ["scripted"]


def test_guard_halts_the_child_when_its_condition_fails() -> None:
    run = dry(
        """
        guard:
          condition: {check: {key: safe, equals: true}}
          child: {skill: scripted, with: {script: R, then: R}}
    """,
        blackboard="{safe: true}",
    )
    assert ticks(run, 2) == [R, R]
    run.bb.set("safe", False)
    assert run.tick() is F
    assert JOURNAL.entries[-1] == ("halt", "scripted")
    assert "guard condition failed" in run.feedback("guard")


# -- leaves --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("test", "value", "expected"),
    [
        ("equals: 3", 3, S),
        ("equals: 3", 4, F),
        ("not_equals: 3", 4, S),
        ("not_equals: 3", 3, F),
        ("in: [a, b]", "b", S),
        ("in: [a, b]", "c", F),
        ("less: 5", 4.5, S),
        ("less: 5", 5, F),
        ("greater: 5", 6, S),
        ("greater: 5", 5, F),
        ("exists: true", 1, S),
        ("exists: false", 1, F),
        ("greater: 5", "text", F),
    ],
)
def test_check(test: str, value: object, expected: common.Status) -> None:
    run = dry(f"check: {{key: v, {test}}}")
    run.bb.set("v", value)
    assert run.tick() is expected


@pytest.mark.parametrize(("test", "expected"), [("equals: 1", F), ("exists: false", S), ("exists: true", F)])
def test_check_on_a_missing_key(test: str, expected: common.Status) -> None:
    run = dry(f"check: {{key: nothing.here, {test}}}")
    assert run.tick() is expected


def test_set_reads_blackboard_references_when_it_starts() -> None:
    run = dry(
        """
        sequence:
          children:
            - set: {key: a.b, value: "{src}"}
            - set: {key: c, value: {src}}
            - set: {key: d, value: [1, "{src}"]}
    """,
        blackboard="{src: 7}",
    )
    assert run.tick() is S
    assert (run.bb["a.b"], run.bb["c"], run.bb["d"]) == (7, 7, [1, 7])


def test_wait_runs_for_its_tree_time_read_from_the_blackboard() -> None:
    run = dry('wait: {seconds: "{w}"}', blackboard="{w: 0.25}", rate_hz=100)
    assert run.run_until(status=S) == 26
    assert run.time == pytest.approx(0.25)


def test_missing_blackboard_reference_fails_the_node_with_a_reason() -> None:
    run = dry('set: {key: a, value: "{nope}"}')
    assert run.tick() is F
    assert "blackboard key 'nope' is not set" in run.feedback("set")
