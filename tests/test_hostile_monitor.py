"""Hostile requests to the monitor and hostile monitor options.

The server is run in this process on 127.0.0.1 (port 0), as a live run's (with a gate and no
run behind it) and as a replay's; a few cases go to the real server process of a monitored run.
Every refused request must get its status code (or a websocket close with a code and a reason),
leave the run's state as it was (the gate neither paused, stepped nor halted; a replay page
not moved) and be logged in exactly one line, never a traceback. The options are run through
``tests/hostile.py`` and must end in one located error line and exit status 2.
"""

from __future__ import annotations

import asyncio
import http.client
import json
import logging
import os
import socket
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from hostile import cli, refused

from bt_gripper.monitor import server_available
from bt_gripper.monitor.adapter import Robot, TickSnapshot
from bt_gripper.monitor.control import Gate
from bt_gripper.monitor.guard import Access
from bt_gripper.monitor.state import MonitorData

pytestmark = pytest.mark.skipif(
    not server_available(), reason="needs the monitor extra: pip install -e '.[monitor]'"
)
WAIT_S = 30.0  # a bound for failures only: every wait ends when the thing happens
DT = 1.0 / 60.0
REPLAY_TICKS = 61  # a record of 1 s


def _until(predicate: Any, what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.005)


# -- the servers ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def live() -> Iterator[Any]:
    from bt_gripper.monitor.server import MonitorServer

    server = MonitorServer(MonitorData("t", 60.0, [], {}), host="127.0.0.1", port=0, gate=Gate())
    server.start()
    yield server
    server.close()


@pytest.fixture(scope="module")
def replay() -> Iterator[Any]:
    from bt_gripper.monitor.server import MonitorServer

    snaps = [TickSnapshot(k, k * DT, 1e-4, 0, None, None, None, [], Robot(30.0)) for k in range(REPLAY_TICKS)]
    data = MonitorData("t", 60.0, [], {}, mode="replay", snapshots=snaps)  # type: ignore[arg-type]
    server = MonitorServer(data, host="127.0.0.1", port=0)
    server.start()
    yield server
    server.close()


@pytest.fixture
def gate(live: Any) -> Gate:
    """A fresh gate for each case: what the run would do, had a request got through."""
    live.gate = Gate()
    return live.gate


def _untouched(gate: Gate) -> bool:
    return not gate.paused and not gate._step and not gate._halt


@pytest.fixture
def lines(caplog: pytest.LogCaptureFixture, live: Any, replay: Any) -> Any:
    """The log lines of a case (every logger: ours and uvicorn's), as a callable that waits for
    the first and returns them all."""
    caplog.set_level(logging.WARNING)
    caplog.clear()
    live.refusals = replay.refusals = 0  # each case is logged as if it were the run's first

    def read(at_least: int = 1) -> list[logging.LogRecord]:
        _until(lambda: len(caplog.records) >= at_least, "the log line")
        return list(caplog.records)

    return read


def _one_line(records: list[logging.LogRecord], *parts: str) -> None:
    assert len(records) == 1, [r.getMessage() for r in records]
    record = records[0]
    message = record.getMessage()
    assert record.exc_info is None and "\n" not in message and "Traceback" not in message
    assert message.startswith("monitor: refused ") and all(p in message for p in parts), message


# -- HTTP -----------------------------------------------------------------------------------------
def _request(
    server: Any,
    method: str,
    path: str,
    body: bytes | None = None,
    headers: dict[str, str] | None = None,
    *,
    host: str | None = None,
    chunked: bool = False,
    more: Sequence[tuple[str, str]] = (),
    reset_ok: bool = False,
) -> tuple[int, bytes]:
    """A request with exactly these headers (``host`` None: the server's own ``Host``; ``more``
    after them, repeated names included). ``reset_ok``: an answer cut by a reset reads as b""."""
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=WAIT_S)
    conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
    for name, value in [("Host", host or f"127.0.0.1:{server.port}"), *(headers or {}).items(), *more]:
        if value != "":
            conn.putheader(name, value)
    if body is not None and not chunked:
        conn.putheader("Content-Length", str(len(body)))
    if chunked:
        conn.putheader("Transfer-Encoding", "chunked")
    conn.endheaders()
    if body is not None:
        if chunked:
            for k in range(0, len(body), 1024):
                part = body[k : k + 1024]
                conn.send(f"{len(part):x}\r\n".encode() + part + b"\r\n")
            conn.send(b"0\r\n\r\n")
        else:
            conn.send(body)
    resp = conn.getresponse()
    try:
        data = resp.read()
    except ConnectionResetError:
        if not reset_ok:
            raise
        data = b""
    conn.close()
    return resp.status, data


