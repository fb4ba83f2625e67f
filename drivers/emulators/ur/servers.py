"""The emulator's TCP side: listeners and one thread per connection (RTDE, dashboard, script).

Every socket operation has a timeout, every loop wakes at least every POLL_S to notice a close,
and a connection that breaks the protocol or exceeds a bound is closed with one log line.
Sessions share the :class:`~drivers.emulators.ur.controller.URController`; RTDE sessions
sample it for their output recipes at the requested frequency and write input packages to it.
"""

from __future__ import annotations

import contextlib
import logging
import re
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from drivers.emulators.ur import dashboard, rtde_fields
from drivers.emulators.ur import rtde_codec as rc
from drivers.emulators.ur.codes import CONTROLLER_VERSION
from drivers.emulators.ur.controller import URController

log = logging.getLogger(__name__)

POLL_S = 0.05  # longest a thread waits before re-checking its stop flag
SEND_TIMEOUT_S = 1.0
ACCEPT_BACKLOG = 8
MAX_SCRIPT_BYTES = 1024 * 1024
MAX_FREQUENCY_HZ = 500.0
_RECV_BYTES = 65536


class Session(threading.Thread):
    """One accepted connection, served on its own thread until closed."""

    kind = "session"

    def __init__(self, sock: socket.socket, peer: str, controller: URController) -> None:
        super().__init__(name=f"ur-emu-{self.kind}-{peer}", daemon=True)
        self.sock = sock
        self.peer = peer
        self.controller = controller
        self._stop_flag = threading.Event()
        sock.settimeout(SEND_TIMEOUT_S)

    def close(self) -> None:
        """Asks the thread to end; it closes its socket itself."""
        self._stop_flag.set()
        with contextlib.suppress(OSError):
            self.sock.shutdown(socket.SHUT_RDWR)

    @property
    def stopping(self) -> bool:
        """True once :meth:`close` was called."""
        return self._stop_flag.is_set()

    def run(self) -> None:
        try:
            self.serve()
        except rc.ProtocolError as exc:
            log.warning("%s %s: closing after a malformed package: %s", self.kind, self.peer, exc)
        except (OSError, UnicodeError) as exc:
            if not self.stopping:
                log.info("%s %s: connection ended: %s", self.kind, self.peer, exc)
        except Exception:  # a bug must not leave a half-open connection behind
            log.exception("%s %s: unexpected error", self.kind, self.peer)
        finally:
            with contextlib.suppress(OSError):
                self.sock.close()

    def serve(self) -> None:
        """The protocol; returns when the peer closes or on :meth:`close`."""
        raise NotImplementedError

    def wait_readable(self, timeout_s: float) -> bool:
        """True when data (or EOF) is waiting; False on timeout."""
        readable, _, _ = select.select([self.sock], [], [], max(0.0, min(timeout_s, POLL_S)))
        return bool(readable)

    def receive(self) -> bytes:
        """One recv after :meth:`wait_readable`; raises OSError on EOF."""
        data = self.sock.recv(_RECV_BYTES)
        if not data:
            raise ConnectionResetError("closed by the peer")
        return data


@dataclass
class _OutputStream:
    recipe: rc.Recipe
    getters: list[rtde_fields.Getter]
    period_s: float
    next_due_s: float = 0.0


