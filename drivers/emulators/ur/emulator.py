"""A UR controller on a loopback address that the real, unmodified ur_rtde connects to.

:class:`UREmulator` owns a :class:`URController` (state and logic), the three listeners
(RTDE 30004, dashboard 29999, script 30003; ur_rtde fixes the ports and takes only a host) and,
by default, a real-time clock thread that advances the controller every cycle. With
``realtime=False`` nothing moves until the caller drives :meth:`step` / :meth:`advance_to`,
e.g. from a simulated world's clock (the RTDE streams still run on wall time, as ur_rtde
needs a package at least every 2.5 s).

Faults for tests: :meth:`protective_stop`, :meth:`emergency_stop`, :meth:`stop_script`,
:meth:`lose_connection` / :meth:`restore_connection`, :meth:`freeze_data` /
:meth:`unfreeze_data`.
"""

from __future__ import annotations

import logging
import threading
import time
from types import TracebackType

from drivers.emulators.loopback import require_loopback
from drivers.emulators.ur.arm_model import ArmModel, ArmState
from drivers.emulators.ur.codes import DASHBOARD_PORT, RTDE_PORT, SCRIPT_PORT
from drivers.emulators.ur.controller import CYCLE_S, URController
from drivers.emulators.ur.rtde_fields import OutputSample
from drivers.emulators.ur.servers import (
    DashboardSession,
    Listener,
    RtdeSession,
    ScriptSession,
    Session,
)

log = logging.getLogger(__name__)

JOIN_TIMEOUT_S = 1.0


