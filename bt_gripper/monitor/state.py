"""The monitor's view of a run, folded from tick snapshots (live) or a run record (replay).

Both sources give the same state: node statuses and feedback, the blackboard, the plot series
(contact area and its setpoint, gripper width and the MPC's target width, finger extension
and angle, tick compute time) and the log of faults, refusals, halts and failures. Events are
read defensively: unknown kinds and missing fields are skipped, never an error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from .adapter import NAN, NodeInfo, Robot, TickSnapshot, blackboard_items, jsonable, status_name

# One plot row: what the page's plots and `plot` draw, per tick.
SERIES_COLUMNS = (
    "t",
    "area_px",
    "c_desired_px",
    "width_mm",
    "target_width_mm",
    "left_mm",
    "right_mm",
    "left_deg",
    "right_deg",
    "compute_ms",
)
LOG_KINDS = ("fault", "refused", "safe_stop", "end")


@dataclass
class MonitorData:
    """What the server shows: the tree, and its run (live) or its record (replay).

    Plain data (it is pickled to the server's process): the tree's nodes, the configuration
    (for the contact measurement), and for a replay the record's snapshots and frames.
    """

    tree_name: str
    rate_hz: float
    nodes: list[NodeInfo]
    config: dict[str, Any]
    mode: str = "live"  # live | replay
    snapshots: list[TickSnapshot] = field(default_factory=list)  # replay
    frames: list[Any] = field(default_factory=list)  # replay: recording.RecordedFrame
    summary: dict[str, Any] = field(default_factory=dict)
    start_paused: bool = False  # live: the run waits at its first tick


@dataclass
class LogEntry:
    tick: int
    t: float
    kind: str
    text: str


@dataclass
class RunState:
    """Everything the page shows, at the latest tick folded in."""

    nodes: list[NodeInfo]
    tick: int = -1
    t: float = 0.0
    status: dict[str, str] = field(default_factory=dict)
    feedback: dict[str, str] = field(default_factory=dict)
    blackboard: dict[str, Any] = field(default_factory=dict)
    series: list[tuple[float, ...]] = field(default_factory=list)
    log: list[LogEntry] = field(default_factory=list)
    overruns: int = 0
    ended: bool = False
    outcome: str | None = None
    reason: str | None = None
    _area: float = NAN
    _target: float = NAN
    _setpoints: dict[str, str] = field(default_factory=dict)  # node path -> its setpoint's key
    _area_keys: set[str] = field(default_factory=set)

    def __post_init__(self) -> None:
        for n in self.nodes:
            self.status.setdefault(n.path, "INVALID")
            if n.setpoint_key is not None:  # a node regulating the contact area (mpc_grasp)
                self._setpoints[n.path] = n.setpoint_key
                if n.area_key is not None:
                    self._area_keys.add(n.area_key)

    # -- folding ----------------------------------------------------------------------------
    def apply(self, snap: TickSnapshot) -> None:
        """Fold one tick in (its events first, then its statuses and robot readings)."""
        self.apply_events(snap.events)
        self.tick, self.t = snap.tick, snap.t
        self.overruns = snap.overruns
        if snap.statuses is not None:
            for info, status, msg in zip(self.nodes, snap.statuses, snap.feedback, strict=False):
                self.status[info.path] = status_name(status)
                self.feedback[info.path] = msg or ""
        if snap.blackboard is not None:
            self.blackboard = blackboard_items(snap.blackboard)
        self._row(snap.t, snap.robot, snap.compute_s)

    def apply_events(self, events: list[dict[str, Any]]) -> None:
        for e in events:
            try:
                self._event(e)
            except (KeyError, TypeError, ValueError):
                continue  # a malformed or unknown event: shown nowhere, never fatal

    def _event(self, e: dict[str, Any]) -> None:
        kind = e.get("kind")
        tick, t = int(e.get("tick", self.tick)), float(e.get("t", self.t))
        if kind == "status":
            node, old, new = str(e["node"]), str(e.get("old", "")), str(e["new"])
            self.status[node] = new
            self.feedback[node] = str(e.get("msg") or "")
            if old == "RUNNING" and new == "INVALID":
                self.log.append(LogEntry(tick, t, "halt", f"{node} halted"))
            elif new == "FAILURE":
                msg = f": {e['msg']}" if e.get("msg") else ""
                self.log.append(LogEntry(tick, t, "failure", f"{node} failed{msg}"))
        elif kind == "bb":
            key = str(e["key"])
            self.blackboard[key] = e.get("value")
            if key in self._area_keys and isinstance(e.get("value"), (int, float)):
                self._area = float(e["value"])
        elif kind == "command":
            args = e.get("args") or {}
            if e.get("device") == "gripper" and e.get("op") == "move" and self._mpc_running():
                self._target = float(args["width_mm"])
        elif kind == "refused":
            self.log.append(
                LogEntry(
                    tick,
                    t,
                    "refused",
                    f"{e.get('device')}.{e.get('op')} refused: {e.get('limit')} = {e.get('value')} "
                    f"(allowed {e.get('allowed')})",
                )
            )
        elif kind == "fault":
            where = f"{e.get('device')}: " if e.get("device") else ""
            self.log.append(LogEntry(tick, t, "fault", f"{where}{e.get('fault', '')} {e.get('detail', '')}"))
        elif kind == "safe_stop":
            err = e.get("error")
            self.log.append(
                LogEntry(tick, t, "safe_stop", f"safe stop failed: {err}" if err else "safe stop")
            )
        elif kind == "end":
            self.ended = True
            self.outcome = str(e.get("outcome"))
            self.reason = e.get("reason")
            self.log.append(
                LogEntry(
                    tick,
                    t,
                    "end",
                    f"run ended: {self.outcome}" + (f" ({self.reason})" if self.reason else ""),
                )
            )

    def _mpc_running(self) -> bool:
        return any(self.status.get(p) == "RUNNING" for p in self._setpoints)

    def _c_desired(self) -> float:
        """The setpoint a running regulating node wrote (its declared output's key)."""
        for path, key in self._setpoints.items():
            value = self.blackboard.get(key)
            if self.status.get(path) == "RUNNING" and isinstance(value, (int, float)):
                return float(value)
        return NAN

    def _row(self, t: float, robot: Robot | None, compute_s: float | None) -> None:
        mpc = self._mpc_running()
        if not mpc:
            self._target = NAN
        r = robot or Robot()
        # a tuple of floats: untracked by the cyclic GC, so a long run's rows cost no collection time
        self.series.append(
            (
                t,
                self._area if mpc else NAN,  # the area is measured only while the MPC runs
                self._c_desired(),
                r.width_mm,
                self._target if mpc else NAN,
                r.left_mm,
                r.right_mm,
                r.left_deg,
                r.right_deg,
                NAN if compute_s is None else compute_s * 1e3,
            )
        )

    # -- views ------------------------------------------------------------------------------
    def running_path(self) -> list[str]:
        """The chain of RUNNING nodes from the root to the deepest running ones."""
        return [n.path for n in self.nodes if self.status.get(n.path) == "RUNNING"]

    def state_message(self, *, paused: bool, mode: str, held: bool = False) -> dict[str, Any]:
        """What the page shows; ``held``: the run waits at the gate at this tick (``paused``
        alone: it was asked to and may still be finishing ticks)."""
        return {
            "type": "state",
            "mode": mode,
            "tick": self.tick,
            "t": round(self.t, 6),
            "status": self.status,
            "feedback": self.feedback,
            "running": self.running_path(),
            "blackboard": {k: _short(jsonable(v)) for k, v in sorted(self.blackboard.items())},
            "paused": paused,
            "held": held,
            "ended": self.ended,
            "outcome": self.outcome,
            "reason": self.reason,
            "overruns": self.overruns,
        }


def _short(value: Any) -> Any:
    """Blackboard values as the page lists them (long lists and mappings cut)."""
    if isinstance(value, dict) and len(value) > 12:
        return {k: value[k] for k in list(value)[:12]} | {"...": f"{len(value) - 12} more"}
    return value


def clean(row: tuple[float, ...]) -> list[float | None]:
    """A plot row for JSON (NaN as null)."""
    return [None if (isinstance(v, float) and not math.isfinite(v)) else round(v, 4) for v in row]