JSON = {"Content-Type": "application/json"}


@dataclass
class Control:
    """A control request: its body (``TOKEN`` stands for the run's token), headers, and what
    must come back."""

    body: Any
    status: int
    says: str
    headers: dict[str, str] = field(default_factory=lambda: dict(JSON))
    host: str | None = None  # PORT stands for the server's port
    chunked: bool = False
    more: list[tuple[str, str]] = field(default_factory=list)  # headers after these, repeats too


def _pause(token: str = "TOKEN") -> bytes:
    return json.dumps({"action": "pause", "token": token}).encode()


CONTROLS = {
    # another site's page in the user's browser
    "cross-site-origin": Control(_pause(), 403, "another site", {**JSON, "Origin": "http://evil.example"}),
    "null-origin": Control(_pause(), 403, "another site", {**JSON, "Origin": "null"}),
    "origin-other-port": Control(_pause(), 403, "another site", {**JSON, "Origin": "http://127.0.0.1:1"}),
    "origin-https": Control(_pause(), 403, "another site", {**JSON, "Origin": "https://127.0.0.1:PORT"}),
    "origin-with-path": Control(_pause(), 403, "another site", {**JSON, "Origin": "http://127.0.0.1:PORT/x"}),
    "origin-localhost-for-127": Control(
        _pause(), 403, "another site", {**JSON, "Origin": "http://localhost:PORT"}
    ),
    "two-origins": Control(
        _pause(),
        403,
        "one Host",
        {**JSON, "Origin": "http://127.0.0.1:PORT"},
        more=[("Origin", "http://evil.example")],
    ),
    # DNS rebinding: the attacker's name now points at 127.0.0.1, so its page is "same origin"
    "rebinding-host": Control(
        _pause(),
        403,
        "rebinding",
        {**JSON, "Origin": "http://rebind.evil.example:PORT"},
        host="rebind.evil.example:PORT",
    ),
    "foreign-host": Control(_pause(), 403, "not this server", host="evil.example:PORT"),
    "host-other-port": Control(_pause(), 403, "not this server", host="127.0.0.1:1"),
    "host-without-port": Control(_pause(), 403, "not this server", host="127.0.0.1"),
    "host-with-userinfo": Control(_pause(), 403, "not this server", host="x@127.0.0.1:PORT"),
    "host-garbage": Control(_pause(), 403, "not this server", host="[::1"),
    "host-suffix": Control(_pause(), 403, "not this server", host="127.0.0.1.evil.example:PORT"),
    # what a form or a no-preflight fetch can send
    "text-plain": Control(_pause(), 415, "application/json", {"Content-Type": "text/plain"}),
    "form-urlencoded": Control(
        b"action=pause", 415, "application/json", {"Content-Type": "application/x-www-form-urlencoded"}
    ),
    "multipart": Control(_pause(), 415, "application/json", {"Content-Type": "multipart/form-data; b=x"}),
    "no-content-type": Control(_pause(), 415, "application/json", {"Content-Type": ""}),
    "json-lookalike": Control(_pause(), 415, "application/json", {"Content-Type": "application/jsonp"}),
    # the token
    "missing-token": Control(json.dumps({"action": "pause"}).encode(), 403, "token"),
    "wrong-token": Control(_pause("not-the-token"), 403, "token"),
    "empty-token": Control(_pause(""), 403, "token"),
    "token-a-number": Control(b'{"action": "pause", "token": 12345}', 403, "token"),
    "token-a-list": Control(b'{"action": "pause", "token": ["TOKEN"]}', 403, "token"),
    "token-non-ascii": Control(_pause("tök\u00e9n"), 403, "token"),
    "wrong-token-header": Control(
        json.dumps({"action": "pause"}).encode(), 403, "token", {**JSON, "X-Monitor-Token": "nope"}
    ),
    # size
    "oversize-5mb": Control(json.dumps({"action": "x" * 5_000_000}).encode(), 413, "at most 4096 bytes"),
    "oversize-by-one": Control(b" " * 4097, 413, "at most 4096 bytes"),
    "oversize-chunked": Control(b" " * 20_000, 413, "at most 4096 bytes", chunked=True),
    # shape
    "not-json": Control(b"action=pause", 400, "not valid JSON"),
    "empty-body": Control(b"", 400, "not valid JSON"),
    "not-utf8": Control(b'{"action": "\xff\xfe"}', 400, "not valid JSON"),
    "json-array": Control(b'["pause"]', 400, "not a JSON object"),
    "json-string": Control(b'"pause"', 400, "not a JSON object"),
    "json-number": Control(b"42", 400, "not a JSON object"),
    "json-null": Control(b"null", 400, "not a JSON object"),
    "deep-json-lists": Control(b"[" * 2000 + b"]" * 2000, 400, "nests deeper than"),
    "deep-json-objects": Control(b'{"a":' * 20 + b"1" + b"}" * 20, 400, "nests deeper than"),
    # the action
    "unknown-action": Control(b'{"action": "jump", "token": "TOKEN"}', 400, "unknown action 'jump'"),
    "action-a-list": Control(b'{"action": ["halt"], "token": "TOKEN"}', 400, "unknown action"),
    "action-missing": Control(b'{"token": "TOKEN"}', 400, "unknown action 'None'"),
    "action-case": Control(b'{"action": "HALT", "token": "TOKEN"}', 400, "unknown action"),
    "action-long": Control(json.dumps({"action": "y" * 3900, "token": "TOKEN"}).encode(), 400, "unknown"),
    "action-control-chars": Control(b'{"action": "pa\\u0000use\\u001b[2J", "token": "TOKEN"}', 400, "\\x00"),
}


