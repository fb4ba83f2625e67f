"""The monitor's two ends and what passes between them: the address the server listens on, and
messages on a pipe (a pickle, protocol 5, with its big arrays out of band).

Shared by the run's process (:mod:`.process`) and the server (:mod:`.server`), neither of
which imports the other for it.
"""

from __future__ import annotations

import errno
import ipaddress
import pickle
import re
import socket
import sys
from typing import Any

from .adapter import TickSnapshot
from .guard import shown

_HOST_CHARS = re.compile(r"[A-Za-z0-9._:%-]+")


# -- the address ----------------------------------------------------------------------------------
class BindError(OSError):
    """The monitor cannot listen; ``option`` is the command-line option to blame."""

    def __init__(self, option: str, message: str) -> None:
        super().__init__(message)
        self.option = option


def plain_host(host: str) -> str:
    """``host`` without the brackets an IPv6 address may come in (``[::1]``)."""
    return host[1:-1] if host.startswith("[") and host.endswith("]") else host


def _check_host(host: str) -> None:
    if not host:
        raise BindError("--monitor-host", "an empty address (leave the option out for 127.0.0.1)")
    if not _HOST_CHARS.fullmatch(host):
        raise BindError("--monitor-host", f"'{shown(host)}' is not an address or a host name")
    # what looks like an address is never looked up as a name
    kind, parse = ("IPv6", ipaddress.IPv6Address) if ":" in host else ("IPv4", ipaddress.IPv4Address)
    if kind == "IPv6" or re.fullmatch(r"[0-9.]+", host):
        try:
            parse(host)
        except ValueError:
            if re.fullmatch(r"[^:]+:\d+", host):
                why = "is not an address: the port goes to --monitor"
            else:
                why = f"is not an {kind} address"
            raise BindError("--monitor-host", f"'{shown(host)}' {why}") from None


def bind_socket(host: str, port: int) -> socket.socket:
    """A TCP socket bound to ``host:port`` (port 0: any free port); :class:`BindError` says why
    not, naming the option to blame (``--monitor`` for the port, ``--monitor-host`` for the
    address)."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise BindError("--monitor", f"port {shown(port)} is out of range (1-65535, or 0 for any free port)")
    _check_host(host)
    where = f"{shown(host)}:{port}" if port else shown(host)
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise BindError("--monitor-host", f"cannot resolve '{shown(host)}': {exc.strerror or exc}") from None
    except (UnicodeError, ValueError) as exc:  # a label longer than 63 characters
        raise BindError("--monitor-host", f"'{shown(host)}' is not a host name ({exc})") from None
    family, kind, proto, _, address = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        if sys.platform != "win32":  # on Windows the option would let a second server share the port
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
    except OSError as exc:
        sock.close()
        why = exc.strerror or str(exc)
        if exc.errno in (errno.EADDRNOTAVAIL, errno.EAFNOSUPPORT):
            raise BindError(
                "--monitor-host", f"cannot listen on {where}: not an address of this machine ({why})"
            ) from None
        raise BindError("--monitor", f"cannot listen on {where}: {why}") from None
    return sock


def check_address(host: str, port: int) -> None:
    """BindError unless ``host:port`` can be listened on now (the run's process checks before it
    starts the server, which binds again: a port taken in between is reported by the server)."""
    bind_socket(host, port).close()


# -- the wire -----------------------------------------------------------------------------------
def encode(message: Any) -> list[Any]:
    """``message`` as the parts :func:`send_parts` writes: a pickle (protocol 5) with the count
    of its out-of-band buffers in front, then each buffer (a view, not a copy)."""
    buffers: list[pickle.PickleBuffer] = []
    body = pickle.dumps(message, protocol=5, buffer_callback=buffers.append)
    return [len(buffers).to_bytes(4, "little") + body, *(b.raw() for b in buffers)]


def send_parts(conn: Any, parts: list[Any]) -> None:
    for part in parts:
        conn.send_bytes(part)


def receive(conn: Any) -> Any:
    """The next message from ``conn`` (EOFError when the other end closed)."""
    head = conn.recv_bytes()
    n = int.from_bytes(head[:4], "little")
    buffers = [conn.recv_bytes() for _ in range(n)]
    return pickle.loads(memoryview(head)[4:], buffers=buffers)


def wire_snapshot(snap: TickSnapshot) -> tuple[Any, ...]:
    """A snapshot without its blackboard and frame (a batch carries those once)."""
    s = snap
    return (s.tick, s.t, s.compute_s, s.overruns, s.statuses, s.feedback, s.events, s.robot)


def unwire_snapshot(w: tuple[Any, ...], blackboard: dict[str, Any] | None = None) -> TickSnapshot:
    tick, t, compute_s, overruns, statuses, feedback, events, robot = w
    return TickSnapshot(tick, t, compute_s, overruns, statuses, feedback, blackboard, events, robot)  # type: ignore[arg-type]
