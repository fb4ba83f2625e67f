"""The monitor's web server: a page, a websocket of the run's state, and the controls.

Starlette on uvicorn. For a live run it runs in a process of its own
(:mod:`bt_gripper.monitor.process`): batches of tick snapshots arrive from the run's process
(:meth:`MonitorServer.feed`), and the server's loop folds them into a
:class:`~bt_gripper.monitor.state.RunState`, measures and draws the newest tactile frame, and
sends each page what changed, ten times a second. A replay serves from a thread of the
``replay`` command. Binds 127.0.0.1 unless told otherwise.

Every request is checked first (:mod:`bt_gripper.monitor.guard`): a foreign ``Host`` or a
cross-site ``Origin`` gets 403; the controls need ``application/json``, a body of at most
4 KiB and the run's token (printed with the URL, also on loopback); off loopback the stream
needs the token too. A refused request is answered with its reason and logged in one line.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import dataclasses
import json
import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2

from ..errors import InputError
from ..inputs import json_depth, parse_json
from .control import ACTIONS
from .guard import CONTROL_BODY_MAX_BYTES, WS_MESSAGE_MAX_BYTES, Access, new_token, page_url, shown
from .link import bind_socket, plain_host, unwire_snapshot
from .state import SERIES_COLUMNS, LogEntry, MonitorData, RunState, clean
from .tactile import REFERENCE_KEY, ContactOverlay, draw, jpeg

log = logging.getLogger(__name__)

STATIC = Path(__file__).parent / "static"
PUSH_PERIOD_S = 0.1
DEFAULT_PORT = 8765
MESSAGE_NESTING = 8  # levels of JSON in a control request or a page's message (both are flat)
MAX_REFUSAL_LINES = 50  # a page hammering the server must not bury the run's terminal
# every response: no framing (a page elsewhere cannot overlay the Halt button), nothing loaded
# from elsewhere, the token in the URL never sent on as a referrer
SECURITY_HEADERS = [
    (b"content-security-policy", b"default-src 'self'; img-src 'self' data:; frame-ancestors 'none'"),
    (b"x-frame-options", b"DENY"),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
]
# websocket close codes (RFC 6455)
WS_POLICY, WS_UNSUPPORTED, WS_TOO_BIG = 1008, 1003, 1009
#: pages streamed to at once: each costs a copy of every update, so a script opening
#: websockets in a loop must not take the run's time (a lab shows a run on a few screens)
MAX_PAGES = 16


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
        self.host = plain_host(host)
        self.port = port
        self.gate = gate  # a Gate (in-process) or a RemoteGate (the server process); None: replay
        self.token = token or new_token()
        self.access = Access(self.host, port, self.token)  # its port once bound (start)
        self.refusals = 0
        self.queue: deque[Any] = deque()  # messages from the run, appended by the reader thread
        self.dropped_ticks = 0
        self.held = False  # the run waits at the gate at the last tick folded in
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
    def feed(self, message: Any) -> None:
        """A batch or ``("held",)`` from the run (:class:`~bt_gripper.monitor.process.Handover`);
        any thread."""
        self.queue.append(message)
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
        """Start serving in a thread; returns the page's URL, with the token.

        :class:`~bt_gripper.monitor.link.BindError` (an OSError) when the address cannot be
        bound (port out of range or in use, or not an address of this machine).
        """
        import uvicorn

        sock = bind_socket(self.host, self.port)
        self.access = Access(self.host, int(sock.getsockname()[1]), self.token)
        config = uvicorn.Config(
            self._app(),
            log_level="warning",
            log_config=None,  # uvicorn's lines go through the program's logging, one line each
            lifespan="on",
            ws="websockets-sansio",
            ws_max_size=WS_MESSAGE_MAX_BYTES,  # a longer message closes the websocket (1009)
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
        self.url = page_url(self.host, self.port, self.token)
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
            def refuse(status: int, why: str) -> Response:
                self._refused(request.scope, why)
                return JSONResponse({"error": why}, status_code=status)

            media = request.headers.get("content-type", "").split(";")[0].strip().lower()
            if media != "application/json":
                return refuse(415, "the controls take Content-Type: application/json")
            body = await _bounded_body(request, CONTROL_BODY_MAX_BYTES)
            if body is None:
                return refuse(413, f"a control request is at most {CONTROL_BODY_MAX_BYTES} bytes")
            why, data = _json_object(body, "control request")
            if why is not None:
                return refuse(400, why)
            if not self.access.token_ok(data.get("token") or request.headers.get("x-monitor-token")):
                return refuse(403, "the controls need the token of the URL printed in the terminal")
            if self.gate is None:
                return refuse(409, "a replay has no controls")
            action = data.get("action")
            if action not in ACTIONS:
                return refuse(400, f"unknown action '{shown(action)}' (one of {', '.join(ACTIONS)})")
            self.gate.command(action)
            return JSONResponse({"ok": True, "paused": self.gate.paused})

        async def ws_endpoint(ws: WebSocket) -> None:
            token = ws.query_params.get("token")
            if (token is not None or not self.access.loopback) and not self.access.token_ok(token):
                why = "the stream needs the token of the URL printed in the terminal"
                self._refused(ws.scope, why)
                await ws.send_denial_response(JSONResponse({"error": why}, status_code=403))
                return
            if len(self._clients) >= MAX_PAGES:
                why = f"{MAX_PAGES} pages are open already; close one and reload"
                self._refused(ws.scope, why)
                await ws.send_denial_response(JSONResponse({"error": why}, status_code=503))
                return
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
                    message = await ws.receive()
                    if message["type"] == "websocket.disconnect":
                        if message.get("code") == WS_TOO_BIG:  # uvicorn closed it (ws_max_size)
                            self._refused(ws.scope, f"a message over {WS_MESSAGE_MAX_BYTES} bytes (closed)")
                        break
                    code, why, t = self._page_message(message)
                    if why is not None:
                        self._refused(ws.scope, why + " (closed)")
                        await ws.close(code, reason=why.encode()[:120].decode("utf-8", "ignore"))
                        break
                    await self._seek(client, t)
            except (WebSocketDisconnect, RuntimeError):  # the page went away while being sent to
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

        app = Starlette(
            routes=[
                Route("/", index),
                Route("/api/control", control, methods=["POST"]),
                WebSocketRoute("/ws", ws_endpoint),
                Mount("/static", StaticFiles(directory=STATIC), name="static"),
            ],
            lifespan=lifespan,
        )
        return self._guarded(app)

    def _guarded(self, app: Any) -> Any:
        """``app`` behind the Host and Origin checks, with :data:`SECURITY_HEADERS` on every
        response (an ASGI middleware: it covers the page, the static files, the controls and the
        websocket alike)."""
        from starlette.datastructures import Headers
        from starlette.responses import JSONResponse
        from starlette.websockets import WebSocket

        async def guarded(scope: Any, receive: Any, send: Any) -> None:
            if scope["type"] not in ("http", "websocket"):
                await app(scope, receive, send)
                return

            async def secured(message: Any) -> None:
                if message["type"] in ("http.response.start", "websocket.http.response.start"):
                    message = {**message, "headers": [*message.get("headers", []), *SECURITY_HEADERS]}
                await send(message)

            headers = Headers(scope=scope)
            hosts, origins = headers.getlist("host"), headers.getlist("origin")
            if len(hosts) != 1 or len(origins) > 1:
                why: str | None = "expected one Host header and at most one Origin header"
            else:
                why = self.access.refusal(hosts[0], origins[0] if origins else None)
            if why is None:
                await app(scope, receive, secured)
                return
            self._refused(scope, why)
            response = JSONResponse({"error": why}, status_code=403)
            if scope["type"] == "http":
                await response(scope, receive, secured)
            else:
                await WebSocket(scope, receive, secured).send_denial_response(response)

        return guarded

    def _refused(self, scope: Any, why: str) -> None:
        """One log line per refused request (the first :data:`MAX_REFUSAL_LINES` of them)."""
        self.refusals += 1
        if self.refusals > MAX_REFUSAL_LINES + 1:
            return
        client = (scope.get("client") or ("?",))[0]
        what = "websocket" if scope["type"] == "websocket" else scope.get("method", "?")
        more = " (further refusals are not logged)" if self.refusals > MAX_REFUSAL_LINES else ""
        path = shown(scope.get("path", ""))
        log.warning("monitor: refused %s %s from %s: %s%s", what, path, client, why, more)

    def _page_message(self, message: dict[str, Any]) -> tuple[int, str | None, float]:
        """``(close code, why, seek time)`` of a page's websocket message; ``why`` None: seek."""
        text = message.get("text")
        if text is None:
            return WS_UNSUPPORTED, "binary messages are not accepted", 0.0
        why, data = _json_object(text, "message")
        if why is not None:
            return WS_POLICY, why, 0.0
        if self.data.mode != "replay":
            return WS_POLICY, "a live page sends no messages (the controls are POST /api/control)", 0.0
        if set(data) != {"seek"}:
            return WS_POLICY, 'expected {"seek": seconds}', 0.0
        return self._seek_time(data["seek"])

    def _seek_time(self, value: Any) -> tuple[int, str | None, float]:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return WS_POLICY, f"seek: expected a number of seconds, got '{shown(value)}'", 0.0
        try:
            t = float(value)
        except OverflowError:  # a JSON integer with hundreds of digits
            t = math.inf
        end = self._duration()
        if not math.isfinite(t):
            return WS_POLICY, f"seek: expected a finite number of seconds, got {shown(value)}", 0.0
        if t < 0:
            return WS_POLICY, f"seek: {t:g} s is before the start (0 s)", 0.0
        if t > end + 1e-6:  # the page's slider ends at the duration it was sent
            return WS_POLICY, f"seek: {t:g} s is beyond the end of the record ({end:g} s)", 0.0
        return 0, None, t

    def _hello(self) -> dict[str, Any]:
        return {
            "type": "hello",
            "mode": self.data.mode,
            "tree": self.data.tree_name,
            "rate_hz": self.data.rate_hz,
            "nodes": [dataclasses.asdict(n) for n in self.data.nodes],
            "columns": list(SERIES_COLUMNS),
            "token_required": True,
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
            message = self.queue.popleft()
            if message[0] == "held":
                self.held = True
                continue
            _, dropped, wired, bb, same, batch_frame = message
            if wired:
                self.held = False  # the run ticked since it was held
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
        out = [state.state_message(paused=paused, mode="live", held=paused and self.held)]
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


async def _bounded_body(request: Any, cap_bytes: int) -> bytes | None:
    """The request's body, or None when it is longer than ``cap_bytes`` (read no further)."""
    length = request.headers.get("content-length")
    if length is not None and length.isdigit() and int(length) > cap_bytes:
        return None
    chunks: list[bytes] = []
    size = 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > cap_bytes:
            return None
        chunks.append(chunk)
    return b"".join(chunks)


def _json_object(text: str | bytes, what: str) -> tuple[str | None, dict[str, Any]]:
    """``(None, the object)`` or ``(why not, {})``: ``text`` parsed as a JSON object, its
    nesting checked first (a page's messages are flat; the configured cap is for files)."""
    if json_depth(text) > MESSAGE_NESTING:
        return f"the {what} nests deeper than {MESSAGE_NESTING} levels", {}
    try:
        value = parse_json(text, what, what)
    except InputError as exc:
        return exc.diagnostics[0].message, {}
    if not isinstance(value, dict):
        return f"the {what} is not a JSON object", {}
    return None, value
