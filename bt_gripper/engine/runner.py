"""The tick runner: fixed-rate ticking on a clock, contained failures, a safe stop on every exit.

One tick: the clock moves to ``tick * dt`` (a virtual clock jumps there, a wall clock sleeps
until then and counts an overrun when it is already late), the robot's world is stepped
(simulated cell only), then ``py_trees.trees.BehaviourTree.tick()`` ticks the tree. Its pre-tick
handler stamps the record with the tick and time; its visitor sees every node that was ticked;
its post-tick handler records the blackboard writes (from py_trees' activity stream) and the
status changes (of the nodes visited, and of those whose last status was not INVALID, since a
halt stops a node without ticking it), then flushes the record.

A run ends when the root succeeds or fails, at ``max_seconds`` of tree time, on SIGINT or
SIGTERM, or on a device fault. Whatever ends it, the tree is halted (running nodes get
``terminate(INVALID)``, children before their parents) and the robot's ``safe_stop()`` is
called. An exception anywhere in a node becomes FAILURE with a failure report; it never
escapes :meth:`Runner.run`. A device fault ends the tick where it is raised: the node that
raised it recorded itself on the run context, and no other branch is ticked after it.
"""

from __future__ import annotations

import importlib
import logging
import signal
import statistics
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from py_trees import behaviour, common, trees, visitors

from .blackboard import Blackboard, drain_writes, enable_activity_stream
from .clock import Clock, VirtualClock
from .context import FailureReport, RunContext, describe_exception, is_device_error, node_path
from .loader import LoadedTree
from .nodes.base import (
    FAILURE,
    INVALID,
    RUNNING,
    SUCCESS,
    Gate,
    NodeMixin,
    contain_plain,
    halt,
    iter_nodes,
)
from .nodes.composites import Parallel
from .records import Recorder, jsonable

log = logging.getLogger(__name__)

EXIT_SUCCESS, EXIT_FAILURE, EXIT_INPUT, EXIT_DEVICE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
TICK_SAMPLES = 1 << 16  # tick times kept for the summary (a long run thins them evenly)
EXIT_TERMINATED = 143  # SIGTERM: 128 + 15, as a shell reports a process ended by it


@dataclass
class RunResult:
    """How a run ended."""

    outcome: str  # success | failure | device_fault | interrupted | max_seconds
    exit_code: int
    ticks: int
    tree_time_s: float
    wall_time_s: float
    failure: FailureReport | None = None
    tick_ms: dict[str, float] = field(default_factory=dict)
    overruns: int = 0
    safe_stop_error: str | None = None

    @property
    def succeeded(self) -> bool:
        return self.outcome == "success"


def _percentile(sorted_values: list[float], q: float) -> float:
    if not sorted_values:
        return 0.0
    index = min(len(sorted_values) - 1, max(0, round(q * (len(sorted_values) - 1))))
    return sorted_values[index]


class _TickVisitor(visitors.VisitorBase):
    """Notes every node ``BehaviourTree.tick`` yields, and tells a parallel when a child of it
    has been ticked (so that it can hold back the rest once its outcome is decided)."""

    def __init__(self) -> None:
        super().__init__(full=False)
        self.seen: list[behaviour.Behaviour] = []
        self.parallel_of: dict[behaviour.Behaviour, Parallel] = {}
        seen, parallel_of = self.seen.append, self.parallel_of.get

        def run(node: behaviour.Behaviour) -> None:  # called for every node of every tick: lean
            seen(node)
            parallel = parallel_of(node)
            if parallel is not None:
                parallel.child_done(node)

        self.run = run  # type: ignore[method-assign]


