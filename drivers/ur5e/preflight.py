"""Ask the UR controller the first questions ur_rtde asks, with a timeout on each one.

ur_rtde's constructors read without a timeout and hold Python's GIL while they wait. A
controller that accepts the connection and never answers therefore hangs the whole process:
no thread or timer of ours runs again. Examples are a controller still booting, another
program's listener on the port, or a firewall that lets the handshake through. Before the
driver hands the host to ur_rtde, :func:`check_controller` opens the three ports ur_rtde
opens, in its order:

1. RTDE 30004: the protocol-2 request ``V`` and the controller-version request ``v``, each
   answered;
2. dashboard 29999: the greeting line;
3. script 30003: the connection accepted.

Every socket operation has ``timeout_s``, and each port is closed again before ur_rtde
connects. A controller that stops answering between this check and ur_rtde's connection,
within a fraction of a second, is not covered: only a child process could cover it.
"""

from __future__ import annotations

import socket
import struct

from drivers.base import DeviceDisconnectedError, DeviceTimeoutError

RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT = 30004, 29999, 30003
_PROTOCOL_2 = b"\x00\x05V\x00\x02"  # size 5, 'V', protocol version 2
_CONTROLLER_VERSION = b"\x00\x03v"  # size 3, 'v'
MAX_GREETING_BYTES = 1024


def check_controller(host: str, timeout_s: float, device: str = "arm") -> tuple[int, int]:
    """Raises DeviceTimeoutError (a port that does not answer within ``timeout_s``) or
    DeviceDisconnectedError (refused, closed, or not a UR controller's answer) naming the port;
    returns the controller's (major, minor) version."""
    with _connect(host, RTDE_PORT, "RTDE", timeout_s, device) as rtde:
        accepted = _ask(rtde, _PROTOCOL_2, host, timeout_s, device)
        if accepted[:1] != b"\x01":
            raise DeviceDisconnectedError(device, f"{host}:{RTDE_PORT} (RTDE) refused protocol version 2")
        version = _ask(rtde, _CONTROLLER_VERSION, host, timeout_s, device)
        if len(version) < 8:
            raise _not_ur(device, host, RTDE_PORT, f"a controller version of {len(version)} bytes")
        major, minor = struct.unpack(">II", version[:8])
    with _connect(host, DASHBOARD_PORT, "dashboard", timeout_s, device) as dashboard:
        greeting = b""
        while b"\n" not in greeting:
            chunk = _recv(dashboard, host, DASHBOARD_PORT, "dashboard greeting", timeout_s, device)
            greeting += chunk
            if len(greeting) > MAX_GREETING_BYTES:
                too_long = f"a greeting longer than {MAX_GREETING_BYTES} bytes"
                raise _not_ur(device, host, DASHBOARD_PORT, too_long)
    with _connect(host, SCRIPT_PORT, "script", timeout_s, device):
        pass
    return major, minor


def _connect(host: str, port: int, what: str, timeout_s: float, device: str) -> socket.socket:
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except TimeoutError:
        raise DeviceTimeoutError(device, f"{host}:{port} ({what}) did not accept a connection within "
                                         f"{timeout_s:g} s") from None
    except OSError as exc:
        raise DeviceDisconnectedError(device, f"{host}:{port} ({what}): {exc.strerror or exc} (is the "
                                              "controller on, and this its address?)") from None
    sock.settimeout(timeout_s)
    return sock


def _ask(sock: socket.socket, request: bytes, host: str, timeout_s: float, device: str) -> bytes:
    """Sends an RTDE package; the payload of the reply, which must be of the request's type."""
    kind = request[2:3]
    what = f"RTDE '{kind.decode()}' reply"
    try:
        sock.sendall(request)
    except OSError as exc:
        raise DeviceDisconnectedError(device, f"{host}:{RTDE_PORT} (RTDE): {exc}") from None
    head = _exactly(sock, 3, host, what, timeout_s, device)
    size, got = struct.unpack(">H", head[:2])[0], head[2:3]
    if got != kind or not 3 <= size <= 4096:
        raise _not_ur(device, host, RTDE_PORT, f"a package of type {got!r} and size {size}")
    return _exactly(sock, size - 3, host, what, timeout_s, device)


def _exactly(sock: socket.socket, n: int, host: str, what: str, timeout_s: float, device: str) -> bytes:
    data = b""
    while len(data) < n:
        data += _recv(sock, host, RTDE_PORT, what, timeout_s, device, n - len(data))
    return data


def _recv(sock: socket.socket, host: str, port: int, what: str, timeout_s: float, device: str,
          n: int = 4096) -> bytes:
    try:
        chunk = sock.recv(n)
    except TimeoutError:
        raise DeviceTimeoutError(device, f"{host}:{port}: no {what} within {timeout_s:g} s (a controller "
                                         "still starting, or not a UR controller)") from None
    except OSError as exc:
        raise DeviceDisconnectedError(device, f"{host}:{port} closed the connection before its {what} "
                                              f"({exc.strerror or exc})") from None
    if not chunk:
        raise DeviceDisconnectedError(device, f"{host}:{port} closed the connection before its {what}")
    return chunk


def _not_ur(device: str, host: str, port: int, got: str) -> DeviceDisconnectedError:
    return DeviceDisconnectedError(device, f"{host}:{port} answered with {got}: not a UR controller")
