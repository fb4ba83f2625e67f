"""The UR driver never hangs in ur_rtde's constructor: the controller's first answers are asked
for with a timeout first (drivers.ur5e.preflight), against peers on loopback that answer
wrongly, late or never, and against the UR emulator, which answers like a controller."""

from __future__ import annotations

import socket
import struct
import subprocess
import sys
import textwrap
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from drivers.base import DeviceDisconnectedError, DeviceTimeoutError
from drivers.emulators.loopback import free_loopback_host
from drivers.ur5e.preflight import DASHBOARD_PORT, RTDE_PORT, SCRIPT_PORT, check_controller

ROOT = Path(__file__).resolve().parents[1]
PORTS = (RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT)
TIMEOUT_S = 2.0  # answering peers must answer within it on a loaded machine too

Handler = Callable[[socket.socket, threading.Event], None]


def silent(conn: socket.socket, stop: threading.Event) -> None:
    stop.wait()


def hang_up(conn: socket.socket, stop: threading.Event) -> None:
    conn.close()


def rtde(accepted: int = 1, version_reply: bytes | None = None) -> Handler:
    def handle(conn: socket.socket, stop: threading.Event) -> None:
        conn.recv(5)
        conn.sendall(b"\x00\x04V" + bytes([accepted]))
        conn.recv(3)
        conn.sendall(version_reply if version_reply is not None
                     else b"\x00\x13v" + struct.pack(">IIII", 5, 15, 0, 0))
        stop.wait()
    return handle


def greeting(text: bytes) -> Handler:
    def handle(conn: socket.socket, stop: threading.Event) -> None:
        conn.sendall(text)
        stop.wait()
    return handle


class Peers:
    """One listener per port on ``host``, each handling its connections with its handler."""

    def __init__(self, host: str, handlers: dict[int, Handler]) -> None:
        self.host, self.stop = host, threading.Event()
        self.socks: list[socket.socket] = []
        for port, handler in handlers.items():
            sock = socket.socket()
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((host, port))
            sock.listen()
            self.socks.append(sock)
            threading.Thread(target=self._serve, args=(sock, handler), daemon=True).start()

    def _serve(self, sock: socket.socket, handler: Handler) -> None:
        while not self.stop.is_set():
            try:
                conn, _ = sock.accept()
            except OSError:
                return
            threading.Thread(target=handler, args=(conn, self.stop), daemon=True).start()

    def close(self) -> None:
        self.stop.set()
        for sock in self.socks:
            sock.close()


@pytest.fixture
def host() -> str:
    return free_loopback_host(PORTS)


@pytest.fixture
def peers(host: str) -> Iterator[Callable[[dict[int, Handler]], Peers]]:
    made: list[Peers] = []
    yield lambda handlers: made.append(Peers(host, handlers)) or made[-1]
    for p in made:
        p.close()


OK = {RTDE_PORT: rtde(), DASHBOARD_PORT: greeting(b"Connected: Universal Robots Dashboard Server\n"),
      SCRIPT_PORT: silent}
CASES: dict[str, tuple[dict[int, Handler], type[Exception], str]] = {
    "nothing listening": ({}, DeviceDisconnectedError, f"{RTDE_PORT} (RTDE)"),
    "silent RTDE port": ({**OK, RTDE_PORT: silent}, DeviceTimeoutError, "no RTDE 'V' reply within 2 s"),
    "RTDE hangs up": ({**OK, RTDE_PORT: hang_up}, DeviceDisconnectedError, "closed the connection"),
    "protocol 2 refused": ({**OK, RTDE_PORT: rtde(accepted=0)}, DeviceDisconnectedError,
                           "refused protocol version 2"),
    "version of another type": ({**OK, RTDE_PORT: rtde(version_reply=b"\x00\x04M\x00")},
                                DeviceDisconnectedError, "not a UR controller"),
    "version too short": ({**OK, RTDE_PORT: rtde(version_reply=b"\x00\x05v\x00\x05")},
                          DeviceDisconnectedError, "a controller version of 2 bytes"),
    "no dashboard": ({RTDE_PORT: OK[RTDE_PORT], SCRIPT_PORT: silent}, DeviceDisconnectedError,
                     f"{DASHBOARD_PORT} (dashboard)"),
    "silent dashboard": ({**OK, DASHBOARD_PORT: silent}, DeviceTimeoutError,
                         f"{DASHBOARD_PORT}: no dashboard greeting"),
    "endless greeting": ({**OK, DASHBOARD_PORT: greeting(b"x" * 5000)}, DeviceDisconnectedError,
                         "a greeting longer than 1024 bytes"),
    "no script port": ({RTDE_PORT: OK[RTDE_PORT], DASHBOARD_PORT: OK[DASHBOARD_PORT]},
                       DeviceDisconnectedError, f"{SCRIPT_PORT} (script)"),
}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_a_controller_that_answers_wrongly_or_never_is_a_typed_error(peers, host: str, case: str) -> None:
    handlers, error, says = CASES[case]
    peers(handlers)
    with pytest.raises(error) as caught:
        check_controller(host, TIMEOUT_S)
    assert caught.value.device == "arm" and says in str(caught.value) and host in str(caught.value)


def test_a_controller_that_answers_passes_with_its_version(peers, host: str) -> None:
    peers(OK)
    assert check_controller(host, TIMEOUT_S) == (5, 15)


def test_the_emulator_answers_like_a_controller(host: str) -> None:
    from drivers.emulators.ur.remote import EmulatorProcess

    emulator = EmulatorProcess(host).start()
    try:
        major, _ = check_controller(host, 5.0)
        assert major == 5
        assert emulator.state()["ok"]  # our early hang-ups left it serving
    finally:
        emulator.close()


def test_connect_through_ur_rtde_to_a_silent_controller_ends_with_a_timeout(peers, host: str) -> None:
    """The whole driver with the real library, in a child process: without the check, ur_rtde's
    constructor would wait forever holding the GIL, and the child would outlive its 60 s."""
    peers({RTDE_PORT: silent})
    script = textwrap.dedent(f"""
        import time
        from drivers.base import DeviceTimeoutError
        from drivers.ur5e.config import UR5eConfig
        from drivers.ur5e.driver import UR5eArm
        arm = UR5eArm(UR5eConfig.parse({{"host": {host!r}, "rtde": "ur_rtde",
                                         "connect_timeout_s": {TIMEOUT_S}}}), now=time.monotonic)
        try:
            arm.connect()
        except DeviceTimeoutError as exc:
            print("timeout:", exc)
    """)
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("timeout:") and f"{host}:{RTDE_PORT}" in done.stdout