class Runner:
    """Runs a loaded tree against a robot on a clock, recording what happened.

    Args:
        tree: the loaded tree.
        config: the configuration (handed to the nodes).
        settings: its checked settings (None: checked from ``config`` when a node first asks).
        robot: the device bundle (None for trees that use no device).
        clock: the tree clock; a :class:`VirtualClock` by default.
        recorder: where events go (None: only the latest few kept in memory).
        max_seconds: stop after this much tree time (None: no limit).
    """

    def __init__(
        self,
        tree: LoadedTree,
        *,
        config: dict[str, Any] | None = None,
        settings: Any = None,
        robot: Any = None,
        clock: Clock | None = None,
        recorder: Recorder | None = None,
        max_seconds: float | None = None,
    ) -> None:
        self.tree = tree
        self.root = tree.root
        self.robot = robot
        self.clock: Any = clock or VirtualClock()
        self.recorder = recorder or Recorder()
        self.max_seconds = max_seconds
        self.dt_s = 1.0 / tree.rate_hz
        self.blackboard = Blackboard()
        self.ctx = RunContext(
            clock=self.clock,
            blackboard=self.blackboard,
            config=config or {},
            settings=settings,
            robot=robot,
            rate_hz=tree.rate_hz,
            run_dir=self.recorder.run_dir,
        )
        self.ticks = 0
        self.overruns = 0
        self.tick_s: list[float] = []  # compute time of the ticks, evenly thinned (bounded)
        self._tick_stride, self._max_tick_s = 1, 0.0
        self.stop_reason: str | None = None  # set by a signal or a caller to end the run
        self.stop_signal: int | None = None
        self.result: RunResult | None = None
        self.behaviour_tree = trees.BehaviourTree(self.root)
        self._visitor = _TickVisitor()
        self.behaviour_tree.add_visitor(self._visitor)
        self.behaviour_tree.add_pre_tick_handler(self._before_tick)
        self.behaviour_tree.add_post_tick_handler(self._after_tick)
        self._last: dict[behaviour.Behaviour, common.Status] = {}  # last recorded, not INVALID
        self._clocked: list[Any] = []  # timeouts and delays: their gates follow the tree clock
        self._wall_start = 0.0
        self._crash: FailureReport | None = None
        self._anchor_s, self._anchor_tick = 0.0, 0  # tick k is due at anchor + (k - anchor_tick) * dt
        self._world_s = 0.0  # tree time the robot's world has been stepped to (simulated cell)
        self._worst_late_s = 0.0
        self._set_up = False

    # -- lifecycle --------------------------------------------------------------------------
    def setup(self) -> None:
        """Start from a clean blackboard, write the initial values, set up every node.

        Every node gets the run context through py_trees' setup (``BehaviourTree.setup``) and
        registers its blackboard client then; a plain py_trees leaf gets exception containment.
        """
        if self._set_up:
            return
        self._set_up = True
        Blackboard.reset()
        enable_activity_stream()
        if self.robot is not None and hasattr(self.robot, "add_listener"):
            self.robot.add_listener(self.recorder.device_event)
        self.recorder.time_s = self.clock.now()
        self.recorder.event("start", tree=self.tree.name, rate_hz=self.tree.rate_hz)
        for key, value in self.tree.blackboard:
            self.blackboard.set(key, value)
        self.ctx.visit = self._visitor.run
        self.behaviour_tree.setup(ctx=self.ctx)
        for node in iter_nodes(self.root):
            if not isinstance(node, NodeMixin):
                contain_plain(node, self.ctx)
            if isinstance(node, Gate):
                node.closed = False
                if hasattr(node, "before_tick"):
                    self._clocked.append(node)
            if isinstance(node, Parallel):
                for child in node.children:
                    self._visitor.parallel_of[child] = node
            if node.status is not INVALID:
                self._last[node] = node.status
        self._record_writes()
        self._wall_start = time.perf_counter()

    def _record_writes(self) -> None:
        for key, value in drain_writes():
            self.recorder.event("bb", key=key, value=jsonable(value))

    def request_stop(self, reason: str) -> None:
        """Ask the run to stop at the end of the current tick (signals, the ``--step`` prompt)."""
        self.stop_reason = reason

    # -- one tick ---------------------------------------------------------------------------
    def step(self) -> common.Status:
        """Tick once, one period after the last tick, and record what changed.

        A late tick (an overrun on the wall clock) re-anchors the schedule at that moment, so
        the ticks after it keep their period instead of bursting to catch up.
        """
        self.setup()
        if self.ticks == 0:  # the schedule starts at the first tick, whenever start-up ended
            self._anchor_s = self.clock.now()
        else:
            target_s = self._anchor_s + (self.ticks - self._anchor_tick) * self.dt_s
            if not self.clock.wait_until(target_s):
                now_s = self.clock.now()
                self._overrun(now_s - target_s)
                self._anchor_s, self._anchor_tick = now_s, self.ticks
        t0 = time.perf_counter()
        try:
            self._tick_tree()
            status = self.root.status
        except Exception as exc:
            status = self._tick_ended_by(exc)
        self._note_tick_time(time.perf_counter() - t0)
        self.ticks += 1
        if self.ticks == 1 and getattr(self.clock, "realtime", False):
            self._warm_up()
        return status

    def _tick_tree(self) -> None:
        """``BehaviourTree.tick`` without its second walk over every node of the tree, which
        only full visitors need (the runner's own visitor is not one): the same handlers and
        visits in the same order, a few tens of microseconds less per tick."""
        tree = self.behaviour_tree
        if any(visitor.full for visitor in tree.visitors):
            tree.tick()
            return
        for handler in tree.pre_tick_handlers:
            handler(tree)
        for visitor in tree.visitors:
            visitor.initialise()
        if len(tree.visitors) == 1 and tree.visitors[0] is self._visitor:
            run = self._visitor.run
            for node in self.root.tick():
                run(node)
        else:
            for node in self.root.tick():
                for visitor in tree.visitors:
                    node.visit(visitor)
        for visitor in tree.visitors:
            visitor.finalise()
        for handler in tree.post_tick_handlers:
            handler(tree)
        tree.count += 1

    def _warm_up(self) -> None:
        """Import the nodes' slow modules (``WARM_UP``) in a background thread: on a wall clock
        the loop sleeps most of each period, so they load in that idle time instead of
        stalling the tick of the skill that first needs them (which waits for the import if it
        comes first). A virtual clock has no idle time: there the skill imports when it starts."""
        modules = sorted({m for node in iter_nodes(self.root) for m in getattr(node, "WARM_UP", ())})
        modules = [m for m in modules if m not in sys.modules]
        if not modules:
            return

        def load() -> None:
            for name in modules:
                try:
                    importlib.import_module(name)
                except Exception:  # the skill's own import reports it when it starts
                    log.debug("warm-up import of %s failed", name, exc_info=True)

        threading.Thread(target=load, name="warm-up-imports", daemon=True).start()

    def _overrun(self, late_s: float) -> None:
        """A tick that began after its moment: counted and recorded, never a device fault (the
        simulated world is stepped over the gap; a real reading is judged by its own age)."""
        self.overruns += 1
        self._worst_late_s = max(self._worst_late_s, late_s)
        self.recorder.time_s = self.clock.now()
        self.recorder.event("overrun", tick=self.ticks, late_ms=round(late_s * 1e3, 3))

    def _note_tick_time(self, took_s: float) -> None:
        """Keep tick times for the summary's median and p99 in bounded memory: every
        ``stride``-th tick, and when :data:`TICK_SAMPLES` are kept, every other one of them."""
        self._max_tick_s = max(self._max_tick_s, took_s)
        if self.ticks % self._tick_stride == 0:
            self.tick_s.append(took_s)
            if len(self.tick_s) >= TICK_SAMPLES:
                del self.tick_s[1::2]
                self._tick_stride *= 2

    def _before_tick(self, tree: trees.BehaviourTree) -> None:
        """Stamp the record with this tick and bring the robot's world up to the clock.

        The world is stepped by the time since its last step: the period, or longer after an
        overrun or before a first tick that start-up delayed, so that it always stands at the
        tick's time when the devices' readings are judged.
        """
        now_s = self.clock.now()
        self.ctx.tick = self.recorder.tick = self.ticks
        self.recorder.time_s = now_s
        for node in self._clocked:
            node.before_tick(now_s)
        if self.robot is not None and now_s > self._world_s and hasattr(self.robot, "step"):
            self.robot.step(now_s - self._world_s)
            self._world_s = now_s

    def _after_tick(self, tree: trees.BehaviourTree | None) -> None:
        self._record_writes()
        self._record_changes()
        self.recorder.flush()

    def _tick_ended_by(self, exc: Exception) -> common.Status:
        """An exception left the tick: a device fault (noted by the node that raised it) or a
        failure outside any node's hooks (noted here)."""
        node = self.ctx.raised_by or self.root
        if is_device_error(exc):
            if self.ctx.device_fault is None:
                self.ctx.note_failure(node, describe_exception(exc), exc=exc)
        else:
            self._crash = self.ctx.note_failure(node, describe_exception(exc), exc=exc)
        self._after_tick(None)
        return FAILURE

    def _record_changes(self, everything: bool = False) -> None:
        """A ``status`` event for every node whose status changed since it was last recorded.

        The candidates come from the visitor, not from polling the tree: the nodes ticked in
        this tick, and below them the nodes a stop reached without ticking them (a halt, a
        composite's reset), followed down from each visited or changed node through the
        children last recorded as not INVALID (an unchanged node's subtree was not stopped).
        ``everything`` adds every node last recorded as not INVALID (the end of the run).
        """
        last, seen = self._last, self._visitor.seen
        visited_nodes = seen[:]  # in visiting order (a node ticked twice is compared twice)
        del seen[:]  # the same list: run() holds its append
        if everything:
            visited_nodes += last
        visited = set(visited_nodes)
        below: list[behaviour.Behaviour] = []  # reached by a stop, not ticked: grows as it goes
        get, changed = last.get, self._changed
        for node in visited_nodes:
            old = get(node, INVALID)
            if node.status is not old:
                changed(node, old)
            for child in node.children:
                if child not in visited and child in last:
                    visited.add(child)
                    below.append(child)
        for node in below:
            old = last[node]
            if node.status is not old:
                changed(node, old)
                for child in node.children:
                    if child not in visited and child in last:
                        visited.add(child)
                        below.append(child)

    def _changed(self, node: behaviour.Behaviour, old: common.Status) -> None:
        status = node.status
        self.recorder.event(
            "status", node=node_path(node), old=old.name, new=status.name, msg=node.feedback_message or ""
        )
        if status is INVALID:
            del self._last[node]
        else:
            self._last[node] = status
        if status is FAILURE and not node.children and not isinstance(node, NodeMixin):
            path = node_path(node)
            noted = any(f.node == path for f in reversed(self.ctx.failures) if f.tick == self.ctx.tick)
            if not noted:  # a plain py_trees leaf that failed without a word
                self.ctx.note_failure(node, node.feedback_message or "failed")

    # -- whole run --------------------------------------------------------------------------
    def run(self, on_tick: Callable[[Runner], None] | None = None) -> RunResult:
        """Tick until the tree finishes or the run is stopped; then halt and safe-stop."""
        with _StopOnSignals(self):
            self.setup()
            while True:
                status = self.step()
                if on_tick is not None:
                    on_tick(self)
                if status is not RUNNING or self._crash is not None:
                    break
                if self.ctx.device_fault is not None or self.stop_reason is not None:
                    break
                if self.max_seconds is not None and self.clock.now() >= self.max_seconds - 1e-9:
                    self.stop_reason = f"stopped after --max-seconds {self.max_seconds:g}"
                    break
            return self.finish()

    def halt(self) -> None:
        """Halt every running node (children first); exceptions there are noted, not raised."""
        nodes = list(iter_nodes(self.root))
        if any(n.status is RUNNING for n in nodes):
            try:
                halt(self.root, self.ctx)
            except Exception as exc:
                self.ctx.note_failure(self.root, f"while halting: {describe_exception(exc)}", exc=exc)
            for node in nodes:  # whatever a failed halt left behind
                node.status = INVALID if node.status is RUNNING else node.status

    def finish(self) -> RunResult:
        """End the run: halt, safe stop, summary. Idempotent."""
        if self.result is not None:
            return self.result
        self.setup()
        final = self.root.status
        self.halt()
        self._record_writes()
        self._record_changes(everything=True)  # the halts, before the safe stop
        safe_stop_error = None
        if self.robot is not None:
            try:
                self.robot.safe_stop()
                self.recorder.event("safe_stop")
            except Exception as exc:
                safe_stop_error = describe_exception(exc)
                self.recorder.event("safe_stop", error=safe_stop_error)
                log.error("safe stop failed: %s", safe_stop_error)
        self._record_writes()
        self._record_changes(everything=True)
        outcome, code, failure = self._outcome(final)
        self.recorder.event(
            "end", outcome=outcome, reason=failure.one_line() if failure else self.stop_reason
        )
        self.recorder.flush()
        ordered = sorted(self.tick_s)
        ms = {
            "median": statistics.median(ordered) * 1e3 if ordered else 0.0,
            "p99": _percentile(ordered, 0.99) * 1e3,
            "max": self._max_tick_s * 1e3,
        }
        self.result = RunResult(
            outcome=outcome,
            exit_code=code,
            ticks=self.ticks,
            tree_time_s=round(self.clock.now(), 6),
            wall_time_s=time.perf_counter() - self._wall_start,
            failure=failure,
            tick_ms=ms,
            overruns=self.overruns,
            safe_stop_error=safe_stop_error,
        )
        return self.result

    def _outcome(self, final: common.Status) -> tuple[str, int, FailureReport | None]:
        if self.ctx.device_fault is not None:
            return "device_fault", EXIT_DEVICE, self.ctx.device_fault.plain()
        if self._crash is not None:
            return "failure", EXIT_FAILURE, self._crash.plain()
        if final is SUCCESS:
            return "success", EXIT_SUCCESS, None
        if final is FAILURE:
            return "failure", EXIT_FAILURE, self._root_cause().plain()
        if self.stop_signal is not None:
            return "interrupted", interrupted_exit(self.stop_signal), None
        if self.stop_reason and self.stop_reason.startswith("interrupted"):  # e.g. the --step prompt
            return "interrupted", EXIT_INTERRUPTED, None
        return "max_seconds" if self.stop_reason else "stopped", EXIT_FAILURE, None

    def _root_cause(self) -> FailureReport:
        """The first failure noted in the last tick (the cause; later notes wrap it)."""
        last_tick = [f for f in self.ctx.failures if f.tick == self.ticks - 1]
        if last_tick:
            return last_tick[0]
        if self.ctx.failures:
            return self.ctx.failures[-1]
        return self.ctx.note_failure(self.root, self.root.feedback_message or "the root failed")

    def summary(self) -> dict[str, Any]:
        """What ``summary.json`` holds."""
        r = self.finish()
        return {
            "tree": self.tree.name,
            "file": self.tree.file,
            "outcome": r.outcome,
            "exit_code": r.exit_code,
            "reason": r.failure.one_line() if r.failure else self.stop_reason,
            "failure": r.failure,
            "ticks": r.ticks,
            "rate_hz": self.tree.rate_hz,
            "tree_time_s": r.tree_time_s,
            "wall_time_s": round(r.wall_time_s, 6),
            "tick_compute_ms": {k: round(v, 4) for k, v in r.tick_ms.items()},
            "overruns": r.overruns,
            "worst_overrun_ms": round(self._worst_late_s * 1e3, 3),
            "realtime": bool(getattr(self.clock, "realtime", False)),
            "safe_stop_error": r.safe_stop_error,
            "blackboard": self.blackboard.snapshot(),
        }


def interrupted_exit(signum: int) -> int:
    """The exit status of a run ended by ``signum``: 130 for SIGINT, 143 for SIGTERM."""
    return EXIT_TERMINATED if signum == signal.SIGTERM else EXIT_INTERRUPTED


class _StopOnSignals:
    """SIGINT/SIGTERM ask the runner to stop at the end of the tick (main thread only)."""

    def __init__(self, runner: Runner) -> None:
        self.runner = runner
        self.saved: dict[int, Any] = {}

    def __enter__(self) -> _StopOnSignals:
        try:
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.saved[sig] = signal.signal(sig, self._handle)
        except ValueError:  # not the main thread: the caller handles stopping
            self.saved.clear()
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.runner.stop_signal = signum
        self.runner.request_stop(f"interrupted by {signal.Signals(signum).name}")

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self.saved.items():
            signal.signal(sig, handler)


__all__ = [
    "EXIT_DEVICE",
    "EXIT_FAILURE",
    "EXIT_INPUT",
    "EXIT_INTERRUPTED",
    "EXIT_SUCCESS",
    "EXIT_TERMINATED",
    "RunResult",
    "Runner",
    "interrupted_exit",
]
