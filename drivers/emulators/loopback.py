"""Loopback addresses for emulators: refuse anything else, and find a free one per test worker.

Emulators bind fixed ports (ur_rtde takes only a host name, its ports are fixed), so parallel
tests get one 127.0.0.N address each. :func:`free_loopback_host` picks N in 2..254 whose ports
are all free right now, starting from an offset per pytest-xdist worker (``PYTEST_XDIST_WORKER``
= ``gw0``, ``gw1``, ...) and moving on at every call so a just-closed emulator's address is not
reused at once.
"""

from __future__ import annotations

import contextlib
import ipaddress
import itertools
import os
import socket
import threading
from collections.abc import Sequence

FIRST_HOST = 2
LAST_HOST = 254
WORKER_STRIDE = 37  # addresses between the start points of consecutive xdist workers

_lock = threading.Lock()
_calls = itertools.count()


def require_loopback(host: str) -> str:
    """Returns ``host`` if it is an IPv4 address in 127.0.0.0/8; raises ValueError otherwise."""
    try:
        address = ipaddress.IPv4Address(host)
    except (ipaddress.AddressValueError, ValueError) as exc:
        raise ValueError(f"emulators listen on loopback only (127.0.0.0/8); {host!r} is not an "
                         "IPv4 address") from exc
    if not address.is_loopback:
        raise ValueError(f"emulators listen on loopback only (127.0.0.0/8), got {host!r}")
    return str(address)


def ports_free(host: str, ports: Sequence[int]) -> bool:
    """True when every port can be bound (with SO_REUSEADDR, as the emulator binds) on host."""
    with contextlib.ExitStack() as stack:
        for port in ports:
            sock = stack.enter_context(socket.socket(socket.AF_INET, socket.SOCK_STREAM))
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                sock.bind((host, port))
            except OSError:
                return False
    return True


def _worker_index(worker: str | None) -> int:
    if not worker:
        return 0
    digits = "".join(ch for ch in worker if ch.isdigit())
    return int(digits) if digits else 0


def free_loopback_host(ports: Sequence[int], worker: str | None = None) -> str:
    """A 127.0.0.N (N in 2..254) whose ``ports`` are all free; raises OSError if none is."""
    worker = os.environ.get("PYTEST_XDIST_WORKER") if worker is None else worker
    span = LAST_HOST - FIRST_HOST + 1
    with _lock:
        start = _worker_index(worker) * WORKER_STRIDE + next(_calls)
    for i in range(span):
        host = f"127.0.0.{FIRST_HOST + (start + i) % span}"
        if ports_free(host, ports):
            return host
    raise OSError(f"no loopback address in 127.0.0.{FIRST_HOST}..{LAST_HOST} has ports "
                  f"{list(ports)} free")
