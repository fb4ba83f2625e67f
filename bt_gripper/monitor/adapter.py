"""The one place the monitor touches the engine: what it reads of a run, and how.

Everything else in :mod:`bt_gripper.monitor` works on the plain data made here, so when the
runner or the loader change, only this module needs re-pointing. What it relies on:

- a loaded tree: ``iter_nodes()`` (parents first), node attributes ``name``, ``path`` (or the
  parent chain), ``kind``, ``spec``, ``children``, ``status``, ``feedback_message``;
- a runner: ``tree``, ``ticks`` (ticks done), ``clock.now()``, ``tick_s`` (compute time of each
  tick), ``overruns``, ``blackboard._storage``, ``request_stop(reason)``, ``robot``, and its
  recorder's ``event(kind, **fields)``, ``tick`` and ``time_s`` (the tick's tree time);
- a robot: ``observe()`` (:meth:`drivers.base.Robot.observe`: the newest gripper and finger
  states and tactile frame the run read, its safety layer's once-per-tick reads included).

Reading must never disturb the run. The tick thread only copies references here (statuses,
feedback, the blackboard dict, the last tactile frame the run read); JSON and image work happen
in the monitor's server process. The monitor never calls a device: a real driver's ``state()``
hands a pending fault to its caller once, so a second reader could swallow it, and the
simulated camera renders a frame when asked, which would change the run.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from py_trees import behaviour

from drivers.base import Observation

from ..engine.context import node_path

# Device events the monitor's log shows; anything else is still kept by the state (defensive).
TACTILE_PERIOD_S = 0.1  # frames handed to the monitor at most 10 Hz
NAN = float("nan")


SETPOINT_PORT = "setpoint"
"""A skill that declares this output regulates the contact area to its value (``mpc_grasp``)."""
AREA_PORT = "contact_area"
"""... and writes each measured area under this one."""


@dataclass
class NodeInfo:
    """A node of the tree as the page draws it."""

    path: str
    name: str
    kind: str
    depth: int
    parent: str | None
    skill: str | None = None
    setpoint_key: str | None = None  # where its declared setpoint output goes on the blackboard
    area_key: str | None = None  # where its declared contact-area output goes
    params: dict[str, Any] = field(default_factory=dict)


def tree_model(tree: Any) -> list[NodeInfo]:
    """The tree's nodes in drawing order, with what the page shows of each."""
    out: list[NodeInfo] = []
    for node in tree.iter_nodes():
        path = node_path(node)
        spec = dict(getattr(node, "spec", {}) or {})
        kind = str(getattr(node, "kind", "") or type(node).__name__)
        manifest = getattr(node, "MANIFEST", None)
        outputs = {port: node.output_key(port) for port in getattr(manifest, "outputs", {})}
        out.append(_node_info(path, str(node.name), kind, spec, ("skill", "subtree"), outputs))
    return out


def tree_model_from_record(resolved: dict[str, Any]) -> list[NodeInfo]:
    """The same from a run record's ``tree.yaml`` (the loader's ``resolved()`` data); a skill's
    outputs are those its manifest declares, under the node's ``out:`` renames."""
    from bt_gripper.engine.registry import builtin_registry

    registry = builtin_registry()
    out: list[NodeInfo] = []

    def walk(node: dict[str, Any], parent: str | None) -> None:
        ((kind, body),) = node.items()
        path = f"{parent}/{body['name']}" if parent else str(body["name"])
        skill = body.get("skill")
        manifest = registry.manifest(skill) if isinstance(skill, str) else None
        renamed = body.get("out") if isinstance(body.get("out"), dict) else {}
        declared = getattr(manifest, "outputs", {})
        outputs = {port: str(renamed.get(port, p.key)) for port, p in declared.items()}
        skip = ("name", "skill", "subtree", "child", "children", "condition")
        out.append(_node_info(path, str(body["name"]), kind, body, skip, outputs))
        for key in ("condition", "child"):
            if isinstance(body.get(key), dict):
                walk(body[key], path)
        for child in body.get("children", []) or []:
            walk(child, path)

    walk(resolved["root"], None)
    return out


def _node_info(path: str, name: str, kind: str, body: dict[str, Any], skip: tuple[str, ...],
               outputs: dict[str, str]) -> NodeInfo:
    skill = body.get("skill") if isinstance(body.get("skill"), str) else None
    params = {k: v for k, v in body.items() if k not in skip and _plain(v)}
    return NodeInfo(path, name, kind, path.count("/"), path.rpartition("/")[0] or None, skill,
                    outputs.get(SETPOINT_PORT), outputs.get(AREA_PORT), params)


def _plain(v: Any) -> bool:
    return (
        v is None
        or isinstance(v, (bool, int, float, str))
        or (isinstance(v, list) and all(isinstance(x, (bool, int, float, str)) for x in v))
    )


@dataclass
class Robot:
    """Gripper and finger readings of one tick (NaN where unknown)."""

    width_mm: float = float("nan")
    left_mm: float = float("nan")
    right_mm: float = float("nan")
    left_deg: float = float("nan")
    right_deg: float = float("nan")


