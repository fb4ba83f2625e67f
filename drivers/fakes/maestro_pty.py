"""A fake Pololu Maestro on a pseudo-terminal pair, speaking the compact protocol.

The driver opens ``fake.port`` (the pty's slave side) with pyserial exactly as it opens
``/dev/ttyACM0``; a thread on the master side parses commands and answers Get Position
(2 bytes LE, the ramped commanded pulse), Get Moving State and Get Errors (2 bytes LE,
cleared by reading). Targets are limited to the channel window as on the real board; a
malformed byte sets the serial-protocol error bit. Speed and acceleration limits ramp the
outputs in 10 ms ticks of ``step(dt_s)`` (explicit time; ``realtime=True`` runs a ticker).

Faults: ``set_silent()`` (no answers), ``inject_errors(bits)``, ``disconnect()`` (closes the
master side: the driver's next read or write fails like an unplugged USB device).
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import threading
import time
import tty
from types import TracebackType

from drivers.maestro import protocol as mp

_TICK_S = 0.010  # the Maestro updates its outputs every 10 ms


class FakeMaestro:
    """The fake board. Use as a context manager or call ``start()``/``stop()``."""

    def __init__(self, *, channels: int = 24, channel_min_us: float = 992.0,
                 channel_max_us: float = 2000.0, realtime: bool = False,
                 targets_us: dict[int, float] | None = None) -> None:
        self.channels = channels
        self.min_qus = round(channel_min_us * 4)
        self.max_qus = round(channel_max_us * 4)
        self.realtime = realtime
        self.targets = [0] * channels
        self.positions = [0.0] * channels
        self.velocities = [0.0] * channels  # qus per tick
        self.speeds = [0] * channels
        self.accelerations = [0] * channels
        # Pulses already driven at start (as left by an earlier session); default: all off.
        for channel, pulse_us in (targets_us or {}).items():
            self.targets[channel] = round(pulse_us * 4)
            self.positions[channel] = float(self.targets[channel])
        self.errors = mp.ErrorBit(0)
        self.received: list[mp.Decoded] = []
        self.raw = bytearray()
        self.home_requests = 0
        self._silent = False
        self.reply_suffix = b""  # appended to every reply: a stream that does not parse
        self._decoder = mp.CommandDecoder()
        self._cond = threading.Condition(threading.RLock())
        self._master: int | None = None
        self._slave: int | None = None
        self._running = False
        self._threads: list[threading.Thread] = []
        self._tick_debt_s = 0.0

    # ------------------------------------------------------------------ lifecycle

    @property
    def port(self) -> str:
        """Path of the pty the driver opens (like /dev/ttyACM0)."""
        if self._slave is None:
            raise RuntimeError("FakeMaestro is not started")
        return os.ttyname(self._slave)

    def start(self) -> FakeMaestro:
        """Opens the pty pair (raw mode) and starts answering."""
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)
        self._master, self._slave = master, slave
        self._running = True
        self._spawn(self._serve, "fake-maestro")
        if self.realtime:
            self._spawn(self._tick_loop, "fake-maestro-tick")
        return self

    def stop(self) -> None:
        """Stops answering and closes both sides."""
        self._running = False
        for thread in self._threads:
            thread.join(timeout=1.0)
        self._threads.clear()
        self.disconnect()
        if self._slave is not None:
            with contextlib.suppress(OSError):
                os.close(self._slave)
            self._slave = None

    def __enter__(self) -> FakeMaestro:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    def _spawn(self, target: object, name: str) -> None:
        thread = threading.Thread(target=target, name=name, daemon=True)  # type: ignore[arg-type]
        thread.start()
        self._threads.append(thread)

    # ------------------------------------------------------------------ faults / observation

    def set_silent(self, silent: bool = True) -> None:
        """While silent, commands are parsed but nothing is answered."""
        with self._cond:
            self._silent = silent

    def inject_errors(self, bits: int) -> None:
        """Sets bits of the error register (as a serial fault would)."""
        with self._cond:
            self.errors |= mp.ErrorBit(bits)

    def disconnect(self) -> None:
        """Closes the master side (the USB device vanished)."""
        with self._cond:
            master, self._master = self._master, None
        if master is not None:
            with contextlib.suppress(OSError):
                os.close(master)

    def wait_for(self, predicate: object, timeout_s: float = 2.0) -> bool:
        """Waits until ``predicate()`` holds (checked whenever a command arrives)."""
        with self._cond:
            return self._cond.wait_for(predicate, timeout=timeout_s)  # type: ignore[arg-type]

    def target_us(self, channel: int) -> float:
        """The channel's current target in microseconds."""
        with self._cond:
            return self.targets[channel] / 4.0

    def commands(self, command: int) -> list[mp.Decoded]:
        """Every received command with this command byte, in order."""
        with self._cond:
            return [d for d in self.received if d.command == command]

    # ------------------------------------------------------------------ model

    def step(self, dt_s: float) -> None:
        """Advances the output ramps by ``dt_s`` in 10 ms ticks."""
        with self._cond:
            self._tick_debt_s += dt_s
            while self._tick_debt_s >= _TICK_S - 1e-12:
                self._tick_debt_s -= _TICK_S
                for channel in range(self.channels):
                    self._ramp(channel)
            self._cond.notify_all()

    def _ramp(self, channel: int) -> None:
        target, position = self.targets[channel], self.positions[channel]
        if target == 0 or (self.speeds[channel] == 0 and self.accelerations[channel] == 0):
            self.positions[channel] = float(target)
            self.velocities[channel] = 0.0
            return
        distance = target - position
        if distance == 0:
            self.velocities[channel] = 0.0
            return
        speed = float(self.speeds[channel] or math.inf)
        accel = self.accelerations[channel] / 8.0  # (qus/tick) per tick
        velocity = abs(self.velocities[channel])
        if accel > 0:
            velocity = min(velocity + accel, speed, math.sqrt(2 * accel * abs(distance)) + accel)
        else:
            velocity = speed
        move = min(abs(distance), velocity)
        self.positions[channel] = position + math.copysign(move, distance)
        self.velocities[channel] = math.copysign(velocity, distance) if move < abs(
            distance) else 0.0

    def _moving(self) -> bool:
        return any(t != 0 and abs(p - t) > 0 for t, p in zip(self.targets, self.positions,
                                                              strict=True))

    # ------------------------------------------------------------------ serving

    def _tick_loop(self) -> None:
        last = time.monotonic()
        while self._running:
            time.sleep(_TICK_S)
            now = time.monotonic()
            self.step(now - last)
            last = now

    def _serve(self) -> None:
        while self._running:
            master = self._master
            if master is None:
                return
            try:
                readable, _, _ = select.select([master], [], [], 0.05)
                data = os.read(master, 1024) if readable else b""
            except OSError:
                return
            if not data:
                continue
            with self._cond:
                self.raw += data
                before = self._decoder.protocol_errors
                decoded = self._decoder.feed(data)
                if self._decoder.protocol_errors != before:
                    self.errors |= mp.ErrorBit.SERIAL_PROTOCOL
                for command in decoded:
                    self.received.append(command)
                    reply = self._execute(command)
                    if reply:
                        reply += self.reply_suffix
                    if reply and not self._silent and self._master is not None:
                        with contextlib.suppress(OSError):
                            os.write(self._master, reply)
                self._cond.notify_all()

    def _execute(self, command: mp.Decoded) -> bytes:
        code = command.command
        if code in (mp.Command.SET_TARGET, mp.Command.SET_SPEED, mp.Command.SET_ACCELERATION,
                    mp.Command.GET_POSITION):
            channel = command.channel
            if channel >= self.channels:
                self.errors |= mp.ErrorBit.SERIAL_PROTOCOL
                return b""
            if code == mp.Command.GET_POSITION:
                value = round(self.positions[channel])
                return bytes([value & 0xFF, (value >> 8) & 0xFF])
            if code == mp.Command.SET_TARGET:
                target = command.value
                if target:
                    target = min(max(target, self.min_qus), self.max_qus)
                self.targets[channel] = target
                self._ramp_if_unlimited(channel)
            elif code == mp.Command.SET_SPEED:
                self.speeds[channel] = command.value
            else:
                self.accelerations[channel] = command.value & 0xFF
            return b""
        if code == mp.Command.GET_MOVING_STATE:
            return bytes([1 if self._moving() else 0])
        if code == mp.Command.GET_ERRORS:
            value = int(self.errors)
            self.errors = mp.ErrorBit(0)
            return bytes([value & 0xFF, (value >> 8) & 0xFF])
        if code == mp.Command.GO_HOME:
            self.home_requests += 1
            self.targets = [0] * self.channels
            self.positions = [0.0] * self.channels
        return b""

    def _ramp_if_unlimited(self, channel: int) -> None:
        if self.speeds[channel] == 0 and self.accelerations[channel] == 0:
            self.positions[channel] = float(self.targets[channel])
