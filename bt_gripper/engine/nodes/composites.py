"""Composites: py_trees' sequence and selector (with or without memory), parallel, and guard.

Halting order is py_trees': a running child that a composite no longer reaches is stopped in
the same tick, before the composite returns and before any later sibling is ticked; a stopped
composite stops its children before its own ``terminate``.
"""

from __future__ import annotations

from typing import Any

from py_trees import behaviour, common, composites

from ..spec import Field, Manifest
from .base import FAILURE, SUCCESS, Gate, NodeMixin, Status

Kids = list[behaviour.Behaviour]
_MEMORY = Field("boolean", "remember the running child across ticks", default=True, refs=False)


class Sequence(composites.Sequence):
    """Children in order; FAILURE at the first failure, SUCCESS when all succeed (py_trees').

    With memory (``sequence``), a running child is resumed on the next tick. Without memory
    (``reactive_sequence``), earlier children are re-ticked every tick, and a child that was
    running and is no longer reached is halted.
    """

    MANIFEST = Manifest(
        "sequence",
        "children in order; FAILURE at the first failure",
        params={"memory": _MEMORY},
        category="composite",
        children="list",
        flow="sequence",
    )

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        return cls(name=name, memory=values["memory"], children=children)


class Selector(composites.Selector):
    """Children in order until one does not fail (``selector`` / ``fallback``; py_trees').

    FAILURE when every child failed. Without memory (``reactive_selector``), higher-priority
    children are re-ticked every tick and a running lower-priority child is halted as soon as
    a higher one runs or succeeds.
    """

    MANIFEST = Manifest(
        "selector",
        "children in order until one does not fail",
        params={"memory": _MEMORY},
        category="composite",
        children="list",
        flow="selector",
    )

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        return cls(name=name, memory=values["memory"], children=children)


class Parallel(Gate, NodeMixin, composites.Parallel):
    """py_trees' parallel, but no child is ticked once the outcome is decided in a tick.

    Own subclass because py_trees' ticks every child before it decides, so a child after a
    failing one would still act (send a command) in the tick that ends the parallel.

    FAILURE as soon as one child fails (the others are halted, and later children do nothing in
    that tick); SUCCESS when all children succeeded (``success: all``, finished children are not
    ticked again) or as soon as one did (``success: one``, the others halted); RUNNING otherwise.
    """

    MANIFEST = Manifest(
        "parallel",
        "ticks all children; FAILURE as soon as one fails",
        params={
            "success": Field(
                "string",
                "SUCCESS when all children or one child succeeded",
                "all",
                choices=("all", "one"),
                refs=False,
            )
        },
        category="composite",
        children="list",
        flow="parallel",
    )

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        return cls(name, success_on_all=values["success"] != "one", children=children)

    def __init__(self, name: str, *, success_on_all: bool, children: list[behaviour.Behaviour]) -> None:
        policy = (
            common.ParallelPolicy.SuccessOnAll(synchronise=True)
            if success_on_all
            else common.ParallelPolicy.SuccessOnOne()
        )
        super().__init__(name=name, policy=policy, children=children)
        self.spec = {}
        self.success_on_all = success_on_all

    def setup(self, **kwargs: Any) -> None:
        NodeMixin.setup(self, **kwargs)
        composites.Parallel.setup(self, **kwargs)

    def child_done(self, child: behaviour.Behaviour) -> None:
        """Called by the run's visitor when ``child`` has been ticked: a decided outcome closes
        the gate (RUNNING) for the children after it, until the parallel finishes."""
        status = child.status
        if status is FAILURE or (status is SUCCESS and not self.success_on_all):
            self.close_gate()

    def initialise(self) -> None:
        self.open_gate()

    def terminate(self, new_status: Status) -> None:
        self.open_gate()


class Guard(NodeMixin, composites.Sequence):
    """Ticks ``condition`` every tick; the child runs only while it succeeds.

    Own subclass because py_trees' ``EternalGuard`` takes a Python callable, not a condition
    node; this is py_trees' reactive sequence of the two with the guard's failure report.
    Returns the child's status while the condition succeeds; FAILURE (halting the child) when
    the condition fails; RUNNING, with the child halted, while the condition runs.
    """

    MANIFEST = Manifest(
        "guard",
        "ticks condition every tick; while it fails, the child is halted and the guard fails",
        category="decorator",
        children="guard",
        flow="sequence",
    )

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        return cls(name, condition=children[0], child=children[1])

    def __init__(self, name: str, *, condition: behaviour.Behaviour, child: behaviour.Behaviour) -> None:
        super().__init__(name=name, memory=False, children=[condition, child])
        self.spec = {}

    def terminate(self, new_status: Status) -> None:
        condition = self.children[0]
        if new_status is FAILURE and condition.status is FAILURE:
            self.fail(f"guard condition failed: {condition.feedback_message or condition.name}")
