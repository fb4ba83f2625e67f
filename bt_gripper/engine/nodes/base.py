"""Shared machinery of our nodes: a direct (non-generator) tick, contained exceptions, refs.

py_trees ticks through generators and logs on every call; our nodes keep the py_trees classes
(so display, visitors and ``tick_once`` work) but tick through :meth:`NodeMixin.tick_fast`,
which composites call directly. A plain py_trees behaviour inside our composites is ticked
through its own generator.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from py_trees import behaviour, common

from ..context import RunContext, describe_exception, is_device_error

Status = common.Status
RUNNING, SUCCESS, FAILURE, INVALID = Status.RUNNING, Status.SUCCESS, Status.FAILURE, Status.INVALID


@dataclass(frozen=True)
class Ref:
    """A value read from the blackboard key ``key`` when the node starts (``"{key}"`` in YAML)."""

    key: str

    def __str__(self) -> str:
        return "{" + self.key + "}"


class MissingKeyError(LookupError):
    """A ``{key}`` reference names a blackboard key that is not set."""


def resolve_refs(value: Any, ctx: RunContext) -> Any:
    """``value`` with every :class:`Ref` replaced by its blackboard value."""
    if isinstance(value, Ref):
        if not ctx.blackboard.exists(value.key):
            raise MissingKeyError(f"blackboard key '{value.key}' is not set")
        return ctx.blackboard.get(value.key)
    if isinstance(value, list):
        return [resolve_refs(v, ctx) for v in value]
    if isinstance(value, dict):
        return {k: resolve_refs(v, ctx) for k, v in value.items()}
    return value


def has_refs(value: Any) -> bool:
    if isinstance(value, Ref):
        return True
    if isinstance(value, list):
        return any(has_refs(v) for v in value)
    if isinstance(value, dict):
        return any(has_refs(v) for v in value.values())
    return False


def tick_child(child: behaviour.Behaviour) -> Status:
    """Tick ``child`` once and return its status."""
    fast = getattr(child, "tick_fast", None)
    if fast is not None:
        return fast()  # type: ignore[no-any-return]
    for _ in child.tick():
        pass
    return child.status


def halt(node: behaviour.Behaviour, ctx: RunContext | None) -> None:
    """Stop ``node`` with INVALID (a halt); an exception in its terminate is noted, not raised."""
    if node.status is INVALID:
        return
    try:
        node.stop(INVALID)
    except Exception as exc:
        node.status = INVALID
        if ctx is None:
            raise
        ctx.note_failure(node, f"while halting: {describe_exception(exc)}", exc=exc)


class NodeMixin:
    """What every node of ours has: a stable path, its resolved spec, the run context."""

    path: str = ""
    kind: str = ""
    spec: dict[str, Any]
    ctx: RunContext | None = None
    feedback_message: str
    status: Status

    def setup(self, **kwargs: Any) -> None:
        """Receive the run context (``ctx``); no I/O here."""
        ctx = kwargs.get("ctx")
        if ctx is not None:
            self.ctx = ctx

    def tick(self) -> Iterator[behaviour.Behaviour]:
        self.tick_fast()
        yield self  # type: ignore[misc]

    def tick_fast(self) -> Status:
        raise NotImplementedError

    def now(self) -> float:
        return self.ctx.now() if self.ctx is not None else 0.0

    def fail(self, reason: str) -> Status:
        """Set the reason, note the failure for the run's report, return FAILURE."""
        self.feedback_message = reason
        if self.ctx is not None:
            self.ctx.note_failure(self, reason)  # type: ignore[arg-type]
        return FAILURE

    def contain(self, exc: Exception) -> Status:
        """An exception in this node: it fails with a report; the exception goes no further.

        A device fault is not contained: it ends the tick, and the runner stops the run (no
        fallback may drive a faulty device).
        """
        if is_device_error(exc):
            raise exc
        reason = describe_exception(exc)
        self.feedback_message = reason
        if self.ctx is None:
            raise exc
        self.ctx.note_failure(self, reason, exc=exc)  # type: ignore[arg-type]
        return FAILURE


class Leaf(NodeMixin, behaviour.Behaviour):
    """A leaf: ``initialise`` on start, ``update`` every tick, ``terminate`` on finish or halt.

    An exception in any of them becomes FAILURE with a failure report.
    """

    def __init__(self, name: str) -> None:
        super().__init__(name=name)
        self.spec = {}

    def tick_fast(self) -> Status:
        try:
            if self.status is not RUNNING:
                self.initialise()
            status = self.update()
            if status not in (RUNNING, SUCCESS, FAILURE):
                raise TypeError(f"update() returned {status!r}, not a Status")
        except Exception as exc:
            status = self.contain(exc)
        if status is not RUNNING:
            self.stop(status)
        self.status = status
        return status

    def stop(self, new_status: Status = INVALID) -> None:
        try:
            self.terminate(new_status)
        except Exception as exc:
            self.status = new_status
            self.contain(exc)
        self.status = new_status
