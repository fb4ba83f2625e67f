"""Decorators: retry, repeat, timeout, delay, inverter, force_*, oneshot, and subtree roots.

Timeouts and delays run on the tree clock of the run context, never on wall time.
"""

from __future__ import annotations

from py_trees import behaviour, decorators

from ..context import EPS_S
from .base import FAILURE, INVALID, RUNNING, SUCCESS, NodeMixin, Status, halt, tick_child


class _Decorator(NodeMixin, decorators.Decorator):
    """Base: ``initialise`` on start, then :meth:`decide` ticks the child and gives the status."""

    def __init__(self, name: str, child: behaviour.Behaviour) -> None:
        super().__init__(name=name, child=child)
        self.spec = {}

    def decide(self) -> Status:
        raise NotImplementedError

    def update(self) -> Status:
        return self.status

    def tick_fast(self) -> Status:
        if self.status is not RUNNING:
            self.initialise()
        status = self.decide()
        if status is not RUNNING:
            self.stop(status)
        self.status = status
        return status

    def stop(self, new_status: Status = INVALID) -> None:
        if self.decorated.status is RUNNING:
            halt(self.decorated, self.ctx)
        if new_status is INVALID:
            self.decorated.status = INVALID
        self.terminate(new_status)
        self.status = new_status


class Retry(_Decorator):
    """Re-runs a failing child, up to ``attempts`` runs in all; the next run starts in the same tick.

    Returns SUCCESS when a run succeeds, FAILURE when the last run failed, RUNNING otherwise.
    """

    def __init__(self, name: str, child: behaviour.Behaviour, *, attempts: int) -> None:
        super().__init__(name, child)
        self.attempts = attempts
        self.failures = 0

    def initialise(self) -> None:
        self.failures = 0

    def decide(self) -> Status:
        while True:
            status = tick_child(self.decorated)
            if status is not FAILURE:
                self.feedback_message = f"attempt {self.failures + 1}/{self.attempts}"
                return status
            self.failures += 1
            if self.failures >= self.attempts:
                return self.fail(
                    f"failed {self.attempts} attempt(s): "
                    f"{self.decorated.feedback_message or self.decorated.name}"
                )


class Repeat(_Decorator):
    """Re-runs a succeeding child ``times`` runs in all (None: forever), one run per tick at most.

    Returns SUCCESS after the last run, FAILURE as soon as a run fails, RUNNING otherwise.
    """

    def __init__(self, name: str, child: behaviour.Behaviour, *, times: int | None) -> None:
        super().__init__(name, child)
        self.times = times
        self.done = 0

    def initialise(self) -> None:
        self.done = 0

    def decide(self) -> Status:
        status = tick_child(self.decorated)
        if status is SUCCESS:
            self.done += 1
            if self.times is not None and self.done >= self.times:
                self.feedback_message = f"{self.done} run(s) done"
                return SUCCESS
            self.feedback_message = f"run {self.done + 1}" + (f"/{self.times}" if self.times else "")
            return RUNNING
        return status


class Timeout(_Decorator):
    """FAILURE, halting the child, once it is still RUNNING after ``seconds`` of tree time.

    Otherwise returns the child's status.
    """

    def __init__(self, name: str, child: behaviour.Behaviour, *, seconds: float) -> None:
        super().__init__(name, child)
        self.seconds = seconds
        self.deadline_s = 0.0

    def initialise(self) -> None:
        self.deadline_s = self.now() + self.seconds

    def decide(self) -> Status:
        if self.decorated.status is RUNNING and self.now() >= self.deadline_s - EPS_S:
            child_msg = self.decorated.feedback_message
            halt(self.decorated, self.ctx)
            return self.fail(
                f"timed out after {self.seconds:g} s"
                + (f" ({self.decorated.name}: {child_msg})" if child_msg else "")
            )
        status = tick_child(self.decorated)
        self.feedback_message = (
            f"{max(0.0, self.deadline_s - self.now()):.2f} s left" if status is RUNNING else ""
        )
        return status


class Delay(_Decorator):
    """RUNNING for ``seconds`` of tree time, then ticks the child and returns its status."""

    def __init__(self, name: str, child: behaviour.Behaviour, *, seconds: float) -> None:
        super().__init__(name, child)
        self.seconds = seconds
        self.start_at_s = 0.0

    def initialise(self) -> None:
        self.start_at_s = self.now() + self.seconds

    def decide(self) -> Status:
        if self.decorated.status is not RUNNING and self.now() < self.start_at_s - EPS_S:
            self.feedback_message = f"delay: {self.start_at_s - self.now():.2f} s left"
            return RUNNING
        self.feedback_message = ""
        return tick_child(self.decorated)


class _Map(_Decorator):
    """Maps the finished child's result; RUNNING passes through."""

    table: dict[Status, Status] = {}

    def decide(self) -> Status:
        status = tick_child(self.decorated)
        return self.table.get(status, status)


class Inverter(_Map):
    """SUCCESS when the child failed, FAILURE when it succeeded."""

    table = {SUCCESS: FAILURE, FAILURE: SUCCESS}

    def decide(self) -> Status:
        status = super().decide()
        if status is FAILURE:
            return self.fail(f"inverted: {self.decorated.name} succeeded")
        return status


class ForceSuccess(_Map):
    """SUCCESS whatever the finished child returned."""

    table = {FAILURE: SUCCESS}


class ForceFailure(_Map):
    """FAILURE whatever the finished child returned."""

    table = {SUCCESS: FAILURE}

    def decide(self) -> Status:
        status = super().decide()
        if status is FAILURE:
            return self.fail(f"forced failure after {self.decorated.name}")
        return status


class OneShot(_Decorator):
    """Runs the child to completion once; afterwards returns that result without ticking it."""

    def __init__(self, name: str, child: behaviour.Behaviour) -> None:
        super().__init__(name, child)
        self.result: Status | None = None

    def tick_fast(self) -> Status:
        if self.result is not None:
            self.status = self.result
            return self.result
        status = super().tick_fast()
        if status is not RUNNING:
            self.result = status
        return status

    def decide(self) -> Status:
        return tick_child(self.decorated)