class UREmulator:
    """The emulated controller behind ``host``; ``start()`` binds, ``close()`` undoes it."""

    def __init__(self, host: str = "127.0.0.1", *, arm: ArmModel | None = None,
                 controller: URController | None = None, realtime: bool = True,
                 unlock_delay_s: float = 5.0, protective_stop_pauses: bool = True) -> None:
        self.host = require_loopback(host)
        self.controller = controller or URController(
            arm, unlock_delay_s=unlock_delay_s, protective_stop_pauses=protective_stop_pauses)
        self.realtime = realtime
        self.ports = {"rtde": RTDE_PORT, "dashboard": DASHBOARD_PORT, "script": SCRIPT_PORT}
        self._frozen = threading.Event()
        self._listeners: list[Listener] = []
        self._sessions: list[Session] = []
        self._sessions_lock = threading.Lock()
        self._clock: threading.Thread | None = None
        self._clock_stop = threading.Event()

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> UREmulator:
        """Binds the three ports (OSError if one is busy) and starts serving."""
        self._open_listeners()
        if self.realtime and self._clock is None:
            self._clock_stop.clear()
            self._clock = threading.Thread(target=self._run_clock, name="ur-emu-clock",
                                           daemon=True)
            self._clock.start()
        log.info("UR emulator serving on %s (rtde %d, dashboard %d, script %d)", self.host,
                 self.ports["rtde"], self.ports["dashboard"], self.ports["script"])
        return self

    def close(self) -> None:
        """Stops everything; all threads are joined within about a second."""
        deadline = time.monotonic() + JOIN_TIMEOUT_S
        self._clock_stop.set()
        self._close_network(deadline)
        if self._clock is not None:
            _join_all([self._clock], deadline)
            self._clock = None

    def __enter__(self) -> UREmulator:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def _open_listeners(self) -> None:
        if self._listeners:
            return
        factories = {
            "rtde": lambda s, p: RtdeSession(s, p, self.controller, self._frozen),
            "dashboard": lambda s, p: DashboardSession(s, p, self.controller),
            "script": lambda s, p: ScriptSession(s, p, self.controller),
        }
        listeners: list[Listener] = []
        try:
            for name, port in self.ports.items():
                listeners.append(Listener(self.host, port, factories[name], self._add_session))
        except OSError:
            for listener in listeners:
                listener.sock.close()
            raise
        for listener in listeners:
            listener.start()
        self._listeners = listeners

    def _add_session(self, session: Session) -> None:
        with self._sessions_lock:
            # Keep sessions not started yet (another listener's, about to start).
            self._sessions = [s for s in self._sessions if s.ident is None or s.is_alive()]
            self._sessions.append(session)

    def _close_network(self, deadline: float) -> None:
        listeners, self._listeners = self._listeners, []
        for listener in listeners:
            listener.close()
        _join_all(listeners, deadline)  # no session can be added after this
        with self._sessions_lock:
            sessions, self._sessions = self._sessions, []
        for session in sessions:
            session.close()
        _join_all(sessions, deadline)

    def _run_clock(self) -> None:
        offset_s = time.monotonic() - self.controller.time_s
        next_s = time.monotonic()
        while not self._clock_stop.wait(max(0.0, next_s - time.monotonic())):
            try:
                self.controller.advance_to(time.monotonic() - offset_s)
            except Exception:  # a model bug must not freeze the controller silently
                log.exception("UR emulator: controller step failed")
                offset_s = time.monotonic() - self.controller.time_s
            next_s = max(next_s + CYCLE_S, time.monotonic())

    # ------------------------------------------------------------------ time and state

    def free_run(self) -> None:
        """Lets the controller run on the wall clock from where it is (a manually clocked
        emulator, while its client waits inside a call that needs controller cycles)."""
        if not self.realtime and self._clock is None:
            self._clock_stop.clear()
            self._clock = threading.Thread(target=self._run_clock, name="ur-emu-clock",
                                           daemon=True)
            self._clock.start()

    def hold(self) -> None:
        """Stops :meth:`free_run`: the controller again moves only by :meth:`step`."""
        if self.realtime:
            return
        clock, self._clock = self._clock, None
        if clock is not None:
            self._clock_stop.set()
            _join_all([clock], time.monotonic() + JOIN_TIMEOUT_S)

    def step(self, dt_s: float = CYCLE_S) -> None:
        """Runs one controller cycle (for ``realtime=False``)."""
        self.controller.step(dt_s)

    def advance_to(self, t_s: float) -> None:
        """Runs cycles up to controller time ``t_s`` (for ``realtime=False``)."""
        self.controller.advance_to(t_s)

    def arm_state(self) -> ArmState:
        """The emulated arm's state as of the last cycle."""
        return self.controller.sample().arm

    def sample(self) -> OutputSample:
        """Everything the RTDE outputs carry, as of the last cycle."""
        return self.controller.sample()

    # ------------------------------------------------------------------ faults

    def protective_stop(self, reason: str = "protective stop (emulator fault)") -> None:
        """Safety bit 2 / safety mode 3; the arm halts and the program pauses."""
        self.controller.protective_stop(reason)

    def emergency_stop(self, reason: str = "emergency stop (emulator fault)") -> None:
        """Safety bits 6 and 7 / safety mode 7; the arm halts, the program stops."""
        self.controller.emergency_stop(reason)

    def release_emergency_stop(self) -> None:
        """Releases the e-stop; the arm then needs ``power on`` and ``brake release``."""
        self.controller.release_emergency_stop()

    def stop_script(self, reason: str = "program stopped (emulator fault)") -> None:
        """Stops the control script: ``runtime_state`` goes to 1 (stopped)."""
        self.controller.stop_program(reason)

    def lose_connection(self) -> None:
        """Closes every connection and refuses new ones until :meth:`restore_connection`."""
        self._close_network(time.monotonic() + JOIN_TIMEOUT_S)
        log.info("UR emulator %s: connections dropped and refused", self.host)

    def restore_connection(self) -> None:
        """Accepts connections again (after :meth:`lose_connection`)."""
        self._open_listeners()

    def freeze_data(self) -> None:
        """RTDE streams stop sending data packages; sockets stay open."""
        self._frozen.set()

    def unfreeze_data(self) -> None:
        """RTDE streams resume."""
        self._frozen.clear()

    def connection_count(self) -> int:
        """Open connections (all ports)."""
        with self._sessions_lock:
            return sum(1 for s in self._sessions if s.is_alive())


def _join_all(threads: list[threading.Thread], deadline: float) -> None:
    for thread in threads:
        if thread.is_alive():
            thread.join(max(0.0, deadline - time.monotonic()))
        if thread.is_alive():
            log.warning("UR emulator: thread %s did not end in time", thread.name)