@dataclass
class TickSnapshot:
    """What the tick thread hands over after one tick: references and numbers only."""

    tick: int
    t: float
    compute_s: float
    overruns: int
    statuses: list[Any]  # py_trees Status per node, in tree_model order
    feedback: list[str]
    blackboard: dict[str, Any]
    events: list[dict[str, Any]]
    robot: Robot
    frame: Any = None  # the last TactileFrame the run read, when due (<= 10 Hz)


class RunTap:
    """Collects a run's events and hands a snapshot per tick to each sink.

    Made with the run's recorder before the run starts (so no event is missed); bound to the
    runner at its first tick. Each sink is called on the tick thread with a
    :class:`TickSnapshot` and must only store it (a list append).
    """

    def __init__(self, recorder: Any, sinks: list[Callable[[TickSnapshot], None]]) -> None:
        self.sinks = sinks
        self._events: list[dict[str, Any]] = []
        self._nodes: list[behaviour.Behaviour] = []
        self._bound: Any = None
        self._frame_sent_t = -1e9
        self._last_frame_number: Any = -1
        self._robot: Any = None
        self._unwrap: list[Callable[[], None]] = []
        self._wrap_recorder(recorder)

    # -- taps -------------------------------------------------------------------------------
    def _wrap_recorder(self, recorder: Any) -> None:
        """Every event the runner records also reaches the monitor (same kinds and fields)."""
        original = recorder.event
        events = self._events

        def event(kind: str, **fields: Any) -> None:
            original(kind, **fields)
            events.append({"tick": recorder.tick, "t": recorder.time_s, "kind": kind, **fields})

        recorder.event = event
        self._unwrap.append(lambda: setattr(recorder, "event", original))

    def bind(self, runner: Any) -> None:
        """Start reading ``runner``: its nodes and its robot (once)."""
        self._bound = runner
        self._nodes = list(runner.tree.iter_nodes())
        self._robot = getattr(runner, "robot", None)

    def detach(self) -> None:
        """Undo the tap (the recorder behaves as before)."""
        for undo in reversed(self._unwrap):
            with contextlib.suppress(AttributeError):
                undo()
        self._unwrap.clear()

    # -- per tick ---------------------------------------------------------------------------
    def on_tick(self, runner: Any) -> None:
        """Build this tick's snapshot (cheap: lists of references) and hand it to the sinks."""
        if self._bound is not runner:
            self.bind(runner)
        nodes = self._nodes
        events = self._events[:]
        self._events.clear()
        # the tick's own tree time (on a wall clock, now() has moved on by the compute time)
        recorder = runner.recorder
        t = float(recorder.time_s if hasattr(recorder, "time_s") else runner.clock.now())
        seen = self._observe()
        frame = None
        f = seen.frame
        if f is not None and t - self._frame_sent_t >= TACTILE_PERIOD_S - 1e-9:
            number = getattr(f, "frame_number", None)
            if number != self._last_frame_number:
                frame, self._frame_sent_t, self._last_frame_number = f, t, number
        tick_s = getattr(runner, "tick_s", None)
        snap = TickSnapshot(
            tick=runner.ticks - 1,
            t=t,
            compute_s=tick_s[-1] if tick_s else 0.0,
            overruns=getattr(runner, "overruns", 0),
            statuses=[n.status for n in nodes],
            feedback=[n.feedback_message for n in nodes],
            blackboard=_storage(runner),
            events=events,
            robot=_readings(seen),
            frame=frame,
        )
        for sink in self.sinks:
            sink(snap)

    def pending_events(self) -> list[dict[str, Any]]:
        """Events recorded after the last tick (halt, safe stop, end), taken once."""
        events = self._events[:]
        self._events.clear()
        return events

    def _observe(self) -> Observation:
        """The robot's newest readings (:class:`drivers.base.Observation`), or none."""
        observe = getattr(self._robot, "observe", None)
        return observe() if observe is not None else Observation()


def _readings(seen: Observation) -> Robot:
    """The plotted numbers of an observation (NaN where a device has no reading)."""
    g, f = seen.gripper, seen.fingers
    width = float(g.width_mm) if g is not None else NAN
    if f is None:
        return Robot(width)
    left, right = f.left, f.right
    return Robot(width, float(left.extension_mm), float(right.extension_mm),
                 float(left.angle_deg), float(right.angle_deg))


def _storage(runner: Any) -> dict[str, Any]:
    """A shallow copy of the blackboard's entries (py_trees keys, with a leading slash)."""
    bb = runner.blackboard
    raw = getattr(bb, "raw", None)
    if callable(raw):
        return dict(raw())
    return {"/" + k: v for k, v in bb.snapshot().items()}  # slower, but any blackboard has it


def status_name(status: Any) -> str:
    return str(getattr(status, "name", status))


def request_stop(runner: Any, reason: str) -> None:
    """Ask the run to end after the current tick (the monitor's halt)."""
    runner.request_stop(reason)


def blackboard_items(storage: dict[str, Any]) -> dict[str, Any]:
    """Blackboard keys as the tree writes them (py_trees stores them with a leading slash)."""
    return {k.lstrip("/"): v for k, v in storage.items()}


def jsonable(value: Any) -> Any:
    """The record's JSON rendering of a value (arrays summarised)."""
    from bt_gripper.engine.records import jsonable as _jsonable

    return _jsonable(value)


def read_events(run_dir: Any) -> list[dict[str, Any]]:
    from bt_gripper.engine.records import read_events as _read

    return _read(run_dir)
