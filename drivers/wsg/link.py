"""TCP transport of the WSG binary protocol: one socket, one reader thread, mailboxes by id.

Pending and final answers of motion commands interleave with other traffic (a stop while
moving, periodic updates), so answers are not matched to requests by order: a single reader
decodes frames and files each under its command id; callers wait on the id they expect.
Every wait and every write has a deadline.
"""

from __future__ import annotations

import contextlib
import logging
import select
import socket
import threading
from collections import deque
from collections.abc import Callable

from drivers.base import DeviceDisconnectedError, DeviceError, DeviceTimeoutError
from drivers.wsg.errors import WsgProtocolError
from drivers.wsg.protocol import CorruptFrame, Frame, FrameDecoder, command_name, encode_frame

log = logging.getLogger(__name__)

FrameCallback = Callable[[Frame], None]
FaultCallback = Callable[[str, str], None]

_MAILBOX_DEPTH = 16
_READER_POLL_S = 0.05  # how often the reader checks for shutdown while the line is quiet


class WsgLink:
    """A connection to one gripper; ``open()`` connects, ``close()`` drops the socket.

    Args:
        host, port: the gripper's address.
        device: device name used in errors.
        connect_timeout_s: deadline of the TCP connect.
        io_timeout_s: default deadline of a write and of waiting for an answer.
        on_fault: called as ``on_fault(fault, detail)`` for corrupt frames and lost links.
    """

    def __init__(self, host: str, port: int, *, device: str = "gripper",
                 connect_timeout_s: float = 2.0, io_timeout_s: float = 1.0,
                 on_fault: FaultCallback | None = None) -> None:
        self.host = host
        self.port = port
        self.device = device
        self.connect_timeout_s = connect_timeout_s
        self.io_timeout_s = io_timeout_s
        self._on_fault = on_fault
        self._sock: socket.socket | None = None
        self._reader: threading.Thread | None = None
        self._cond = threading.Condition()
        self._send_lock = threading.Lock()
        self._mailboxes: dict[int, deque[Frame | CorruptFrame]] = {}
        self._subscribers: dict[int, FrameCallback] = {}
        self._frame_hooks: list[Callable[[int], None]] = []
        self._lost: DeviceError | None = None
        self._closing = False
        self.corrupt_frames = 0

    # ------------------------------------------------------------------ lifecycle

    @property
    def is_open(self) -> bool:
        """True while the socket is up and the reader has not seen it drop."""
        return self._sock is not None and self._lost is None

    def open(self) -> None:
        """Connects; raises DeviceTimeoutError or DeviceDisconnectedError if it cannot."""
        self.close()
        try:
            sock = socket.create_connection((self.host, self.port),
                                            timeout=self.connect_timeout_s)
        except TimeoutError as exc:
            raise DeviceTimeoutError(
                self.device, f"no TCP connection to {self.host}:{self.port} within "
                             f"{self.connect_timeout_s} s") from exc
        except OSError as exc:
            raise DeviceDisconnectedError(
                self.device, f"cannot connect to {self.host}:{self.port}: {exc}") from exc
        sock.settimeout(self.io_timeout_s)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        with self._cond:
            self._sock = sock
            self._lost = None
            self._closing = False
            self._mailboxes.clear()
        self._reader = threading.Thread(target=self._read_loop, args=(sock,),
                                        name=f"wsg-reader-{self.port}", daemon=True)
        self._reader.start()

    def close(self) -> None:
        """Drops the socket and stops the reader; safe to call twice."""
        with self._cond:
            sock, self._sock = self._sock, None
            self._closing = True
            self._cond.notify_all()
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            sock.close()
        reader, self._reader = self._reader, None
        if reader is not None and reader is not threading.current_thread():
            reader.join(timeout=1.0)

    # ------------------------------------------------------------------ sending / waiting

    def send(self, command_id: int, payload: bytes = b"") -> None:
        """Writes one frame within ``io_timeout_s``."""
        frame = encode_frame(command_id, payload)
        with self._send_lock:
            sock = self._sock
            self._raise_if_lost()
            if sock is None:
                raise DeviceDisconnectedError(self.device, "not connected")
            try:
                sock.sendall(frame)
            except TimeoutError as exc:
                raise DeviceTimeoutError(
                    self.device, f"writing {command_name(command_id)} took longer than "
                                 f"{self.io_timeout_s} s") from exc
            except OSError as exc:
                self._mark_lost(f"write of {command_name(command_id)} failed: {exc}")
                self._raise_if_lost()

    def discard(self, command_id: int) -> None:
        """Forgets queued answers to ``command_id`` (late answers to an earlier request)."""
        with self._cond:
            self._mailboxes.pop(command_id, None)

    def request(self, command_id: int, payload: bytes = b"", *,
                timeout_s: float | None = None) -> Frame:
        """Sends a command and returns the first answer with the same id."""
        self.discard(command_id)
        self.send(command_id, payload)
        return self.wait(command_id, timeout_s=timeout_s)

    def wait(self, command_id: int, *, timeout_s: float | None = None) -> Frame:
        """Returns the next frame with ``command_id``, waiting at most ``timeout_s``.

        Raises DeviceTimeoutError on silence, DeviceDisconnectedError if the link drops while
        waiting, WsgProtocolError if the answer arrived corrupt.
        """
        deadline_s = self.io_timeout_s if timeout_s is None else timeout_s
        with self._cond:
            got = self._cond.wait_for(
                lambda: bool(self._mailboxes.get(command_id)) or self._lost is not None
                or self._sock is None,
                timeout=deadline_s)
            box = self._mailboxes.get(command_id)
            if box:
                item = box.popleft()
                if isinstance(item, CorruptFrame):
                    raise WsgProtocolError(
                        self.device, f"answer to {command_name(command_id)} failed its CRC "
                                     f"({item.raw.hex(' ')})")
                return item
            self._raise_if_lost()
            if self._sock is None:
                raise DeviceDisconnectedError(self.device, "link closed while waiting")
            if not got:
                raise DeviceTimeoutError(
                    self.device, f"no answer to {command_name(command_id)} within "
                                 f"{deadline_s} s")
            raise DeviceTimeoutError(self.device, f"no answer to {command_name(command_id)}")

    # ------------------------------------------------------------------ periodic updates

    def subscribe(self, command_id: int, callback: FrameCallback) -> None:
        """Calls ``callback(frame)`` (on the reader thread) for every frame with this id."""
        with self._cond:
            self._subscribers[command_id] = callback

    def unsubscribe(self, command_id: int) -> None:
        """Stops calling the callback registered for ``command_id``."""
        with self._cond:
            self._subscribers.pop(command_id, None)

    def add_frame_hook(self, hook: Callable[[int], None]) -> None:
        """Calls ``hook(command_id)`` after every frame is filed (wakes worker threads)."""
        self._frame_hooks.append(hook)

    # ------------------------------------------------------------------ reader

    def _read_loop(self, sock: socket.socket) -> None:
        decoder = FrameDecoder()
        while True:
            with self._cond:
                if self._closing or self._sock is not sock:
                    return
            try:
                readable, _, _ = select.select([sock], [], [], _READER_POLL_S)
                if not readable:
                    continue
                data = sock.recv(4096)
            except (OSError, ValueError) as exc:
                self._mark_lost(f"read failed: {exc}", sock)
                return
            if not data:
                self._mark_lost("the gripper closed the connection", sock)
                return
            for item in decoder.feed(data):
                self._dispatch(item)

    def _dispatch(self, item: Frame | CorruptFrame) -> None:
        callback = None
        with self._cond:
            box = self._mailboxes.setdefault(item.command_id, deque(maxlen=_MAILBOX_DEPTH))
            box.append(item)
            if isinstance(item, Frame):
                callback = self._subscribers.get(item.command_id)
            else:
                self.corrupt_frames += 1
            self._cond.notify_all()
        if isinstance(item, CorruptFrame):
            log.warning("%s: corrupt frame dropped (%s)", self.device, item.raw.hex(" "))
            self._fault("corrupt_frame", f"CRC mismatch in frame {item.raw[:8].hex(' ')}...")
        elif callback is not None:
            try:
                callback(item)
            except Exception:
                log.exception("%s: update handler for %s failed", self.device,
                              command_name(item.command_id))
        for hook in self._frame_hooks:
            hook(item.command_id)

    def _mark_lost(self, reason: str, sock: socket.socket | None = None) -> None:
        with self._cond:
            if sock is not None and self._sock is not sock:
                return
            if self._closing or self._lost is not None:
                return
            self._lost = DeviceDisconnectedError(self.device, reason)
            self._cond.notify_all()
        log.warning("%s: %s", self.device, reason)
        self._fault("disconnected", reason)
        for hook in self._frame_hooks:
            hook(-1)

    def _raise_if_lost(self) -> None:
        if self._lost is not None:
            raise DeviceDisconnectedError(self.device, self._lost.message)

    def _fault(self, fault: str, detail: str) -> None:
        if self._on_fault is not None:
            try:
                self._on_fault(fault, detail)
            except Exception:
                log.exception("%s: fault handler failed", self.device)
