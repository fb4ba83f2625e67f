"""Composites: sequence and selector (with or without memory), parallel, guard.

Halting order: a running child that a composite no longer reaches is halted in the same tick,
before the composite returns and before any later sibling is ticked; halts go children first.
"""

from __future__ import annotations

from py_trees import behaviour, common, composites

from .base import FAILURE, INVALID, RUNNING, SUCCESS, NodeMixin, Status, halt, tick_child


class _CompositeMixin(NodeMixin):
    children: list[behaviour.Behaviour]
    current_child: behaviour.Behaviour | None

    def _restart(self) -> None:
        for child in self.children:
            if child.status is RUNNING:
                halt(child, self.ctx)
            child.status = INVALID
        self.current_child = None

    def _halt_running(self, start: int = 0) -> None:
        for child in self.children[start:]:
            if child.status is RUNNING:
                halt(child, self.ctx)

    def stop(self, new_status: Status = INVALID) -> None:
        self._halt_running()
        if new_status is INVALID:
            for child in self.children:
                child.status = INVALID
            self.current_child = None
        self.terminate(new_status)  # type: ignore[attr-defined]
        self.status = new_status

    def _finish(self, status: Status) -> Status:
        self.stop(status)
        return status


class _InOrder(_CompositeMixin):
    """Ticks children in order while they return ``PASS``; the first child that neither passes
    nor runs ends it with ``DECIDED``; when every child passed, it returns ``PASS``.

    A sequence passes on SUCCESS (and fails at the first failure), a selector passes on
    FAILURE (and succeeds at the first success).
    """

    PASS: Status
    DECIDED: Status
    memory: bool
    _index: int

    def tick_fast(self) -> Status:
        if self.status is not RUNNING:
            self._restart()
            self._index = 0
        start = self._index if self.memory else 0
        children = self.children
        for i in range(start, len(children)):
            child = children[i]
            status = tick_child(child)
            if status is self.PASS:
                continue
            self.current_child = child
            if not self.memory:
                self._halt_running(i + 1)
            if status is RUNNING:
                self._index = i
                self.status = RUNNING
                return RUNNING
            return self._finish(self.DECIDED)
        self.current_child = children[-1] if children else None
        return self._finish(self.PASS)


class Sequence(_InOrder, composites.Sequence):
    """Children in order; FAILURE at the first failure, SUCCESS when all succeed.

    With memory (``sequence``), a running child is resumed on the next tick. Without memory
    (``reactive_sequence``), earlier children are re-ticked every tick, and a child that was
    running and is no longer reached is halted.
    """

    PASS, DECIDED = SUCCESS, FAILURE

    def __init__(self, name: str, *, memory: bool, children: list[behaviour.Behaviour]) -> None:
        super().__init__(name=name, memory=memory, children=children)
        self.spec = {}
        self._index = 0


class Selector(_InOrder, composites.Selector):
    """Children in order until one does not fail (``selector`` / ``fallback``).

    FAILURE when every child failed. Without memory (``reactive_selector``), higher-priority
    children are re-ticked every tick and a running lower-priority child is halted as soon as
    a higher one runs or succeeds.
    """

    PASS, DECIDED = FAILURE, SUCCESS

    def __init__(self, name: str, *, memory: bool, children: list[behaviour.Behaviour]) -> None:
        super().__init__(name=name, memory=memory, children=children)
        self.spec = {}
        self._index = 0


class Parallel(_CompositeMixin, composites.Parallel):
    """Ticks every unfinished child each tick.

    FAILURE as soon as one child fails (the others are halted, and later children are not
    ticked in that tick); SUCCESS when all children succeeded (``success: all``) or as soon as
    one did (``success: one``, the others halted); RUNNING otherwise.
    """

    def __init__(self, name: str, *, success_on_all: bool, children: list[behaviour.Behaviour]) -> None:
        policy = (
            common.ParallelPolicy.SuccessOnAll(synchronise=True)
            if success_on_all
            else common.ParallelPolicy.SuccessOnOne()
        )
        super().__init__(name=name, policy=policy, children=children)
        self.spec = {}
        self.success_on_all = success_on_all

    def tick_fast(self) -> Status:
        if self.status is not RUNNING:
            self._restart()
        all_done = True
        for child in self.children:
            if child.status is SUCCESS:
                continue  # finished in this activation: not ticked again
            status = tick_child(child)
            if status is FAILURE:
                self.current_child = child
                return self._finish(FAILURE)
            if status is SUCCESS:
                if not self.success_on_all:
                    self.current_child = child
                    return self._finish(SUCCESS)
            else:
                all_done = False
        if all_done:
            self.current_child = self.children[-1] if self.children else None
            return self._finish(SUCCESS)
        self.status = RUNNING
        return RUNNING


class Guard(_CompositeMixin, composites.Composite):
    """Ticks ``condition`` every tick; the child runs only while it succeeds.

    Returns the child's status while the condition succeeds; FAILURE (halting the child) when
    the condition fails; RUNNING, without ticking the child, while the condition runs.
    """

    def __init__(self, name: str, *, condition: behaviour.Behaviour, child: behaviour.Behaviour) -> None:
        super().__init__(name=name, children=[condition, child])
        self.spec = {}

    def tick_fast(self) -> Status:
        condition, child = self.children
        if self.status is not RUNNING:
            self._restart()
        verdict = tick_child(condition)
        if verdict is FAILURE:
            halt(child, self.ctx)
            self.current_child = condition
            self.fail(f"guard condition failed: {condition.feedback_message or condition.name}")
            return self._finish(FAILURE)
        if verdict is RUNNING:
            self.current_child = condition
            self.status = RUNNING
            return RUNNING
        self.current_child = child
        status = tick_child(child)
        if status is RUNNING:
            self.status = RUNNING
            return RUNNING
        return self._finish(status)
