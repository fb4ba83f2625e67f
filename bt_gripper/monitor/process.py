"""The live monitor's server in a process of its own, and the run's end of the link to it.

The run's process keeps only what has to be there: building each tick's snapshot
(:class:`~bt_gripper.monitor.adapter.RunTap`), the hand-over below, and the
:class:`~bt_gripper.monitor.control.Gate` the runner consults after each tick. Everything else
(folding snapshots into the page's state, the contact measurement, drawing and JPEG, JSON,
HTTP and websockets) runs in the server process, so none of it holds the run's GIL when a tick
wakes from its sleep.

The hand-over, on the tick thread: each snapshot is appended to a list; every ~0.1 s of ticks
(or when the gate is about to hold the run) the list is pickled (protocol 5: the tactile frame
and other big arrays go out of band, uncopied) and queued for a feeder thread, which writes it
to a pipe. The write blocks, if at all, in the feeder thread, with the GIL released. When the
server falls behind and :data:`MAX_PENDING` batches wait, further batches are dropped and
counted; a server that is gone costs nothing more and never ends the run.

Controls come back on a second pipe, read by a listener thread that blocks in ``recv`` (no GIL
held while it waits) and hands them to the gate. The server process ignores SIGINT (a Ctrl-C
reaches the whole process group; the run ends first and then tells the server), and ends when
told to, when the run's end of the pipe closes (the run crashed or was killed), or, as a
daemon process, when the run's interpreter exits.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import queue
import signal
import sys
import threading
import time
from typing import Any

from .adapter import TickSnapshot, jsonable
from .control import ACTIONS, Gate
from .guard import new_token
from .link import BindError, encode, plain_host, receive, send_parts, wire_snapshot
from .state import MonitorData

log = logging.getLogger(__name__)

PUSH_PERIOD_S = 0.1  # a batch of snapshots every ~0.1 s of ticks
MAX_PENDING = 8  # batches queued for the feeder (~0.8 s of ticks) before batches are dropped
BIG_BYTES = 64 * 1024  # blackboard arrays at least this big are sent only when they change
START_TIMEOUT_S = 60.0  # a spawned interpreter importing the server on a loaded machine
FLUSH_MARGIN_S = 2.0  # beyond the server's own wait for a page at the end of the run
JOIN_TIMEOUT_S = 5.0
SERVER_NICE = 10  # the server yields the CPU to the run (and to everything else) when they compete
EXIT_CANNOT_LISTEN = 2  # the server process's exit status when it cannot listen (it prints nothing)
LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"  # as the command line's


# -- the run's side -----------------------------------------------------------------------------
class Handover:
    """Snapshots from the tick thread to a pipe, in batches, never blocking the tick thread.

    Call it with each :class:`TickSnapshot` (it is a :class:`RunTap` sink); :meth:`push` sends
    what has gathered. A batch is ``("batch", dropped_ticks, snapshots, blackboard, same_keys,
    frame)``: every snapshot of the batch in order (see :func:`wire_snapshot`), the newest
    blackboard with big arrays left out when the same object was sent before (``same_keys``),
    and the newest tactile frame of the batch as ``(tick, t, frame_number, image)`` or None.
    ``dropped_ticks`` counts the ticks dropped before it, since the run started.
    """

    def __init__(self, conn: Any, ticks_per_push: int, *, max_pending: int = MAX_PENDING) -> None:
        self.conn = conn
        self.ticks_per_push = max(1, int(ticks_per_push))
        self.max_pending = max_pending
        self.dropped_ticks = 0
        self.batches_sent = 0
        self.alive = True
        self._snaps: list[TickSnapshot] = []
        self._big_sent: dict[str, Any] = {}  # key -> the big object the server has
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._feeder = threading.Thread(target=self._feed, name="monitor-feeder", daemon=True)
        self._feeder.start()
        self._warned = False

    def __call__(self, snap: TickSnapshot) -> None:
        self._snaps.append(snap)
        if len(self._snaps) >= self.ticks_per_push:
            self.push()

    def push(self, *, force: bool = False) -> None:
        """Queue the gathered snapshots as one batch (dropped and counted when the server is
        behind or gone; ``force`` queues past the bound, for the run's last ticks)."""
        snaps, self._snaps = self._snaps, []
        if not snaps:
            return
        if not self.alive or (not force and self._queue.qsize() >= self.max_pending):
            self.dropped_ticks += len(snaps)
            return
        last = snaps[-1]
        blackboard: dict[str, Any] = {}
        same: list[str] = []
        big: dict[str, Any] = {}
        for key, value in (last.blackboard or {}).items():
            if getattr(value, "nbytes", 0) >= BIG_BYTES:
                if self._big_sent.get(key) is value:
                    same.append(key)
                    continue
                big[key] = value
            blackboard[key] = value
        frame = None
        for snap in reversed(snaps):
            if snap.frame is not None:
                f = snap.frame
                frame = (snap.tick, snap.t, getattr(f, "frame_number", None), f.image)
                break
        wired = [wire_snapshot(s) for s in snaps]
        message = ("batch", self.dropped_ticks, wired, blackboard, same, frame)
        try:
            parts = encode(message)
        except Exception:  # something on the blackboard or in an event that does not pickle
            wired = [(*w[:6], [jsonable(e) for e in w[6]], w[7]) for w in wired]
            blackboard = {
                k: v if getattr(v, "nbytes", 0) >= BIG_BYTES else jsonable(v) for k, v in blackboard.items()
            }
            parts = encode(("batch", self.dropped_ticks, wired, blackboard, same, frame))
        self._queue.put(parts)
        self._big_sent = {k: v for k, v in self._big_sent.items() if k in same} | big
        self.batches_sent += 1

    def send(self, message: Any) -> None:
        """Queue a message past the bound (the run's end; once)."""
        if self.alive:
            self._queue.put(encode(message))

    def hold(self) -> None:
        """The gate is about to hold the run: send the gathered ticks, then say that the run is
        held at the last of them (the page tells "paused" from "pausing")."""
        self.push(force=True)
        self.send(("held",))

    def stop(self, timeout_s: float) -> None:
        """Let the feeder write what is queued, then end it (waits at most ``timeout_s``)."""
        self._queue.put(None)
        self._feeder.join(timeout_s)

    def _feed(self) -> None:
        while True:
            parts = self._queue.get()
            if parts is None:
                return
            if not self.alive:
                continue
            try:
                send_parts(self.conn, parts)
            except (OSError, ValueError, EOFError):  # BrokenPipeError: the server is gone
                self.gone("its pipe closed")

    def gone(self, why: str) -> None:
        """The server is gone: from now on batches are dropped (counted); logged once."""
        self.alive = False
        if not self._warned:
            self._warned = True
            log.warning("monitor: the server process is gone (%s); the run goes on without it", why)


class ServerProcess:
    """The live monitor's server process, as the run's process sees it.

    :meth:`start` spawns it and waits until it listens (or reports why it cannot: OSError);
    :attr:`handover` takes each tick's snapshot; :meth:`finish` sends the
    run's last events and waits until a connected page got them; :meth:`close` ends the
    process (joined with a timeout, then terminated).
    """

    def __init__(self, data: MonitorData, *, host: str, port: int, gate: Gate) -> None:
        self.data = data
        self.host = plain_host(host)
        self.port = port
        self.gate = gate
        self.token = new_token()  # also on loopback: a browser's other pages must not use the controls
        self.url = ""
        self.process: Any = None
        self.handover: Handover | None = None
        self._ctrl: Any = None
        self._data_w: Any = None
        self._listener: threading.Thread | None = None
        self._flushed = threading.Event()
        self._closing = False
        self.ticks_per_push = max(1, round(data.rate_hz * PUSH_PERIOD_S))

    @property
    def dropped_ticks(self) -> int:
        return self.handover.dropped_ticks if self.handover is not None else 0

    def start(self, timeout_s: float = START_TIMEOUT_S) -> str:
        """Spawn the server and wait until it listens; returns the page's URL.

        :class:`BindError` (an OSError) when it cannot listen: the server process reports why
        through the pipe and ends with status 2, printing nothing.
        """
        ctx = multiprocessing.get_context("spawn")  # never fork a process holding the robot
        data_r, data_w = ctx.Pipe(duplex=False)
        ctrl_r, ctrl_w = ctx.Pipe(duplex=False)
        log_level = logging.getLogger().getEffectiveLevel()
        self.process = ctx.Process(
            target=serve,
            args=(self.data, self.host, self.port, self.token, data_r, ctrl_w, log_level),
            name="bt-gripper-monitor",
            daemon=True,
        )
        try:
            self.process.start()
            data_r.close()  # the child has its copies: EOF now tells either side the other is gone
            ctrl_w.close()
            self._data_w, self._ctrl = data_w, ctrl_r
            reply = self._wait_listening(timeout_s)
        except BaseException:  # including a Ctrl-C while the server starts: leave no process
            self._kill()
            raise
        if reply[0] != "listening":
            self.process.join(JOIN_TIMEOUT_S)  # it ends by itself; terminated only if it hangs
            self._kill()
            raise BindError(str(reply[1]), str(reply[2]))
        self.port = int(reply[1])
        self.url = str(reply[2])
        self.handover = Handover(data_w, self.ticks_per_push)
        self.gate.before_hold = self.handover.hold  # the page sees the tick the run is held at
        self._listener = threading.Thread(target=self._listen, name="monitor-controls", daemon=True)
        self._listener.start()
        return self.url

    def _wait_listening(self, timeout_s: float) -> tuple[Any, ...]:
        deadline = time.monotonic() + timeout_s
        while True:
            if self._ctrl.poll(0.05):
                try:
                    return tuple(self._ctrl.recv())
                except EOFError:
                    pass
            if not self.process.is_alive():
                code = self.process.exitcode
                return ("error", "--monitor", f"the server process ended while starting (exit status {code})")
            if time.monotonic() > deadline:
                return ("error", "--monitor", f"the server did not start within {timeout_s:g} s")

    def _listen(self) -> None:
        """Controls from the page to the gate; the end of the pipe means the server is gone."""
        while True:
            try:
                msg = self._ctrl.recv()
            except (EOFError, OSError):
                break
            if msg[0] == "control" and msg[1] in ACTIONS:
                self.gate.command(msg[1])
            elif msg[0] == "flushed":
                self._flushed.set()
        self._flushed.set()
        if not self._closing:
            if self.handover is not None:
                self.handover.gone("it ended")
            self.gate.release()  # nobody can press continue any more: a held run goes on

    def finish(self, events: list[dict[str, Any]], *, wait_s: float = 5.0) -> None:
        """The run is over: send its last ticks and events (halt, safe stop, end); the server
        waits up to ``wait_s`` for a connected page to be sent them, and this for the server."""
        h = self.handover
        if h is None or not h.alive:
            return
        h.push(force=True)
        h.send(("finish", list(events), wait_s))
        self._flushed.wait(wait_s + FLUSH_MARGIN_S)

    def close(self) -> None:
        """End the server process: asked first, then terminated; never hangs."""
        self._closing = True
        if self.handover is not None:
            self.handover.send(("close",))
            self.handover.stop(JOIN_TIMEOUT_S)
        if self.process is not None:
            # Its own time from the moment it was told: on a loaded machine the feeder may have
            # taken most of the first JOIN_TIMEOUT_S, and the niced server gets little CPU.
            self.process.join(JOIN_TIMEOUT_S)
        self._kill()
        if self._listener is not None:
            self._listener.join(1.0)

    def _kill(self) -> None:
        p = self.process
        if p is not None and p.is_alive():
            p.terminate()
            p.join(2.0)
            if p.is_alive():
                p.kill()
                p.join(2.0)
        for conn in (self._data_w, self._ctrl):
            if conn is not None:
                with contextlib.suppress(OSError):
                    conn.close()


# -- the server process -------------------------------------------------------------------------
class RemoteGate:
    """The server process's stand-in for the run's :class:`Gate`: commands go down the pipe;
    ``paused`` mirrors what they did (only the page commands the gate)."""

    def __init__(self, conn: Any, lock: threading.Lock, paused: bool = False) -> None:
        self._conn = conn
        self._lock = lock
        self.paused = paused

    def command(self, action: str) -> None:
        if action not in ACTIONS:
            raise ValueError(f"unknown action '{action}' ({', '.join(ACTIONS)})")
        with self._lock:
            self._conn.send(("control", action))
        if action in ("pause", "step"):
            self.paused = True
        elif action == "continue":
            self.paused = False


def serve(
    data: MonitorData,
    host: str,
    port: int,
    token: str,
    data_conn: Any,
    ctrl_conn: Any,
    log_level: int = logging.WARNING,
) -> None:
    """The server process: listen, report the port, then serve what the pipe brings until told
    to stop or until the run's end of the pipe closes. When it cannot listen it reports why
    through the pipe and exits with status 2, printing nothing (the run prints the one line)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is the run's to handle; it tells us
    # spawn ran main.py as __mp_main__, which made SIGTERM raise: being terminated is quiet here
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    logging.basicConfig(level=log_level, format=LOG_FORMAT)
    if hasattr(os, "nice"):  # best effort: the page may lag, the ticks must not
        with contextlib.suppress(OSError):
            os.nice(SERVER_NICE)
    from .server import MonitorServer

    lock = threading.Lock()
    server = MonitorServer(
        data, host=host, port=port, gate=RemoteGate(ctrl_conn, lock, data.start_paused), token=token
    )
    try:
        url = server.start()
    except OSError as exc:  # BindError: the address; otherwise uvicorn did not come up
        with contextlib.suppress(OSError):  # the run may be gone already
            ctrl_conn.send(("error", getattr(exc, "option", "--monitor"), str(exc)))
        _exit(EXIT_CANNOT_LISTEN)
    with lock:
        ctrl_conn.send(("listening", server.port, url))
    try:
        while True:
            msg = receive(data_conn)
            if msg[0] in ("batch", "held"):
                server.feed(msg)
            elif msg[0] == "finish":
                server.finish(msg[1], wait_s=float(msg[2]))
                with lock:
                    ctrl_conn.send(("flushed",))
            elif msg[0] == "close":
                break
    except (EOFError, OSError):  # the run is gone (crashed or killed): nothing more to show
        pass
    finally:
        server.close()
    _exit(0)


def _exit(status: int) -> None:
    """End the server process now. Its interpreter's teardown (the modules of uvicorn, starlette,
    numpy...) takes seconds of a niced process on a loaded machine, and holds nothing the run
    needs: past the time the run waits for it, the process would be terminated (exit -15)."""
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(status)
