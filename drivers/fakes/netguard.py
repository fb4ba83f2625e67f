"""Test helper: make any socket connection to a non-loopback address fail loudly.

``loopback_only(monkeypatch)`` patches ``socket.socket.connect``/``connect_ex`` (which
``socket.create_connection`` and pyserial's ``socket://`` use) so that a test which would
reach the cell's network (192.168.x) or anything else off-host raises instead of connecting.
"""

from __future__ import annotations

import socket
from typing import Any


class NonLoopbackConnectError(AssertionError):
    """A test tried to open a connection to an address outside 127.0.0.0/8."""


def is_loopback(address: Any) -> bool:
    """True for AF_UNIX paths and IPv4/IPv6 loopback addresses."""
    if isinstance(address, (str, bytes)):
        return True  # AF_UNIX
    host = str(address[0])
    return host.startswith("127.") or host in ("::1", "localhost")


def loopback_only(monkeypatch: Any) -> None:
    """Installs the guard for the duration of a test (pytest's ``monkeypatch``)."""
    real_connect = socket.socket.connect
    real_connect_ex = socket.socket.connect_ex

    def connect(self: socket.socket, address: Any) -> None:
        if not is_loopback(address):
            raise NonLoopbackConnectError(f"test tried to connect to {address!r}")
        real_connect(self, address)

    def connect_ex(self: socket.socket, address: Any) -> int:
        if not is_loopback(address):
            raise NonLoopbackConnectError(f"test tried to connect to {address!r}")
        return real_connect_ex(self, address)

    monkeypatch.setattr(socket.socket, "connect", connect)
    monkeypatch.setattr(socket.socket, "connect_ex", connect_ex)
