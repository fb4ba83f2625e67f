"""Decorators: retry, repeat, timeout, delay, inverter, force_*, oneshot (py_trees' where they fit).

Timeouts and delays run on the tree clock of the run context, never on wall time.
"""

from __future__ import annotations

from typing import Any

from py_trees import behaviour, common, decorators

from ..context import EPS_S
from ..spec import REQUIRED, Field, Manifest
from .base import (
    FAILURE,
    INVALID,
    RUNNING,
    SUCCESS,
    Gate,
    NodeMixin,
    Status,
    TimeLeftFeedback,
    halt,
    tick_again,
)

# A retry restarts a child that failed at once at most this many times within one tick; the next
# attempt then starts on the next tick. Bounds a tick's work (a retry with 10**23 attempts)
# while an attempt that fails right away still leads into the next one in the same tick.
MAX_RESTARTS_PER_TICK = 8
_SECONDS = "seconds of tree time"
Kids = list[behaviour.Behaviour]


def _decorator(name: str, description: str, flow: str = "pass", **params: Field) -> Manifest:
    return Manifest(name, description, params=params, category="decorator", children="one", flow=flow)


class Retry(NodeMixin, decorators.Retry):
    """Re-runs a failing child, up to ``attempts`` runs in all; the next run starts in the same tick.

    Own subclass because py_trees' Retry starts the next attempt on the next tick. At most
    :data:`MAX_RESTARTS_PER_TICK` attempts are started inside one tick; any further attempt
    starts on the next tick. Returns SUCCESS when a run succeeds, FAILURE when the last run
    failed, RUNNING otherwise.
    """

    MANIFEST = _decorator(
        "retry",
        "re-runs a failing child, up to attempts runs in all",
        attempts=Field("integer", "runs in all", REQUIRED, minimum=1, refs=False),
    )

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        return cls(name, children[0], attempts=int(values["attempts"]))

    def __init__(self, name: str, child: behaviour.Behaviour, *, attempts: int) -> None:
        super().__init__(name=name, child=child, num_failures=attempts)
        self.spec = {}
        self.attempts = attempts

    def update(self) -> Status:
        restarts = 0
        child = self.decorated
        while child.status is FAILURE:
            self.failures += 1
            if self.failures >= self.attempts:
                return self.fail(
                    f"failed {self.attempts} attempt(s): {child.feedback_message or child.name}"
                )
            if restarts >= MAX_RESTARTS_PER_TICK:
                self.feedback_message = f"attempt {self.failures + 1}/{self.attempts} next tick"
                return RUNNING  # the failed child restarts when it is ticked next
            restarts += 1
            tick_again(child, self.ctx.visit if self.ctx is not None else None)
        self.feedback_message = f"attempt {self.failures + 1}/{self.attempts}"
        return child.status


class Repeat(decorators.Repeat):
    """Re-runs a succeeding child ``times`` runs in all (or forever), one run per tick at most
    (py_trees' Repeat). Returns SUCCESS after the last run, FAILURE as soon as a run fails,
    RUNNING otherwise."""

    MANIFEST = _decorator(
        "repeat",
        "re-runs a succeeding child; FAILURE stops it",
        times=Field("integer", "runs in all", REQUIRED, minimum=1, refs=False, also=("forever",)),
    )

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        times = values["times"]
        return cls(name=name, child=children[0], num_success=-1 if times == "forever" else int(times))


class Timeout(TimeLeftFeedback, Gate, NodeMixin, decorators.Timeout):
    """FAILURE, halting the child, once it is still RUNNING after ``seconds`` of tree time.

    Own subclass because py_trees' Timeout reads wall time (``time.monotonic``), and ticks the
    child once more after the deadline; here nothing below it acts in the tick it expires.
    Otherwise returns the child's status.
    """

    MANIFEST = _decorator(
        "timeout",
        "FAILURE, halting the child, when it still runs after seconds",
        seconds=Field("number", _SECONDS, REQUIRED, unit="s", exclusive_minimum=0, refs=False),
    )

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        return cls(name, children[0], seconds=float(values["seconds"]))

    def __init__(self, name: str, child: behaviour.Behaviour, *, seconds: float) -> None:
        super().__init__(name=name, child=child, duration=seconds)
        self.spec = {}
        self.seconds = seconds
        self.deadline_s = 0.0

    def before_tick(self, now_s: float) -> None:
        """The run's pre-tick handler: an expired timeout closes its gate before its child ticks."""
        if self.status is RUNNING and now_s >= self.deadline_s - EPS_S:
            self.close_gate()

    def initialise(self) -> None:
        self.open_gate()
        self.deadline_s = self.now() + self.seconds
        self.feedback_message = ""

    def terminate(self, new_status: Status) -> None:
        self.open_gate()

    def update(self) -> Status:
        child = self.decorated
        if child.status is RUNNING and (self.closed or self.now() >= self.deadline_s - EPS_S):
            child_msg = child.feedback_message
            halt(child, self.ctx)
            return self.fail(
                f"timed out after {self.seconds:g} s" + (f" ({child.name}: {child_msg})" if child_msg else "")
            )
        status = child.status
        if status is RUNNING:
            self.time_left_s = self.deadline_s - self.now()  # "0.42 s left", formatted when read
        else:
            self.feedback_message = ""
        return status


