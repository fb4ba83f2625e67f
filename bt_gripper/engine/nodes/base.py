"""What our nodes share: the run context, blackboard clients, gates, contained exceptions, refs.

py_trees ticks every node (``BehaviourTree.tick``); our classes only fill in py_trees'
``initialise``/``update``/``terminate`` hooks, so a plain py_trees behaviour runs inside our
composites and decorators, and ours inside py_trees'.

Gates: a parallel whose outcome is decided, a timeout that has expired and a delay that is still
waiting must keep the nodes below them from working in this tick, but py_trees' composites and
decorators tick their children regardless. Such a node is a :class:`Gate`; while it is closed,
a leaf below it does nothing and returns the gate's ``hold`` status (RUNNING: it is halted later
in this tick; INVALID: it has not started). The run context counts the closed gates, so a leaf
looks further only while one is closed.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from py_trees import behaviour, common

from ..blackboard import KeyAccess
from ..context import RunContext, describe_exception, is_device_error, node_path

Status = common.Status
RUNNING, SUCCESS, FAILURE, INVALID = Status.RUNNING, Status.SUCCESS, Status.FAILURE, Status.INVALID
_RESULTS = (RUNNING, SUCCESS, FAILURE)


@dataclass(frozen=True)
class Ref:
    """A value read from the blackboard key ``key`` when the node starts (``"{key}"`` in YAML)."""

    key: str

    def __str__(self) -> str:
        return "{" + self.key + "}"


class MissingKeyError(LookupError):
    """A ``{key}`` reference names a blackboard key that is not set."""


_UNSET = object()


def resolve_refs(value: Any, bb: KeyAccess) -> Any:
    """``value`` with every :class:`Ref` replaced by its blackboard value (read through ``bb``)."""
    if isinstance(value, Ref):
        found = bb.get(value.key, _UNSET)
        if found is _UNSET:
            raise MissingKeyError(f"blackboard key '{value.key}' is not set")
        return found
    if isinstance(value, list):
        return [resolve_refs(v, bb) for v in value]
    if isinstance(value, dict):
        return {k: resolve_refs(v, bb) for k, v in value.items()}
    return value


def has_refs(value: Any) -> bool:
    if isinstance(value, Ref):
        return True
    if isinstance(value, list):
        return any(has_refs(v) for v in value)
    if isinstance(value, dict):
        return any(has_refs(v) for v in value.values())
    return False


def ref_keys(value: Any) -> set[str]:
    """The blackboard keys that the refs in ``value`` read."""
    if isinstance(value, Ref):
        return {value.key}
    if isinstance(value, list):
        return set().union(*(ref_keys(v) for v in value)) if value else set()
    if isinstance(value, dict):
        return set().union(*(ref_keys(v) for v in value.values())) if value else set()
    return set()


class Gate:
    """A node that can hold back the nodes below it (see the module docstring)."""

    hold: Status = RUNNING
    closed: bool = False
    ctx: RunContext | None

    def close_gate(self) -> None:
        if not self.closed:
            self.closed = True
            if self.ctx is not None:
                self.ctx.closed_gates += 1

    def open_gate(self) -> None:
        if self.closed:
            self.closed = False
            if self.ctx is not None:
                self.ctx.closed_gates -= 1


def gates_of(node: behaviour.Behaviour) -> tuple[Gate, ...]:
    """The ancestors of ``node`` that can hold it back, nearest first."""
    found = []
    parent = node.parent
    while parent is not None:
        if isinstance(parent, Gate):
            found.append(parent)
        parent = parent.parent
    return tuple(found)


def closed_gate(gates: tuple[Gate, ...]) -> Status | None:
    """The hold status of the first closed gate, or None when all are open."""
    for gate in gates:
        if gate.closed:
            return gate.hold
    return None


def halt(node: behaviour.Behaviour, ctx: RunContext | None) -> None:
    """Stop ``node`` with INVALID (a halt; py_trees stops its children first)."""
    if node.status is INVALID:
        return
    try:
        node.stop(INVALID)
    except Exception as exc:
        node.status = INVALID
        if ctx is None:
            raise
        ctx.note_failure(node, f"while halting: {describe_exception(exc)}", exc=exc)


class TimeLeftFeedback:
    """``feedback_message`` as "0.42 s left" from :attr:`time_left_s`, formatted only when read.

    A wait or a timeout has new words every tick, but they are read only when a status changes
    (the record) or a person looks (``--step``); formatting them every tick cost more than the
    rest of the node.
    """

    time_left_s: float | None = None
    _feedback = ""

    @property
    def feedback_message(self) -> str:
        left_s = self.time_left_s
        return self._feedback if left_s is None else f"{max(0.0, left_s):.2f} s left"

    @feedback_message.setter
    def feedback_message(self, text: str) -> None:
        self._feedback, self.time_left_s = text, None


class NodeMixin:
    """What every node of ours has: a stable path, its resolved spec, the run context, a client.

    The run hands the context to every node through ``setup(ctx=...)`` (py_trees' setup); the
    node then registers its blackboard keys (:meth:`blackboard_keys`) with a client of its own.
    """

    path: str = ""
    kind: str = ""
    spec: dict[str, Any]
    ctx: RunContext | None = None
    bb: KeyAccess
    feedback_message: str
    status: Status
    name: str
    blackboards: list[Any]

    def blackboard_keys(self) -> tuple[set[str], set[str]]:
        """(keys read, keys written) by this node; the client allows these and no others."""
        return set(), set()

    def setup(self, **kwargs: Any) -> None:
        """Receive the run context (``ctx``) and register the blackboard keys; no I/O here."""
        ctx = kwargs.get("ctx")
        if ctx is not None:
            self.ctx = ctx
        reads, writes = self.blackboard_keys()
        self.bb = KeyAccess(node_path(self), reads, writes)  # type: ignore[arg-type]
        self.blackboards = [self.bb.client]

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

        A device fault is not contained: the node records itself as its source and re-raises, the
        tick ends there (no other branch is ticked) and the runner ends the run.
        """
        if self.ctx is None:
            raise exc
        if is_device_error(exc):
            self.ctx.raise_through(self, exc)  # type: ignore[arg-type]
            raise exc
        reason = describe_exception(exc)
        self.feedback_message = reason
        self.ctx.note_failure(self, reason, exc=exc)  # type: ignore[arg-type]
        return FAILURE


class Leaf(NodeMixin, behaviour.Behaviour):
    """A leaf in py_trees' lifecycle, with every exception turned into FAILURE and a report.

    Subclasses implement :meth:`begin` (the work of starting, run by ``initialise``; while a gate
    above holds the node back it is deferred to the first ``update`` after the gate opens),
    :meth:`poll` (run by ``update`` every tick; returns RUNNING, SUCCESS or FAILURE) and
    :meth:`end` (run by ``terminate``: on success, failure, or INVALID for a halt).
    """

    def __init__(self, name: str) -> None:
        super().__init__(name=name)
        self.spec = {}
        self._gates: tuple[Gate, ...] = ()
        self._pending = False  # started by py_trees (initialise) but begin() deferred by a gate
        self._error: Exception | None = None  # raised by begin(), reported by update()

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self._gates = gates_of(self)

    # -- for subclasses ---------------------------------------------------------------------
    def begin(self) -> None:
        """Begin an activation (read references, send commands)."""

    def poll(self) -> Status:
        raise NotImplementedError

    def end(self, new_status: Status) -> None:
        """End an activation: ``new_status`` is SUCCESS, FAILURE, or INVALID for a halt."""

    # -- py_trees hooks ---------------------------------------------------------------------
    def _held(self) -> Status | None:
        ctx = self.ctx
        if ctx is not None and ctx.closed_gates and self._gates:
            return closed_gate(self._gates)
        return None

    def _begin(self) -> None:
        self._pending, self._error = False, None
        try:
            self.begin()
        except Exception as exc:
            if is_device_error(exc):
                self.contain(exc)  # re-raises: a device fault ends the tick here
            self._error = exc

    def initialise(self) -> None:
        if self._held() is not None:
            self._pending = True
            return
        self._begin()

    def update(self) -> Status:
        ctx = self.ctx
        if ctx is not None and ctx.closed_gates and self._gates:  # inline: every leaf, every tick
            held = closed_gate(self._gates)
            if held is not None:
                return held
        if self._pending:
            self._begin()
        if self._error is not None:
            exc, self._error = self._error, None
            return self.contain(exc)
        try:
            status = self.poll()
            if status not in _RESULTS:
                raise TypeError(f"{type(self).__name__}.poll() returned {status!r}, not a Status")
            return status
        except Exception as exc:
            return self.contain(exc)

    def terminate(self, new_status: Status) -> None:
        if self._pending:  # never started (held back by a gate): nothing to end
            self._pending = False
            return
        try:
            self.end(new_status)
        except Exception as exc:
            if new_status is not INVALID:
                self.contain(exc)
            elif self.ctx is not None:  # a halt goes on: note the failure, halt the rest
                self.ctx.note_failure(self, f"while halting: {describe_exception(exc)}", exc=exc)
            else:
                raise


def contain_plain(node: behaviour.Behaviour, ctx: RunContext) -> None:
    """Give a plain py_trees leaf (not one of ours) the run's exception containment and gates.

    Its own ``initialise``/``update``/``terminate`` are wrapped on the instance: an exception
    there becomes FAILURE with a failure report naming the node (a device fault is re-raised),
    and a closed gate above it holds it back like our leaves. Its class and its tick are left
    alone.
    """
    if getattr(node, "_bt_contained", False) or node.children:
        return
    initialise, update, terminate = node.initialise, node.update, node.terminate
    gates = gates_of(node)
    state = {"error": None, "held": False}

    def note(exc: Exception) -> Status:
        if is_device_error(exc):
            ctx.raise_through(node, exc)
            raise exc
        node.feedback_message = describe_exception(exc)
        ctx.note_failure(node, node.feedback_message, exc=exc)
        return FAILURE

    def wrapped_initialise() -> None:
        state["error"] = None
        state["held"] = bool(ctx.closed_gates and gates) and closed_gate(gates) is not None
        if state["held"]:
            return
        try:
            initialise()
        except Exception as exc:
            state["error"] = exc

    def wrapped_update() -> Status:
        if ctx.closed_gates and gates:
            held = closed_gate(gates)
            if held is not None:
                return held
        if state["held"]:  # held back when it started: start it now
            wrapped_initialise()
        if state["error"] is not None:
            exc, state["error"] = state["error"], None
            return note(exc)  # type: ignore[arg-type]
        try:
            return update()
        except Exception as exc:
            return note(exc)

    def wrapped_terminate(new_status: Status) -> None:
        if state["held"]:
            state["held"] = False
            return
        try:
            terminate(new_status)
        except Exception as exc:
            if new_status is not INVALID:
                note(exc)
            else:
                ctx.note_failure(node, f"while halting: {describe_exception(exc)}", exc=exc)

    node.initialise = wrapped_initialise  # type: ignore[method-assign]
    node.update = wrapped_update  # type: ignore[method-assign]
    node.terminate = wrapped_terminate  # type: ignore[method-assign]
    node._bt_contained = True  # type: ignore[attr-defined]


def tick_again(node: behaviour.Behaviour, visit: Callable[[behaviour.Behaviour], None] | None) -> None:
    """Tick ``node`` once more within this tick (a retry's next attempt), showing the tree's
    visitors every node it ticks, as ``BehaviourTree.tick`` would."""
    for ticked in node.tick():
        if visit is not None:
            visit(ticked)


def iter_nodes(root: behaviour.Behaviour) -> Iterable[behaviour.Behaviour]:
    """``root`` and its descendants, parents first."""
    stack = [root]
    while stack:
        node = stack.pop()
        yield node
        stack.extend(reversed(node.children))