class RtdeSession(Session):
    """RTDE protocol 2 (port 30004): setup requests, then streamed outputs and input packages."""

    kind = "rtde"

    def __init__(self, sock: socket.socket, peer: str, controller: URController,
                 frozen: threading.Event) -> None:
        super().__init__(sock, peer, controller)
        self.frozen = frozen
        self._reader = rc.PackageReader()
        self._outputs: list[_OutputStream] = []
        self._inputs: dict[int, rc.Recipe] = {}
        self._next_output_id = 1
        self._next_input_id = 1
        self._streaming = False

    def serve(self) -> None:
        while not self.stopping:
            now = time.monotonic()
            wait_s = POLL_S
            if self._streaming and self._outputs and not self.frozen.is_set():
                wait_s = min(s.next_due_s for s in self._outputs) - now
            if self.wait_readable(wait_s):
                for kind, payload in self._reader.feed(self.receive()):
                    self._handle(kind, payload)
            if self._streaming and not self.frozen.is_set():
                self._stream(time.monotonic())

    def _stream(self, now: float) -> None:
        sample = None
        for stream in self._outputs:
            if now < stream.next_due_s:
                continue
            sample = sample or self.controller.sample()
            self.sock.sendall(stream.recipe.encode([g(sample) for g in stream.getters]))
            stream.next_due_s += stream.period_s
            if stream.next_due_s < now:  # fell behind (or was frozen): no burst of old data
                stream.next_due_s = now + stream.period_s

    def _handle(self, kind: int, payload: bytes) -> None:
        t = rc.MessageType
        if kind == t.DATA_PACKAGE:
            self._input_package(payload)
        elif kind == t.REQUEST_PROTOCOL_VERSION:
            version = rc.decode_protocol_version(payload)
            self.sock.sendall(rc.encode_accepted(kind, version == rc.PROTOCOL_VERSION))
        elif kind == t.GET_URCONTROL_VERSION:
            self.sock.sendall(rc.encode_controller_version(CONTROLLER_VERSION))
        elif kind == t.CONTROL_PACKAGE_SETUP_OUTPUTS:
            self._setup_outputs(payload)
        elif kind == t.CONTROL_PACKAGE_SETUP_INPUTS:
            names = rc.decode_input_setup(payload)
            recipe, types = rc.build_recipe(self._next_input_id, names, rtde_fields.input_type)
            self.sock.sendall(rc.encode_setup_reply(kind, self._next_input_id, types))
            if recipe is not None:
                self._inputs[recipe.recipe_id] = recipe
            self._next_input_id += 1
        elif kind == t.CONTROL_PACKAGE_START:
            self._streaming = True
            now = time.monotonic()
            for stream in self._outputs:
                stream.next_due_s = now
            self.sock.sendall(rc.encode_accepted(kind, True))
        elif kind == t.CONTROL_PACKAGE_PAUSE:
            self._streaming = False
            self.sock.sendall(rc.encode_accepted(kind, True))
        elif kind == t.TEXT_MESSAGE:
            log.debug("rtde %s: text message ignored", self.peer)
        else:
            raise rc.ProtocolError(f"unknown package type {kind}")

    def _setup_outputs(self, payload: bytes) -> None:
        frequency_hz, names = rc.decode_output_setup(payload)
        recipe_id = self._next_output_id
        self._next_output_id += 1
        recipe, types = rc.build_recipe(recipe_id, names, rtde_fields.output_type)
        self.sock.sendall(rc.encode_setup_reply(rc.MessageType.CONTROL_PACKAGE_SETUP_OUTPUTS,
                                                recipe_id, types))
        if recipe is None:
            log.info("rtde %s: output recipe with unknown names %s", self.peer,
                     [n for n, ty in zip(names, types, strict=True) if ty == rc.NOT_FOUND])
            return
        if not 0 < frequency_hz <= MAX_FREQUENCY_HZ:  # also NaN
            log.info("rtde %s: frequency %r Hz replaced by %g Hz", self.peer, frequency_hz,
                     MAX_FREQUENCY_HZ)
            frequency_hz = MAX_FREQUENCY_HZ
        self._outputs.append(_OutputStream(recipe, rtde_fields.getters(recipe.names),
                                           1.0 / frequency_hz))

    def _input_package(self, payload: bytes) -> None:
        if not payload:
            raise rc.ProtocolError("empty data package")
        recipe = self._inputs.get(payload[0])
        if recipe is None:
            raise rc.ProtocolError(f"data package for unknown input recipe {payload[0]}")
        self.controller.write_inputs(recipe.names, recipe.decode(payload))


