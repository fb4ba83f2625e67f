"""Serial transport to a Maestro: pyserial with a deadline on every read and write."""

from __future__ import annotations

import contextlib
import logging
import threading

import serial

from drivers.base import DeviceDisconnectedError, DeviceTimeoutError

log = logging.getLogger(__name__)


class MaestroLink:
    """The Maestro's Command Port. ``port`` is a device path or any pyserial URL."""

    def __init__(self, port: str, *, baudrate: int = 115200, io_timeout_s: float = 0.2,
                 device: str = "fingers") -> None:
        self.port = port
        self.baudrate = baudrate
        self.io_timeout_s = io_timeout_s
        self.device = device
        self._serial: serial.SerialBase | None = None
        self._lock = threading.Lock()

    @property
    def is_open(self) -> bool:
        """True while the port is open."""
        return self._serial is not None

    def open(self) -> None:
        """Opens the port; DeviceDisconnectedError if it does not exist or is busy."""
        self.close()
        try:
            self._serial = serial.serial_for_url(
                self.port, baudrate=self.baudrate, timeout=self.io_timeout_s,
                write_timeout=self.io_timeout_s, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DeviceDisconnectedError(self.device,
                                          f"cannot open {self.port}: {exc}") from exc

    def close(self) -> None:
        """Closes the port; safe to call twice."""
        with self._lock:
            port, self._serial = self._serial, None
        if port is not None:
            try:
                port.close()
            except (serial.SerialException, OSError) as exc:
                log.debug("closing %s: %s", self.port, exc)

    def write(self, data: bytes) -> None:
        """Writes ``data`` within the deadline."""
        with self._lock:
            self._write_locked(data)

    def query(self, request: bytes, reply_size: int) -> bytes:
        """Writes ``request`` and reads exactly ``reply_size`` bytes within the deadline."""
        with self._lock:
            port = self._port()
            self._write_locked(request)
            try:
                reply = port.read(reply_size)
            except (serial.SerialException, OSError) as exc:
                raise self._lost(f"read failed: {exc}") from exc
            if len(reply) != reply_size:
                # A late answer would be read as the reply to the next query: drop it.
                with contextlib.suppress(serial.SerialException, OSError):
                    port.reset_input_buffer()
                raise DeviceTimeoutError(
                    self.device, f"Maestro answered {len(reply)} of {reply_size} bytes to "
                                 f"{request.hex(' ')} within {self.io_timeout_s} s")
            return reply

    def unread_bytes(self) -> int:
        """How many received bytes wait unread (0 when every reply was asked for)."""
        with self._lock:
            port = self._port()
            try:
                return int(port.in_waiting)
            except (serial.SerialException, OSError) as exc:
                raise self._lost(f"read failed: {exc}") from exc

    def _port(self) -> serial.SerialBase:
        if self._serial is None:
            raise DeviceDisconnectedError(self.device, f"{self.port} is not open")
        return self._serial

    def _write_locked(self, data: bytes) -> None:
        port = self._port()
        try:
            # No flush(): tcdrain has no deadline; write_timeout bounds the write itself.
            written = port.write(data)
        except serial.SerialTimeoutException as exc:
            raise DeviceTimeoutError(self.device, f"writing to {self.port} took longer than "
                                                  f"{self.io_timeout_s} s") from exc
        except (serial.SerialException, OSError) as exc:
            raise self._lost(f"write failed: {exc}") from exc
        if written is not None and written != len(data):
            raise DeviceTimeoutError(self.device, f"wrote {written} of {len(data)} bytes to "
                                                  f"{self.port}")

    def _lost(self, reason: str) -> DeviceDisconnectedError:
        port, self._serial = self._serial, None
        if port is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                port.close()
        return DeviceDisconnectedError(self.device, f"{self.port}: {reason}")