class Delay(Gate, NodeMixin, decorators.Decorator):
    """RUNNING for ``seconds`` of tree time, then ticks the child and returns its status.

    Own class because py_trees has no delay decorator. While it waits, the child is held back
    (it stays INVALID and starts nothing).
    """

    MANIFEST = _decorator(
        "delay",
        "waits, then runs the child",
        seconds=Field("number", _SECONDS, REQUIRED, unit="s", minimum=0, refs=False),
    )

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        return cls(name, children[0], seconds=float(values["seconds"]))

    def __init__(self, name: str, child: behaviour.Behaviour, *, seconds: float) -> None:
        super().__init__(name=name, child=child)
        self.spec = {}
        self.seconds = seconds
        self.start_at_s = 0.0
        self.hold = INVALID

    def before_tick(self, now_s: float) -> None:
        """The run's pre-tick handler: the delay opens its gate in the tick it ends."""
        if self.closed and now_s >= self.start_at_s - EPS_S:
            self.open_gate()

    def initialise(self) -> None:
        self.start_at_s = self.now() + self.seconds
        if self.seconds > EPS_S:
            self.close_gate()

    def terminate(self, new_status: Status) -> None:
        self.open_gate()

    def update(self) -> Status:
        if self.closed:
            left_s = self.start_at_s - self.now()
            if left_s <= EPS_S:  # ticked without the run's pre-tick handler: open from the next tick
                self.open_gate()
            self.feedback_message = f"delay: {max(0.0, left_s):.2f} s left"
            return RUNNING
        self.feedback_message = ""
        status = self.decorated.status
        return RUNNING if status is INVALID else status


class Inverter(NodeMixin, decorators.Inverter):
    """SUCCESS when the child failed, FAILURE when it succeeded (py_trees' Inverter).

    Own subclass only to note a failure report when it fails: py_trees' notes none, and the run
    reports the first failure of its last tick as the cause.
    """

    MANIFEST = _decorator("inverter", "swaps SUCCESS and FAILURE", "unsure")

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        return cls(name, children[0])

    def __init__(self, name: str, child: behaviour.Behaviour) -> None:
        super().__init__(name=name, child=child)
        self.spec = {}

    def update(self) -> Status:
        status = super().update()
        if status is FAILURE:
            return self.fail(f"inverted: {self.decorated.name} succeeded")
        return status


class ForceSuccess(decorators.FailureIsSuccess):
    """SUCCESS whatever the finished child returned (py_trees' FailureIsSuccess)."""

    MANIFEST = _decorator("force_success", "SUCCESS once the child finished", "unsure")

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        return cls(name=name, child=children[0])


class ForceFailure(NodeMixin, decorators.SuccessIsFailure):
    """FAILURE whatever the finished child returned (py_trees' SuccessIsFailure).

    Own subclass only to note a failure report when it turns a success into a failure (py_trees'
    notes none).
    """

    MANIFEST = _decorator("force_failure", "FAILURE once the child finished", "unsure")

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        return cls(name, children[0])

    def __init__(self, name: str, child: behaviour.Behaviour) -> None:
        super().__init__(name=name, child=child)
        self.spec = {}

    def update(self) -> Status:
        status = super().update()
        if status is FAILURE and self.decorated.status is SUCCESS:
            return self.fail(f"forced failure after {self.decorated.name}")
        return status


class OneShot(decorators.OneShot):
    """Runs the child to completion once; afterwards returns that result without ticking it
    (py_trees' OneShot, on completion)."""

    MANIFEST = _decorator(
        "oneshot", "after the child finished once, returns that result without ticking it again"
    )

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        return cls(name=name, child=children[0], policy=common.OneShotPolicy.ON_COMPLETION)
