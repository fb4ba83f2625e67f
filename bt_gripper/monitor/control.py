"""Pause, one tick, continue and halt from the page, with the semantics of ``--step``.

The gate runs on the tick thread after each tick (the runner's ``on_tick``); its commands come
from the server process's page through a listener thread (:mod:`bt_gripper.monitor.process`).
While paused it blocks there, so the tree clock does not move: a virtual clock moves only when the runner
ticks, and a :class:`PausableWallClock` leaves the paused time out of tree time. One tick lets
exactly one tick through and blocks again; continue unblocks; halt asks the runner to stop
after the current tick (the tree is halted and the robot safe-stopped as on any stop).

On a virtual clock the gate also paces the run at ``speed`` times real time, so that a
simulated run can be watched (its ticks and tree times stay exactly those of an unwatched run).
"""

from __future__ import annotations

import threading
import time
from typing import Any

from ..engine.clock import WallClock
from .adapter import request_stop

HALT_REASON = "interrupted from the monitor (halt)"  # as --step's q: outcome interrupted
ACTIONS = ("pause", "step", "continue", "halt")


class PausableWallClock(WallClock):
    """Monotonic wall time since construction, less the time spent paused (``--realtime``)."""

    def __init__(self) -> None:
        super().__init__()
        self._paused_at: float | None = None
        self._paused_total = 0.0

    def now(self) -> float:
        end = self._paused_at if self._paused_at is not None else time.monotonic()
        return end - self._t0 - self._paused_total

    def pause(self) -> None:
        if self._paused_at is None:
            self._paused_at = time.monotonic()

    def resume(self) -> None:
        if self._paused_at is not None:
            self._paused_total += time.monotonic() - self._paused_at
            self._paused_at = None


class Gate:
    """The controls' state, shared by the controls' listener thread and the tick thread.

    ``before_hold``, when set, is called on the tick thread just before the gate holds the run
    (the monitor sends the ticks it has gathered, so that the page shows the held tick).
    """

    def __init__(self, *, start_paused: bool = False, speed: float | None = 1.0) -> None:
        self._cond = threading.Condition()
        self.paused = start_paused
        self._step = False
        self._halt = False
        self.speed = speed  # None: no pacing
        self._pace_wall: float | None = None
        self._pace_tree = 0.0
        self.blocked = False  # the tick thread is waiting at the gate
        self.before_hold: Any = None

    # -- commands (any thread) ---------------------------------------------------------------
    def command(self, action: str) -> None:
        with self._cond:
            if action == "pause":
                self.paused = True
            elif action == "step":
                self.paused = True
                self._step = True
            elif action == "continue":
                self.paused = False
            elif action == "halt":
                self._halt = True
            else:
                raise ValueError(f"unknown action '{action}' ({', '.join(ACTIONS)})")
            self._cond.notify_all()

    def release(self) -> None:
        """Nobody can command the gate any more (the server is gone): a held run goes on."""
        with self._cond:
            self.paused = False
            self._step = False
            self._cond.notify_all()

    # -- the tick thread ---------------------------------------------------------------------
    def after_tick(self, runner: Any) -> None:
        """Block while paused; one granted tick passes; pace a virtual clock."""
        clock = runner.clock
        with self._cond:
            if self._halt:
                request_stop(runner, HALT_REASON)
                return
            if self._step:  # the granted tick just ran: hold again
                self._step = False
            if self.paused:
                self._block(runner, clock)
                if self._halt:
                    request_stop(runner, HALT_REASON)
                    return
        self._pace(clock)

    def _block(self, runner: Any, clock: Any) -> None:
        if self.before_hold is not None:
            self.before_hold()
        if hasattr(clock, "pause"):
            clock.pause()
        self.blocked = True
        try:
            while self.paused and not self._step and not self._halt:
                if getattr(runner, "stop_reason", None):  # SIGINT while paused
                    break
                self._cond.wait(0.1)
        finally:
            self.blocked = False
            if hasattr(clock, "resume"):
                clock.resume()
            self._pace_wall = None  # re-anchor: no burst after a pause

    def _pace(self, clock: Any) -> None:
        if self.speed is None or getattr(clock, "realtime", False):
            return
        now_tree, now_wall = clock.now(), time.perf_counter()
        if self._pace_wall is None:
            self._pace_wall, self._pace_tree = now_wall, now_tree
            return
        due = self._pace_wall + (now_tree - self._pace_tree) / self.speed
        if due > now_wall:
            time.sleep(due - now_wall)
        elif now_wall - due > 0.5:  # far behind (a slow tick): re-anchor instead of racing
            self._pace_wall, self._pace_tree = now_wall, now_tree
