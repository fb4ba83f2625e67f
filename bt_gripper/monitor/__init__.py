"""Live web monitor and replay of runs (``--monitor``), and the record's tick and tactile extras.

:class:`RunHooks` is what a run attaches (``bt_gripper/app.py``): it always writes the record's
``ticks.csv`` and ``tactile/`` frames when the run is recorded, and with ``--monitor`` serves a
page on 127.0.0.1 showing the tree, blackboard, tactile image, plots and log, with pause, one
tick, continue and halt. The server runs in a process of its own (:mod:`.process`); the run's
process only builds each tick's snapshot, hands it over and holds the run at the gate. The
server needs the ``monitor`` extra (starlette, uvicorn, websockets).
"""

from __future__ import annotations

import importlib.util
import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .adapter import RunTap, tree_model
from .control import Gate, PausableWallClock

INSTALL_HINT = "pip install -e '.[monitor]'"
log = logging.getLogger(__name__)


def server_available() -> bool:
    """Whether the server's libraries are installed (found, not imported: the run's process
    never loads them)."""
    return all(importlib.util.find_spec(name) is not None for name in ("starlette", "uvicorn", "websockets"))


class RunHooks:
    """The monitor and the record extras of one run; ``on_tick`` goes to ``Runner.run``.

    Args:
        recorder: the run's recorder (its events are tapped from now on).
        run_dir: the record folder (None: nothing extra is written).
        config: the run's configuration.
        tree: the loaded tree.
        monitor_port: serve the page on this port (0: any free port; None: no monitor).
        monitor_host: the address to bind (127.0.0.1 unless told otherwise).
        then: another ``on_tick`` to call after the monitor's (the ``--step`` prompt).
    """

    def __init__(
        self,
        recorder: Any,
        run_dir: Path | None,
        config: dict[str, Any],
        tree: Any,
        *,
        monitor_port: int | None = None,
        monitor_host: str | None = None,
        then: Callable[[Any], None] | None = None,
        speed: float | None = 1.0,
        start_paused: bool = False,
        out: Any = None,
    ) -> None:
        self.out = out or sys.stdout
        self.then = then
        self.server: Any = None
        self.gate: Gate | None = None
        self.record_sink: Any = None
        sinks: list[Callable[[Any], None]] = []
        if monitor_port is not None:  # first: bad options end the command before anything is written
            self.server = self._start_server(tree, config, monitor_port, monitor_host, speed, start_paused)
        if run_dir is not None:
            from .recording import RecordSink

            try:
                self.record_sink = RecordSink(run_dir, config)
            except BaseException:
                if self.server is not None:
                    self.server.close()
                raise
            sinks.append(self.record_sink)
        if self.server is not None:
            sinks.append(self.server.handover)  # called on the tick thread: a list append
        self.tap = RunTap(recorder, sinks) if sinks else None

    def _start_server(
        self,
        tree: Any,
        config: dict[str, Any],
        port: int,
        host: str | None,
        speed: float | None,
        start_paused: bool,
    ) -> Any:
        """The server process, listening (its URL printed); InputError naming ``--monitor`` or
        ``--monitor-host`` in one line when it cannot listen."""
        from bt_gripper.errors import InputError

        if not server_available():
            raise InputError.at(
                "--monitor", f"the monitor needs starlette, uvicorn and websockets ({INSTALL_HINT})"
            )
        from .guard import LOOPBACK
        from .link import BindError, check_address, plain_host
        from .process import ServerProcess
        from .state import MonitorData

        host = "127.0.0.1" if host is None else plain_host(host)
        try:
            check_address(host, port)  # bad options are told in milliseconds, without a process
            self.gate = Gate(speed=speed, start_paused=start_paused)
            data = MonitorData(
                tree.name, float(tree.rate_hz), tree_model(tree), config, start_paused=start_paused
            )
            server = ServerProcess(data, host=host, port=port, gate=self.gate)
            url = server.start()
        except BindError as exc:
            raise InputError.at(exc.option, str(exc)) from None
        print(f"monitor: {url}", file=self.out, flush=True)
        if host not in LOOPBACK:
            print(
                "monitor: the page needs this URL's token; anyone with it can halt the run",
                file=self.out,
                flush=True,
            )
        return server

    @staticmethod
    def check_args(args: Any) -> None:
        """InputError naming ``--monitor`` or ``--monitor-host`` when the monitor could not
        listen where they say (milliseconds, no process): called before a run writes anything."""
        port = getattr(args, "monitor", None)
        if port is None:
            return
        from bt_gripper.errors import InputError

        from .link import BindError, check_address, plain_host

        host = getattr(args, "monitor_host", None)
        try:
            check_address("127.0.0.1" if host is None else plain_host(host), port)
        except BindError as exc:
            raise InputError.at(exc.option, str(exc)) from None

    @classmethod
    def from_args(
        cls,
        args: Any,
        config: dict[str, Any],
        tree: Any,
        recorder: Any,
        run_dir: Path | None,
        then: Callable[[Any], None] | None = None,
    ) -> RunHooks:
        """From the command line's ``--monitor [PORT]`` and ``--monitor-host``."""
        return cls(
            recorder,
            run_dir,
            config,
            tree,
            monitor_port=getattr(args, "monitor", None),
            monitor_host=getattr(args, "monitor_host", None),
            then=then,
        )

    def clock(self, clock: Any) -> Any:
        """The clock to run on: a wall clock becomes pausable when the monitor is on."""
        if self.gate is not None and getattr(clock, "realtime", False):
            return PausableWallClock()
        return clock

    def on_tick(self, runner: Any) -> None:
        """After each tick: hand the snapshot over, then the controls (and ``--step``).

        A failure of the monitor or the record extras is logged once and switches them off:
        it never ends the run.
        """
        if self.tap is not None:
            try:
                self.tap.on_tick(runner)
            except Exception:
                log.exception("monitor: reading the run failed; the monitor and record extras stop")
                self.tap.detach()
                self.tap = None
        if self.gate is not None:
            self.gate.after_tick(runner)
        if self.then is not None:
            if self.server is not None and self.server.handover is not None:
                self.server.handover.push()  # the --step prompt waits: the page shows this tick
            self.then(runner)

    def close(self) -> None:
        """The run is over: finish the record extras, show the end on the page, end the server
        process (joined with a timeout, then terminated)."""
        try:
            if self.tap is not None:
                events = self.tap.pending_events()
                self.tap.detach()
                if self.server is not None:
                    self.server.finish(events)
        finally:
            if self.server is not None:
                self.server.close()
            if self.record_sink is not None:
                self.record_sink.close()


__all__ = ["Gate", "PausableWallClock", "RunHooks", "RunTap", "server_available"]