class DashboardSession(Session):
    """Dashboard server (port 29999): a greeting, then one reply line per command line."""

    kind = "dashboard"

    def serve(self) -> None:
        self.sock.sendall((dashboard.GREETING + "\n").encode("ascii"))
        buffer = b""
        while not self.stopping:
            if not self.wait_readable(POLL_S):
                continue
            buffer += self.receive()
            while b"\n" in buffer:
                raw, buffer = buffer.split(b"\n", 1)
                line = raw.decode("ascii", errors="replace").rstrip("\r")
                reply = dashboard.respond(line, self.controller)
                log.debug("dashboard %s: %r -> %r", self.peer, line, reply.text)
                self.sock.sendall((reply.text + "\n").encode("ascii", errors="replace"))
                if reply.close:
                    return
            if len(buffer) > dashboard.MAX_LINE_BYTES:
                raise rc.ProtocolError(f"command line longer than {dashboard.MAX_LINE_BYTES} "
                                       "bytes")


class ScriptSession(Session):
    """Script port (30003): URScript programs, ``def name():`` ... ``end``, never answered."""

    kind = "script"

    def serve(self) -> None:
        buffer = ""
        while not self.stopping:
            if not self.wait_readable(POLL_S):
                continue
            buffer += self.receive().decode("latin-1")
            if len(buffer) > MAX_SCRIPT_BYTES:
                raise rc.ProtocolError(f"script longer than {MAX_SCRIPT_BYTES} bytes")
            buffer = self._take_programs(buffer)

    def _take_programs(self, buffer: str) -> str:
        while True:
            stripped = buffer.lstrip()
            if not stripped:
                return ""
            if not stripped.startswith(("def ", "sec ")):
                # Single statements (primary-client commands) are not emulated.
                if "\n" not in stripped:
                    return stripped
                line, rest = stripped.split("\n", 1)
                log.info("script %s: ignoring statement %r", self.peer, line[:80])
                buffer = rest
                continue
            end = _program_end(stripped)
            if end < 0:
                return stripped
            self.controller.upload_script(stripped[:end])
            log.info("script %s: received a program of %d bytes", self.peer, end)
            buffer = stripped[end:]


_END_LINE = re.compile(r"^end[ \t]*\r?\n", re.MULTILINE)


def _program_end(text: str) -> int:
    """Index just past the ``end`` line at column 0 that closes the program, or -1."""
    match = _END_LINE.search(text)
    return match.end() if match else -1


SessionFactory = Callable[[socket.socket, str], Session]


class Listener(threading.Thread):
    """Accepts connections on one port and starts a session for each."""

    def __init__(self, host: str, port: int, factory: SessionFactory,
                 on_session: Callable[[Session], None]) -> None:
        super().__init__(name=f"ur-emu-listen-{host}:{port}", daemon=True)
        self.host, self.port = host, port
        self._factory = factory
        self._on_session = on_session
        self._stop_flag = threading.Event()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.bind((host, port))
            self.sock.listen(ACCEPT_BACKLOG)
            self.sock.settimeout(POLL_S)
        except OSError:
            self.sock.close()
            raise

    def close(self) -> None:
        """Stops accepting at once (new connections are refused); the thread then closes
        the listening socket."""
        self._stop_flag.set()
        with contextlib.suppress(OSError):
            self.sock.shutdown(socket.SHUT_RDWR)  # wakes accept() and refuses new SYNs

    def run(self) -> None:
        try:
            while not self._stop_flag.is_set():
                try:
                    conn, addr = self.sock.accept()
                except TimeoutError:
                    continue
                except OSError as exc:
                    if not self._stop_flag.is_set():
                        log.warning("listener %s:%d: accept failed: %s", self.host, self.port,
                                    exc)
                        time.sleep(POLL_S)
                    continue
                if self._stop_flag.is_set():
                    conn.close()
                    break
                try:
                    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                    session = self._factory(conn, f"{addr[0]}:{addr[1]}")
                    self._on_session(session)
                    session.start()
                except (OSError, RuntimeError) as exc:  # e.g. no thread could be started
                    log.warning("listener %s:%d: dropping a connection: %s", self.host,
                                self.port, exc)
                    conn.close()
        finally:
            self.sock.close()