def _fill(text: str, server: Any) -> str:
    return text.replace("PORT", str(server.port)).replace("TOKEN", server.token)


@pytest.mark.parametrize("case", list(CONTROLS), ids=list(CONTROLS))
def test_a_hostile_control_is_refused_and_changes_nothing(
    live: Any, gate: Gate, lines: Any, case: str
) -> None:
    c = CONTROLS[case]
    body = c.body.replace(b"TOKEN", live.token.encode())
    headers = {k: _fill(v, live) for k, v in c.headers.items()}
    host = _fill(c.host, live) if c.host else None
    more = [(k, _fill(v, live)) for k, v in c.more]
    status, answer = _request(
        live, "POST", "/api/control", body, headers, host=host, chunked=c.chunked, more=more
    )
    assert status == c.status, answer
    error = json.loads(answer)["error"]
    assert c.says in error
    assert len(answer) < 400  # nothing of the request is echoed beyond a short excerpt
    assert _untouched(gate)
    _one_line(lines(), "POST /api/control", c.says)


def test_two_host_headers_are_refused_by_the_http_layer(
    live: Any, gate: Gate, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING)
    more = [("Host", f"evil.example:{live.port}")]
    # the 400 comes before the body is read, so closing may reset the rest of the answer
    status, answer = _request(live, "POST", "/api/control", _pause(live.token), JSON, more=more,
                              reset_ok=True)
    assert status == 400 and answer in (b"Invalid HTTP request received.", b"") and _untouched(gate)
    _until(lambda: caplog.records, "uvicorn's line")
    assert [(r.name, r.getMessage(), r.exc_info) for r in caplog.records] == [
        ("uvicorn.error", "Invalid HTTP request received.", None)
    ]


