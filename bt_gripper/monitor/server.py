"""The monitor's web server: a page, a websocket of the run's state, and the controls.

Starlette on uvicorn. For a live run it runs in a process of its own
(:mod:`bt_gripper.monitor.process`): batches of tick snapshots arrive from the run's process
(:meth:`MonitorServer.feed`), and the server's loop folds them into a
:class:`~bt_gripper.monitor.state.RunState`, measures and draws the newest tactile frame, and
sends each page what changed, ten times a second. A replay serves from a thread of the
``replay`` command. Binds 127.0.0.1 unless told otherwise; on any other address the controls
need the token printed in the terminal.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import dataclasses
import json
import logging
import secrets
import socket
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2

from .process import LOOPBACK, unwire_snapshot
from .state import SERIES_COLUMNS, LogEntry, MonitorData, RunState, clean
from .tactile import REFERENCE_KEY, ContactOverlay, draw, jpeg

log = logging.getLogger(__name__)

STATIC = Path(__file__).parent / "static"
PUSH_PERIOD_S = 0.1
DEFAULT_PORT = 8765


@dataclass
class _Client:
    ws: Any
    series_sent: int = 0
    log_sent: int = 0
    tactile_sent: int = -1
    state: RunState | None = None  # replay: this page's own position
    replay_t: float = 0.0


@dataclass
class _Tactile:
    seq: int = -1
    t: float = 0.0
    area_px: int | None = None
    jpg_b64: str = ""


def bind_socket(host: str, port: int) -> socket.socket:
    """A TCP socket bound to ``host:port`` (port 0: any free port); OSError says why not."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise OSError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    family, kind, proto, _, address = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        if sys.platform != "win32":  # on Windows the option would let a second server share the port
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
    except OSError as exc:
        sock.close()
        raise OSError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    return sock


