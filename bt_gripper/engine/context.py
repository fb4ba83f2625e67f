"""What a run shares with its nodes: clock, blackboard, config and its checked settings, robot,
and failure notes."""

from __future__ import annotations

import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from py_trees import behaviour
from py_trees.blackboard import Blackboard as _PyTreesBlackboard

from ..fields import DeviceError
from .blackboard import Blackboard
from .clock import Clock, VirtualClock

EPS_S = 1e-9  # tree-time comparisons: n ticks of 1/60 s must reach n/60 s


def node_path(node: behaviour.Behaviour) -> str:
    """``root/child/grandchild`` from the node names (stable from run to run)."""
    path = getattr(node, "path", None)
    if path:
        return str(path)
    names = []
    cur: behaviour.Behaviour | None = node
    while cur is not None:
        names.append(cur.name)
        cur = cur.parent
    return "/".join(reversed(names))


@dataclass(slots=True)
class FailureReport:
    """Why a node failed: where, what, when, and the blackboard at that moment."""

    node: str
    reason: str
    tick: int
    time_s: float
    skill: str | None = None
    device: str | None = None
    exception: str | None = None
    traceback: str | None = None
    blackboard: dict[str, Any] = field(default_factory=dict)

    def plain(self) -> FailureReport:
        """This report with the blackboard keyed as the tree writes it (no leading slash)."""
        self.blackboard = {k[1:] if k.startswith("/") else k: v for k, v in sorted(self.blackboard.items())}
        return self

    def one_line(self) -> str:
        where = self.node + (f" [{self.skill}]" if self.skill else "")
        dev = f" (device {self.device})" if self.device else ""
        return f"{where}: {self.reason}{dev}"


@dataclass
class RunContext:
    """Handed to every node through ``setup(ctx=...)``.

    ``config`` is the plain merged configuration; ``settings`` the same checked once, as typed
    sections (``bt_gripper.settings.Settings``): given by whoever loaded the config,
    or made of ``config`` the first time a node asks (:meth:`checked_settings`).
    """

    clock: Clock = field(default_factory=VirtualClock)
    blackboard: Blackboard = field(default_factory=Blackboard)
    config: dict[str, Any] = field(default_factory=dict)
    settings: Any = None
    robot: Any = None
    rate_hz: float = 60.0
    run_dir: Any = None  # the run record's folder (a Path), None when the run keeps none
    tick: int = 0
    failures: list[FailureReport] = field(default_factory=list)
    device_fault: FailureReport | None = None
    snapshot_blackboard: Callable[[], dict[str, Any]] | None = None
    raised_by: behaviour.Behaviour | None = None  # the node whose device fault ended the tick
    visit: Callable[[behaviour.Behaviour], None] | None = None  # the tree's visitors (restarts)
    closed_gates: int = 0  # parallels decided, timeouts expired, delays waiting, in this tick
    _snap_key: tuple[int, int] = (-1, -1)
    _snap: dict[str, Any] = field(default_factory=dict)

    def now(self) -> float:
        return self.clock.now()

    def checked_settings(self) -> Any:
        """:attr:`settings`, made of :attr:`config` once if nobody gave them (layered over the
        default configuration: a test's partial config changes only what it names)."""
        if self.settings is None:
            from .config import settings_of

            self.settings = settings_of(self.config)
        return self.settings

    def note_failure(
        self, node: behaviour.Behaviour, reason: str, *, exc: BaseException | None = None
    ) -> FailureReport:
        """Record that ``node`` failed (an exception or a reason it gave)."""
        # A copy as stored (keys with py_trees' leading slash): a failing check under a selector
        # notes one every tick, so the plain-key form is made only for the report that is kept
        # (:meth:`FailureReport.plain`).
        snap = self.snapshot_blackboard() if self.snapshot_blackboard else self._blackboard_copy()
        failures = self.failures
        if failures and failures[-1].tick != self.tick:
            del failures[:-1]  # a run needs this tick's notes and the latest before: bounded
        manifest = getattr(node, "MANIFEST", None)  # every node class of ours has one: a skill's
        is_skill = manifest is not None and getattr(node, "kind", "") in ("skill", "")  # (loaded, or made)
        skill = manifest.name if is_skill else None
        report = FailureReport(node_path(node), reason, self.tick, round(self.clock.now(), 6), skill)
        report.blackboard = snap
        if exc is not None:
            device = getattr(exc, "device", None)
            report.device = str(device) if device else None
            report.exception = type(exc).__name__
            report.traceback = "".join(traceback.format_exception(exc))
        self.failures.append(report)
        if exc is not None and is_device_error(exc) and self.device_fault is None:
            self.device_fault = report
        return report


    def _blackboard_copy(self) -> dict[str, Any]:
        """The storage as it is now; one copy is shared by the notes of a tick until a write."""
        stream = _PyTreesBlackboard.activity_stream
        key = (self.tick, len(stream.data) if stream is not None else -1)
        if key != self._snap_key or stream is None:
            self._snap, self._snap_key = self.blackboard.raw(), key
        return self._snap

    def raise_through(self, node: behaviour.Behaviour, exc: BaseException) -> None:
        """Note a device fault of ``node`` (the run's fault report) before it is re-raised."""
        if self.raised_by is None:
            self.raised_by = node
        if self.device_fault is None:
            self.note_failure(node, describe_exception(exc), exc=exc)


def is_device_error(exc: BaseException) -> bool:
    """A device fault: a :class:`bt_gripper.fields.DeviceError` (drivers raise its subclasses)."""
    return isinstance(exc, DeviceError)


def describe_exception(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    return text if isinstance(exc, DeviceError) else f"{type(exc).__name__}: {text}"