@pytest.mark.parametrize(
    ("path", "host"),
    [
        ("/", "evil.example:PORT"),
        ("/static/app.js", "rebind.evil.example:PORT"),
        ("/ws", "evil.example:PORT"),
    ],
    ids=["page", "static", "ws-path-as-http"],
)
def test_a_rebinding_read_of_the_page_is_refused(live: Any, lines: Any, path: str, host: str) -> None:
    status, answer = _request(live, "GET", path, host=_fill(host, live))
    assert status == 403 and b"<html" not in answer and b"import" not in answer
    _one_line(lines(), f"GET {path}", "not this server")


def test_a_replay_has_no_controls(replay: Any, lines: Any) -> None:
    status, answer = _request(replay, "POST", "/api/control", _pause(replay.token), JSON)
    assert status == 409 and "no controls" in json.loads(answer)["error"]
    _one_line(lines(), "a replay has no controls")


@pytest.mark.parametrize(
    ("headers", "host"),
    [
        ({**JSON}, None),
        ({**JSON, "Origin": "http://127.0.0.1:PORT"}, None),
        ({**JSON, "Origin": "http://localhost:PORT"}, "localhost:PORT"),
        ({"Content-Type": "application/json; charset=utf-8", "X-Monitor-Token": "TOKEN"}, "LOCALHOST:PORT"),
    ],
    ids=["no-origin", "same-origin", "localhost", "token-in-header"],
)
def test_the_page_own_controls_still_work(
    live: Any, gate: Gate, caplog: Any, headers: Any, host: Any
) -> None:
    body = _pause() if "X-Monitor-Token" not in headers else json.dumps({"action": "pause"}).encode()
    status, answer = _request(
        live,
        "POST",
        "/api/control",
        body.replace(b"TOKEN", live.token.encode()),
        {k: _fill(v, live) for k, v in headers.items()},
        host=_fill(host, live) if host else None,
    )
    assert (status, json.loads(answer)) == (200, {"ok": True, "paused": True}) and gate.paused
    assert not caplog.records


# -- websockets -----------------------------------------------------------------------------------
def _handshake(server: Any, path: str, host: str, origin: str | None) -> tuple[int, bytes]:
    """A websocket upgrade request with exactly these headers; the status and the body."""
    lines_ = [
        f"GET {path} HTTP/1.1",
        f"Host: {host}",
        "Upgrade: websocket",
        "Connection: Upgrade",
        "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==",
        "Sec-WebSocket-Version: 13",
    ]
    if origin is not None:
        lines_.append(f"Origin: {origin}")
    with socket.create_connection(("127.0.0.1", server.port), timeout=WAIT_S) as sock:
        sock.sendall(("\r\n".join(lines_) + "\r\n\r\n").encode())
        answer = b""
        while b"\r\n\r\n" not in answer:
            chunk = sock.recv(65536)
            if not chunk:
                break
            answer += chunk
        head, _, body = answer.partition(b"\r\n\r\n")
        status = int(head.split()[1])
        if status != 101:
            while chunk := sock.recv(65536):
                body += chunk
    return status, body


HANDSHAKES = {
    "cross-site-origin": ("/ws?token=TOKEN", "127.0.0.1:PORT", "http://evil.example", "another site"),
    "null-origin": ("/ws", "127.0.0.1:PORT", "null", "another site"),
    "foreign-host": ("/ws", "evil.example:PORT", None, "not this server"),
    "rebinding": ("/ws", "rebind.evil.example:PORT", "http://rebind.evil.example:PORT", "rebinding"),
    "wrong-token": ("/ws?token=nope", "127.0.0.1:PORT", "http://127.0.0.1:PORT", "token"),
    "empty-token": ("/ws?token=", "127.0.0.1:PORT", None, "token"),
}