class MonitorServer:
    """Serves one run (live, fed batches by :meth:`feed`) or one record (replay)."""

    def __init__(
        self,
        data: MonitorData,
        *,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        gate: Any = None,
        token: str | None = None,
    ) -> None:
        self.data = data
        self.host = host
        self.port = port
        self.gate = gate  # a Gate (in-process) or a RemoteGate (the server process); None: replay
        self.token = token if token is not None else (None if host in LOOPBACK else secrets.token_urlsafe(12))
        self.queue: deque[Any] = deque()  # batches from the run, appended by the reader thread
        self.dropped_ticks = 0
        self._big: dict[str, Any] = {}  # the blackboard's big arrays as last sent
        self._aloop: asyncio.AbstractEventLoop | None = None
        self._wake: asyncio.Event | None = None
        self.state = RunState(list(data.nodes))
        self._overlay = ContactOverlay(data.config)
        self._tactile = _Tactile()
        self._clients: list[_Client] = []
        self._server: Any = None
        self._thread: threading.Thread | None = None
        self._finished = threading.Event()
        self._flushed = threading.Event()
        self._final_events: list[dict[str, Any]] = []
        self.url = ""

    # -- the run's batches ------------------------------------------------------------------
    def feed(self, batch: Any) -> None:
        """A batch from the run (:class:`~bt_gripper.monitor.process.Handover`); any thread."""
        self.queue.append(batch)
        self._wake_loop()

    def _wake_loop(self) -> None:
        loop, wake = self._aloop, self._wake
        if loop is not None and wake is not None:
            with contextlib.suppress(RuntimeError):  # the loop has closed
                loop.call_soon_threadsafe(wake.set)

    def finish(self, events: list[dict[str, Any]], *, wait_s: float = 5.0) -> None:
        """The run is over: fold its last events (halt, safe stop, end) and let pages see them
        (waits up to ``wait_s`` for a connected page to be sent them; a loaded machine is slow)."""
        self._final_events = list(events)
        self._finished.set()
        self._wake_loop()
        if self._clients:
            self._flushed.wait(wait_s)

    # -- lifecycle --------------------------------------------------------------------------
    def start(self) -> str:
        """Start serving in a thread; returns the page's URL (with the token if one is needed).

        OSError when the address cannot be bound (in use, or not an address of this machine).
        """
        import uvicorn

        sock = bind_socket(self.host, self.port)
        config = uvicorn.Config(
            self._app(),
            log_level="warning",
            lifespan="on",
            ws="websockets-sansio",
            # No permessage-deflate: the frames are mostly base64 JPEG, which does not
            # compress, and a page inflating every push competed with the ticks for a core.
            ws_per_message_deflate=False,
        )
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(
            target=self._server.run, kwargs={"sockets": [sock]}, name="monitor-server", daemon=True
        )
        self._thread.start()
        deadline = time.monotonic() + 30
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                sock.close()
                raise OSError(f"the monitor could not serve on {self.host}:{self.port}")
            time.sleep(0.01)
        self.port = int(sock.getsockname()[1])
        shown = f"[{self.host}]" if ":" in self.host else self.host
        self.url = f"http://{shown}:{self.port}/" + (f"?token={self.token}" if self.token else "")
        return self.url

    def close(self) -> None:
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout=5)

    # -- the app ----------------------------------------------------------------------------
    def _app(self) -> Any:
        from contextlib import asynccontextmanager

        from starlette.applications import Starlette
        from starlette.requests import Request
        from starlette.responses import FileResponse, JSONResponse, Response
        from starlette.routing import Mount, Route, WebSocketRoute
        from starlette.staticfiles import StaticFiles
        from starlette.websockets import WebSocket, WebSocketDisconnect

        async def index(request: Request) -> Response:
            return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

        async def control(request: Request) -> Response:
            try:
                body = await request.json()
            except (ValueError, UnicodeDecodeError):
                return JSONResponse({"error": "expected a JSON body {action, token}"}, status_code=400)
            if self.token is not None and not secrets.compare_digest(
                str(body.get("token") or request.headers.get("x-monitor-token") or ""), self.token
            ):
                return JSONResponse(
                    {"error": "the controls need the token printed in the terminal"}, status_code=403
                )
            if self.gate is None:
                return JSONResponse({"error": "a replay has no controls"}, status_code=409)
            try:
                self.gate.command(str(body.get("action")))
            except ValueError as exc:
                return JSONResponse({"error": str(exc)}, status_code=400)
            return JSONResponse({"ok": True, "paused": self.gate.paused})

        async def ws_endpoint(ws: WebSocket) -> None:
            await ws.accept()
            client = _Client(ws)
            if self.data.mode == "replay":
                client.state = RunState(list(self.data.nodes))
            self._clients.append(client)
            try:
                await ws.send_text(json.dumps(self._hello()))
                if self.data.mode == "replay":
                    await self._seek(client, self._duration())
                else:
                    await self._push(client)
                while True:
                    msg = json.loads(await ws.receive_text())
                    if self.data.mode == "replay" and "seek" in msg:
                        await self._seek(client, float(msg["seek"]))
            except (WebSocketDisconnect, RuntimeError, ValueError):
                pass
            finally:
                if client in self._clients:
                    self._clients.remove(client)

        @asynccontextmanager
        async def lifespan(app: Any) -> Any:
            task = asyncio.create_task(self._loop()) if self.data.mode == "live" else None
            yield
            if task is not None:
                task.cancel()

        return Starlette(
            routes=[
                Route("/", index),
                Route("/api/control", control, methods=["POST"]),
                WebSocketRoute("/ws", ws_endpoint),
                Mount("/static", StaticFiles(directory=STATIC), name="static"),
            ],
            lifespan=lifespan,
        )

    def _hello(self) -> dict[str, Any]:
        return {
            "type": "hello",
            "mode": self.data.mode,
            "tree": self.data.tree_name,
            "rate_hz": self.data.rate_hz,
            "nodes": [dataclasses.asdict(n) for n in self.data.nodes],
            "columns": list(SERIES_COLUMNS),
            "token_required": self.token is not None,
            "controls": self.gate is not None,
            "duration_s": self._duration(),
            "summary": self.data.summary,
        }

    def _duration(self) -> float:
        snaps = self.data.snapshots
        return float(snaps[-1].t) if snaps else 0.0

    # -- live -------------------------------------------------------------------------------
    async def _loop(self) -> None:
        self._wake = asyncio.Event()
        self._aloop = asyncio.get_running_loop()
        loop = self._aloop
        while True:
            pushed_at = loop.time()
            try:
                # read before folding: the run's end is shown (and reported flushed) only once
                # its last events were folded in and sent
                finished = self._finished.is_set()
                self._fold()
                for client in list(self._clients):
                    try:
                        await self._push(client)
                    except Exception:  # a closed page
                        if client in self._clients:
                            self._clients.remove(client)
                if finished and not self.queue:
                    self._flushed.set()
            except Exception:
                log.exception("monitor: update failed")
            # woken by a batch from the run; on its own while the run is held or slow
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._wake.wait(), 2 * PUSH_PERIOD_S)
            self._wake.clear()
            # at most 20 pushes a second however fast ticks come; at 60 Hz each batch (every
            # 0.1 s) is pushed as it arrives, just after a tick, while the run sleeps
            if not self._finished.is_set():
                await asyncio.sleep(max(0.0, pushed_at + PUSH_PERIOD_S / 2 - loop.time()))

    def _fold(self) -> None:
        frame = None
        blackboard: dict[str, Any] | None = None
        while self.queue:
            _, dropped, wired, bb, same, batch_frame = self.queue.popleft()
            if dropped > self.dropped_ticks:  # the run dropped batches while this server was behind
                t = wired[0][1] if wired else self.state.t
                self.state.log.append(
                    LogEntry(
                        self.state.tick,
                        t,
                        "monitor",
                        f"{dropped - self.dropped_ticks} ticks not shown (the monitor was behind)",
                    )
                )
                self.dropped_ticks = dropped
            blackboard = {k: self._big[k] for k in same if k in self._big} | bb
            self._big = {k: v for k, v in blackboard.items() if getattr(v, "nbytes", 0) > 0}
            for w in wired[:-1]:
                self.state.apply(unwire_snapshot(w))
            if wired:
                self.state.apply(unwire_snapshot(wired[-1], blackboard))
            if batch_frame is not None:
                frame = batch_frame
        if self._finished.is_set() and self._final_events:
            self.state.apply_events(self._final_events)
            self._final_events = []
        if frame is not None:
            _, t, _, image = frame
            reference = (blackboard or {}).get("/" + REFERENCE_KEY)
            self._overlay.set_reference(reference)
            mask, area = self._overlay.measure(image)
            self._tactile = _Tactile(
                self._tactile.seq + 1, t, area, base64.b64encode(jpeg(draw(image, mask))).decode()
            )

    async def _push(self, client: _Client) -> None:
        state = self.state
        paused = bool(self.gate and self.gate.paused)
        out = [state.state_message(paused=paused, mode="live")]
        rows = state.series[client.series_sent :]
        if rows:
            out.append({"type": "series", "reset": client.series_sent == 0, "rows": [clean(r) for r in rows]})
            client.series_sent += len(rows)
        entries = state.log[client.log_sent :]
        if entries:
            out.append(
                {
                    "type": "log",
                    "reset": client.log_sent == 0,
                    "items": [dataclasses.asdict(e) for e in entries],
                }
            )
            client.log_sent += len(entries)
        tac = self._tactile
        if tac.seq != client.tactile_sent and tac.jpg_b64:
            out.append(
                {"type": "tactile", "seq": tac.seq, "t": tac.t, "area_px": tac.area_px, "jpg": tac.jpg_b64}
            )
            client.tactile_sent = tac.seq
        for msg in out:
            await client.ws.send_text(json.dumps(msg, default=str))

    # -- replay -----------------------------------------------------------------------------
    async def _seek(self, client: _Client, t: float) -> None:
        state = RunState(list(self.data.nodes))
        for snap in self.data.snapshots:
            if snap.t > t + 1e-9:
                break
            state.apply(snap)
        client.state = state
        msgs: list[dict[str, Any]] = [
            state.state_message(paused=False, mode="replay"),
            {"type": "series", "reset": True, "rows": [clean(r) for r in state.series]},
            {"type": "log", "reset": True, "items": [dataclasses.asdict(e) for e in state.log]},
        ]
        frame = next((f for f in reversed(self.data.frames) if f.t <= t + 1e-9), None)
        if frame is not None:
            image = cv2.imread(str(frame.image))
            mask = cv2.imread(str(frame.mask), cv2.IMREAD_GRAYSCALE) if frame.mask else None
            if image is not None:
                msgs.append(
                    {
                        "type": "tactile",
                        "seq": frame.tick,
                        "t": frame.t,
                        "area_px": frame.area_px,
                        "jpg": base64.b64encode(jpeg(draw(image, mask))).decode(),
                    }
                )
        else:
            msgs.append({"type": "tactile", "seq": -1, "t": t, "area_px": None, "jpg": ""})
        for msg in msgs:
            await client.ws.send_text(json.dumps(msg, default=str))