@pytest.mark.parametrize("case", list(HANDSHAKES), ids=list(HANDSHAKES))
def test_a_hostile_websocket_is_refused_before_it_opens(live: Any, lines: Any, case: str) -> None:
    path, host, origin, says = HANDSHAKES[case]
    status, body = _handshake(live, _fill(path, live), _fill(host, live), origin and _fill(origin, live))
    assert status == 403 and says in json.loads(body)["error"]
    assert b"blackboard" not in body and not live._clients
    _one_line(lines(), "websocket /ws", says)


def test_pages_beyond_the_cap_are_refused_and_the_open_ones_kept(live: Any, lines: Any) -> None:
    from bt_gripper.monitor.server import MAX_PAGES

    host, origin = f"127.0.0.1:{live.port}", f"http://127.0.0.1:{live.port}"
    opened = []
    try:
        for _ in range(MAX_PAGES):
            sock = socket.create_connection(("127.0.0.1", live.port), timeout=WAIT_S)
            opened.append(sock)
            sock.sendall((f"GET /ws?token={live.token} HTTP/1.1\r\nHost: {host}\r\nOrigin: {origin}\r\n"
                          "Upgrade: websocket\r\nConnection: Upgrade\r\n"
                          "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
                         .encode())
            assert sock.recv(12).endswith(b"101")
        _until(lambda: len(live._clients) == MAX_PAGES, "every page to be streamed to")
        status, body = _handshake(live, f"/ws?token={live.token}", host, origin)
        assert status == 503 and "pages are open already" in json.loads(body)["error"]
        assert len(live._clients) == MAX_PAGES
        _one_line(lines(), "websocket /ws", "pages are open already")
    finally:
        for sock in opened:
            sock.close()
    _until(lambda: not live._clients, "the server to drop the closed pages")
    assert _handshake(live, f"/ws?token={live.token}", host, origin)[0] == 101


def test_the_page_own_websocket_opens(live: Any) -> None:
    origin = f"http://127.0.0.1:{live.port}"
    status, _ = _handshake(live, f"/ws?token={live.token}", f"127.0.0.1:{live.port}", origin)
    assert status == 101


async def _closed_after(server: Any, message: str | bytes) -> tuple[int, str, list[str]]:
    """Open the page's websocket, read until the first state, send ``message``; the close code
    and reason the server answers with, and the types of what came between."""
    import websockets

    url = f"ws://127.0.0.1:{server.port}/ws?token={server.token}"
    async with websockets.connect(url, origin=f"http://127.0.0.1:{server.port}", max_size=None) as ws:
        while json.loads(await ws.recv())["type"] != "state":
            pass
        await ws.send(message)
        between: list[str] = []
        try:
            while True:
                between.append(json.loads(await asyncio.wait_for(ws.recv(), WAIT_S))["type"])
        except websockets.ConnectionClosed as exc:
            assert exc.rcvd is not None, "the server did not close the websocket"
            return exc.rcvd.code, exc.rcvd.reason, between


MESSAGES: dict[str, tuple[str | bytes, int, str]] = {
    "binary-frame": (b"\x00\x01binary", 1003, "binary"),
    "binary-json": (b'{"seek": 1}', 1003, "binary"),
    "oversize": ("x" * (64 * 1024 + 1), 1009, ""),
    "oversize-json": (json.dumps({"seek": 1, "pad": "x" * 70_000}), 1009, ""),
    "not-json": ("seek 3", 1008, "not valid JSON"),
    "json-array": ("[1, 2]", 1008, "not a JSON object"),
    "deep-json": ("[" * 2000 + "]" * 2000, 1008, "nests deeper"),
    "live-seek": ('{"seek": 0}', 1008, "a live page sends no messages"),
}


@pytest.mark.parametrize("case", list(MESSAGES), ids=list(MESSAGES))
def test_a_hostile_page_message_closes_its_websocket(live: Any, gate: Gate, lines: Any, case: str) -> None:
    message, code, says = MESSAGES[case]
    got_code, reason, _ = asyncio.run(_closed_after(live, message))
    assert got_code == code and says in reason
    _until(lambda: not live._clients, "the server to drop the page")
    assert _untouched(gate)
    _one_line(lines(), "websocket /ws", says or "over 65536 bytes")


SEEKS = {
    "nan": ("NaN", "finite"),
    "infinity": ("Infinity", "finite"),
    "minus-infinity": ("-Infinity", "finite"),
    "overflow": ("1e999", "finite"),
    "huge-integer": ("1" + "0" * 400, "finite"),
    "too-many-digits": ("1" * 5000, "not valid JSON"),
    "negative": ("-1", "before the start"),
    "negative-tiny": ("-1e-9", "before the start"),
    "beyond-the-end": ("1.5", "beyond the end"),
    "far-beyond": ("1e300", "beyond the end"),
    "string": ('"3"', "expected a number"),
    "bool": ("true", "expected a number"),
    "null": ("null", "expected a number"),
    "list": ("[1]", "expected a number"),
    "object": ('{"t": 1}', "expected a number"),
}


@pytest.mark.parametrize("case", list(SEEKS), ids=list(SEEKS))
def test_a_bad_replay_seek_closes_the_websocket_without_moving(replay: Any, lines: Any, case: str) -> None:
    value, says = SEEKS[case]
    code, reason, between = asyncio.run(_closed_after(replay, '{"seek": ' + value + "}"))
    assert code == 1008 and says in reason
    assert "state" not in between  # the page was not moved
    _until(lambda: not replay._clients, "the server to drop the page")
    _one_line(lines(), "websocket /ws", says)


@pytest.mark.parametrize(
    "message", ['{"t": 1}', '{"seek": 1, "speed": 2}', "{}"], ids=["other-key", "extra-key", "empty"]
)
def test_a_replay_message_other_than_a_seek_is_refused(replay: Any, lines: Any, message: str) -> None:
    code, reason, between = asyncio.run(_closed_after(replay, message))
    assert code == 1008 and "seek" in reason and "state" not in between
    _until(lambda: not replay._clients, "the server to drop the page")
    _one_line(lines(), "expected {")


def test_a_good_seek_still_moves_the_replay(replay: Any, caplog: Any) -> None:
    import websockets

    async def seek() -> float:
        async with websockets.connect(f"ws://127.0.0.1:{replay.port}/ws") as ws:
            while json.loads(await ws.recv())["type"] != "state":
                pass
            await ws.send(json.dumps({"seek": 0.5}))
            while (m := json.loads(await ws.recv()))["type"] != "state":
                pass
            return float(m["t"])

    assert asyncio.run(seek()) == pytest.approx(0.5, abs=DT)
    assert not caplog.records


# -- the checks by themselves -------------------------------------------------------------------
@pytest.mark.parametrize(
    ("bound", "host", "ok"),
    [
        ("0.0.0.0", "192.168.1.20:8765", True),  # a wildcard bind: any of the machine's addresses
        ("0.0.0.0", "[fe80::1]:8765", True),
        ("0.0.0.0", "localhost:8765", True),
        ("0.0.0.0", "evil.example:8765", False),  # but no name an attacker could point at it
        ("0.0.0.0", "192.168.1.20:80", False),
        ("cell-pc", "cell-pc:8765", True),
        ("cell-pc", "CELL-PC:8765", True),
        ("cell-pc", "127.0.0.1:8765", False),  # not bound there
        ("::1", "[::1]:8765", True),
        ("::1", "localhost:8765", True),
        ("192.168.1.20", "192.168.1.20:8765", True),
        ("192.168.1.20", "localhost:8765", False),
    ],
)
def test_which_host_headers_name_this_server(bound: str, host: str, ok: bool) -> None:
    assert (Access(bound, 8765, "t").refusal(host, None) is None) == ok


@pytest.mark.parametrize("bound", ["0.0.0.0", "::", "127.0.0.1", "::1"])
def test_the_printed_url_opens_and_passes_the_host_check(bound: str) -> None:
    from urllib.parse import urlsplit

    from bt_gripper.monitor.guard import page_url

    url = urlsplit(page_url(bound, 8765, "t0k"))
    assert url.hostname not in ("0.0.0.0", "::")  # a wildcard is no address to open
    assert url.query == "token=t0k" and url.port == 8765
    assert Access(bound, 8765, "t0k").refusal(url.netloc, f"{url.scheme}://{url.netloc}") is None


def test_the_token_is_compared_whatever_it_is() -> None:
    access = Access("127.0.0.1", 8765, "secret")
    assert access.token_ok("secret")
    assert not any(access.token_ok(v) for v in (None, "", "secre", "secret ", 1, ["secret"], "sécret"))


def test_refusals_beyond_the_bound_are_not_logged(
    live: Any, gate: Gate, lines: Any, monkeypatch: Any
) -> None:
    from bt_gripper.monitor import server as server_mod

    monkeypatch.setattr(server_mod, "MAX_REFUSAL_LINES", 2)
    monkeypatch.setattr(live, "refusals", 0)
    for _ in range(6):
        assert _request(live, "POST", "/api/control", _pause("x"), JSON)[0] == 403
    records = lines(3)
    assert len(records) == 3 and "further refusals are not logged" in records[-1].getMessage()
    assert live.refusals == 6 and _untouched(gate)


# -- the real server process ----------------------------------------------------------------------
PROCESS_CASES = [  # (headers, Host, with the token, status)
    ({"Content-Type": "text/plain", "Origin": "http://evil.example"}, None, True, 403),
    (dict(JSON), "evil.example:PORT", True, 403),
    ({"Content-Type": "text/plain"}, None, True, 415),
    (dict(JSON), None, False, 403),
]


def test_the_server_process_refuses_and_logs_one_line_each(capfd: Any, monkeypatch: Any) -> None:
    from bt_gripper.engine.loader import TreeLoader
    from bt_gripper.engine.records import Recorder
    from bt_gripper.engine.registry import Registry
    from bt_gripper.monitor import RunHooks

    tree = TreeLoader(Registry(), {}).load_text("name: w\nrate_hz: 60\nroot:\n  wait: {seconds: 1}\n")
    with open(os.devnull, "w") as quiet:  # spawned here, so that it writes to capfd's stderr
        hooks = RunHooks(Recorder(), None, {}, tree, monitor_port=0, speed=None, out=quiet)
    try:
        server = hooks.server
        commands: list[str] = []  # what reaches the run's gate, in order
        monkeypatch.setattr(hooks.gate, "command", commands.append)
        for headers, host, token, status in PROCESS_CASES:
            body = _pause(server.token if token else "")
            got = _request(server, "POST", "/api/control", body, headers, host=host and _fill(host, server))
            assert got[0] == status, (headers, host, got)
        # then the page's own command: commands reach the gate in order, so once it is there, a
        # refused one that got through would be before it
        assert _request(server, "POST", "/api/control", _pause(server.token), JSON)[0] == 200
        _until(lambda: commands, "the page's command at the gate")
        assert commands == ["pause"]
        err: list[str] = []
        _until(
            lambda: err.append(capfd.readouterr().err) or "".join(err).count("\n") >= len(PROCESS_CASES),
            "the server process's lines",
        )
    finally:
        hooks.close()
    logged = "".join(err).splitlines()
    assert len(logged) == len(PROCESS_CASES), logged
    assert all(line.startswith("WARNING bt_gripper.monitor.server: monitor: refused POST") for line in logged)


# -- the options ----------------------------------------------------------------------------------
TREE = "name: t\nroot: {wait: {seconds: 0.05}}\n"
OPTIONS = {
    "port-99999": (["--monitor", "99999"], "--monitor", "port 99999 is out of range"),
    "port-65536": (["--monitor", "65536"], "--monitor", "port 65536 is out of range"),
    "port-minus-5": (["--monitor", "-5"], "--monitor", "port -5 is out of range"),
    "port-minus-1": (["--monitor", "-1"], "--monitor", "out of range"),
    "port-huge": (["--monitor", "9" * 30], "--monitor", "out of range"),
    "port-abc": (["--monitor", "abc"], "main.py", "argument --monitor: invalid int value: 'abc'"),
    "port-float": (["--monitor", "80.5"], "main.py", "invalid int value"),
    "port-nan": (["--monitor", "nan"], "main.py", "invalid int value"),
    "port-empty": (["--monitor", ""], "main.py", "invalid int value"),
    "host-999": (["--monitor", "0", "--monitor-host", "999.1.1.1"], "--monitor-host", "not an IPv4 address"),
    "host-300": (["--monitor", "0", "--monitor-host", "300.0.0.1"], "--monitor-host", "not an IPv4 address"),
    "host-short-ipv4": (["--monitor", "0", "--monitor-host", "1.2.3"], "--monitor-host", "not an IPv4"),
    "host-bad-ipv6": (["--monitor", "0", "--monitor-host", "::g"], "--monitor-host", "not an IPv6 address"),
    "host-with-port": (
        ["--monitor", "0", "--monitor-host", "127.0.0.1:8765"],
        "--monitor-host",
        "the port goes to --monitor",
    ),
    "host-url": (["--monitor", "0", "--monitor-host", "http://x"], "--monitor-host", "not an address"),
    "host-space": (["--monitor", "0", "--monitor-host", "bad host"], "--monitor-host", "not an address"),
    "host-control-char": (["--monitor", "0", "--monitor-host", "a\x1bb"], "--monitor-host", "\\x1b"),
    "host-empty": (["--monitor", "0", "--monitor-host", ""], "--monitor-host", "an empty address"),
    "host-long-label": (
        ["--monitor", "0", "--monitor-host", "a" * 64 + ".example"],
        "--monitor-host",
        "not a host name",
    ),
    "host-not-this-machine": (
        ["--monitor", "0", "--monitor-host", "192.0.2.1"],
        "--monitor-host",
        "not an address of this machine",
    ),
}


@pytest.mark.parametrize("case", list(OPTIONS), ids=list(OPTIONS))
def test_a_bad_monitor_option_is_one_line(tmp_path: Path, case: str) -> None:
    argv, place, says = OPTIONS[case]
    (tmp_path / "t.yaml").write_text(TREE, encoding="utf-8")
    match = refused(cli(tmp_path, "--tree", "t.yaml", "--no-record", *argv), place=place, contains=says)
    assert match["line"] is None  # an option has no line


def test_a_busy_port_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "t.yaml").write_text(TREE, encoding="utf-8")
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        out = cli(tmp_path, "--tree", "t.yaml", "--no-record", "--monitor", str(port))
    refused(out, place="--monitor", contains=f"cannot listen on 127.0.0.1:{port}: Address already in use")
    assert "monitor: http" not in out.out


def test_a_name_that_does_not_resolve_is_one_line(
    monkeypatch: Any, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # in this process, so that no name is looked up beyond this machine
    from bt_gripper.cli import main

    def no_such_name(*args: Any, **kwargs: Any) -> Any:
        raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")

    monkeypatch.setattr(socket, "getaddrinfo", no_such_name)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "t.yaml").write_text(TREE, encoding="utf-8")
    argv = ["--tree", "t.yaml", "--no-record", "--monitor", "0", "--monitor-host", "cell-pc.invalid"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == "--monitor-host: error: cannot resolve 'cell-pc.invalid': Name or service not known\n"


def test_the_monitor_options_are_checked_before_the_record_extras_are_written(tmp_path: Path) -> None:
    (tmp_path / "t.yaml").write_text(TREE, encoding="utf-8")
    out = cli(tmp_path, "--tree", "t.yaml", "--record", str(tmp_path / "rec"), "--monitor", "99999")
    refused(out, place="--monitor")
    assert not (tmp_path / "rec" / "ticks.csv").exists()  # (the run's recorder made rec/ before)
