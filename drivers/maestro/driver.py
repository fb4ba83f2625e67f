"""Two fingers (L12-R linear actuator + RDS3235 servo each) behind the FingerActuators interface.

Targets are validated and converted to quarter-microsecond pulses on the caller's thread (so
an out-of-range value raises before anything is queued), then written by a worker thread,
which also polls the Maestro's error register. Neither part reports its position: the
Maestro's Get Position is the commanded pulse, not a measurement, so the extensions and
angles are estimates that move towards the target at the parts' rated speeds
(``measured=False``).
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from drivers.base import (
    DeviceDisconnectedError,
    DeviceError,
    DeviceTimeoutError,
    FaultReporter,
    FingerActuators,
    FingerReading,
    FingerState,
    ImplausibleReadingError,
    SafetyLimitError,
)
from drivers.maestro import protocol as mp
from drivers.maestro.calibration import us_to_quarter_us
from drivers.maestro.config import FingerChannels, MaestroConfig
from drivers.maestro.link import MaestroLink

log = logging.getLogger(__name__)

_DEFINED_ERROR_BITS = int(sum(bit.value for bit in mp.ErrorBit))
_PULSE_SLACK_QUS = 4  # the Maestro reports pulses in quarter-us; allow 1 us of rounding


@dataclass
class _Estimate:
    """Open-loop position estimate of one actuator moving at ``speed`` units/s to ``target``."""

    position: float
    target: float
    speed: float
    stamp_s: float
    settle_until_s: float = -math.inf

    def at(self, now_s: float) -> float:
        travel = self.speed * max(0.0, now_s - self.stamp_s)
        error = self.target - self.position
        return self.target if abs(error) <= travel else self.position + math.copysign(travel,
                                                                                       error)

    def retarget(self, target: float, now_s: float) -> None:
        self.position = self.at(now_s)
        self.stamp_s = now_s
        self.target = target


class MaestroFingers(FaultReporter, FingerActuators):
    """Finger actuators on a Pololu Maestro (compact protocol over USB serial)."""

    name = "fingers"

    def __init__(self, config: MaestroConfig, *, now: Callable[[], float],
                 name: str = "fingers", key: str = "real.fingers") -> None:
        self.config = config
        self.name = name
        self.key = key
        self._now = now
        self._link = MaestroLink(config.port, baudrate=config.baudrate,
                                 io_timeout_s=config.io_timeout_s, device=name)
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._closing = threading.Event()
        self._thread: threading.Thread | None = None
        self._pending: dict[int, int] = {}  # channel -> quarter-us, written by the worker
        self._error: DeviceError | None = None
        self._connected = False
        self.last_errors = mp.ErrorBit(0)
        self.positions_qus: dict[int, int] = {}
        start = now()
        self._estimates: dict[str, _Estimate] = {
            "left_mm": _Estimate(config.initial_mm, config.initial_mm,
                                 config.linear_speed_mm_s, start),
            "right_mm": _Estimate(config.initial_mm, config.initial_mm,
                                  config.linear_speed_mm_s, start),
            "left_deg": _Estimate(config.initial_deg, config.initial_deg,
                                  config.rotation_speed_deg_s, start),
            "right_deg": _Estimate(config.initial_deg, config.initial_deg,
                                   config.rotation_speed_deg_s, start),
        }


    # ------------------------------------------------------------------ lifecycle

    def connect(self) -> None:
        """Opens the port, clears the error register, sets ramps, sends the initial targets.

        Where the Maestro already drives a channel (a pulse from an earlier session) the
        estimate starts there; otherwise the part's position is unknown and the estimate
        counts as moving for the time a full stroke takes.
        """
        self.close()
        self._closing.clear()
        self._error = None
        self._link.open()
        try:
            errors = self._checked_errors(mp.decode_u16(self._link.query(mp.get_errors(), 2)))
            if errors:
                log.warning("%s: Maestro error bits at connect: %s (cleared)", self.name,
                        mp.error_names(errors))
            cfg = self.config
            setup = bytearray()
            for channel in self._channels().values():
                setup += mp.set_speed(channel, cfg.maestro_speed)
                setup += mp.set_acceleration(channel, cfg.maestro_acceleration)
            self._link.write(bytes(setup))
            now_s = self._now()
            targets = {"left_mm": cfg.initial_mm, "right_mm": cfg.initial_mm,
                       "left_deg": cfg.initial_deg, "right_deg": cfg.initial_deg}
            for axis, channel in self._channels().items():
                pulse_qus = self._checked_pulse(
                    channel, mp.decode_u16(self._link.query(mp.get_position(channel), 2)))
                self.positions_qus[channel] = pulse_qus
                estimate = self._estimates[axis]
                if pulse_qus:
                    estimate.position = self._from_us(axis, pulse_qus / 4.0)
                else:
                    full_s = (cfg.left.linear.stroke_mm / cfg.linear_speed_mm_s if
                              axis.endswith("_mm") else 2 * cfg.limit_deg
                              / cfg.rotation_speed_deg_s)
                    estimate.position = targets[axis]
                    estimate.settle_until_s = now_s + full_s
                estimate.stamp_s = now_s
                estimate.target = estimate.position
            self._link.write(self._target_bytes(self._retarget(targets, now_s)))
            # A stream that answered more than was asked does not parse as the Maestro's:
            # every later reply would be read out of step.
            self._checked_errors(mp.decode_u16(self._link.query(mp.get_errors(), 2)))
            extra = self._link.unread_bytes()
            if extra:
                raise ImplausibleReadingError(
                    self.name, f"{self.config.port} sent {extra} byte(s) nobody asked for: the "
                               "stream does not parse as a Maestro's (wrong device or baud "
                               "rate?); refused at connect")
        except Exception:
            self._link.close()
            raise
        self._connected = True
        self._thread = threading.Thread(target=self._work_loop, name="maestro-worker",
                                        daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stops the worker and closes the port (the parts hold their last pulse)."""
        self._closing.set()
        self._wake.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=2.0)
        self._link.close()
        self._connected = False

    # ------------------------------------------------------------------ commands

    def set_targets(self, *, left_mm: float | None = None, right_mm: float | None = None,
                    left_deg: float | None = None, right_deg: float | None = None) -> None:
        """Validates every value, then queues the pulses; nothing is sent if one is invalid."""
        self._raise_pending()
        requested = {"left_mm": left_mm, "right_mm": right_mm, "left_deg": left_deg,
                     "right_deg": right_deg}
        targets = {axis: value for axis, value in requested.items() if value is not None}
        pulses = self._retarget(targets, self._now())
        with self._lock:
            self._pending.update(pulses)
        self._wake.set()

    def go_home(self) -> None:
        """Sends every channel to its Maestro home setting (the estimates become unknown)."""
        self._raise_pending()
        self._link.write(mp.go_home())

    def _retarget(self, targets: Mapping[str, float], now_s: float) -> dict[int, int]:
        """Checks and converts every target first, then moves the estimates; channel -> qus."""
        pulses = {axis: us_to_quarter_us(self._to_us(axis, value))
                  for axis, value in targets.items()}
        channels = self._channels()
        with self._lock:
            for axis in pulses:
                self._estimates[axis].retarget(float(targets[axis]), now_s)
        return {channels[axis]: pulse_qus for axis, pulse_qus in pulses.items()}

    @staticmethod
    def _target_bytes(pulses: Mapping[int, int]) -> bytes:
        return b"".join(mp.set_target(channel, qus) for channel, qus in pulses.items())

    def _to_us(self, axis: str, value: float) -> float:
        side, unit = axis.split("_")
        finger: FingerChannels = getattr(self.config, side)
        if unit == "mm":
            cal = finger.linear_calibration
            limit, allowed = f"{self.key}.{side}.linear.stroke_mm", f"[0, {cal.stroke_mm:g}]"
        else:
            cal = self.config.servo(side)
            limit = f"{self.key}.limit_deg"
            allowed = f"[{-cal.limit_deg:g}, {cal.limit_deg:g}]"
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
                value):
            raise SafetyLimitError(self.name, limit, value, allowed)
        try:
            pulse_us = cal.to_us(float(value))
        except ValueError as exc:
            raise SafetyLimitError(self.name, limit, value, allowed) from exc
        lo, hi = self.config.channel_min_us, self.config.channel_max_us
        if not lo <= pulse_us <= hi:  # unreachable with a validated config; kept as a guard
            raise SafetyLimitError(self.name, f"{self.key}.channel_min_us/max_us", pulse_us,
                                   f"[{lo:g}, {hi:g}]")
        return pulse_us

    def _from_us(self, axis: str, pulse_us: float) -> float:
        side, unit = axis.split("_")
        finger: FingerChannels = getattr(self.config, side)
        return (finger.linear_calibration if unit == "mm" else self.config.servo(side)).from_us(pulse_us)

    def _channels(self) -> dict[str, int]:
        cfg = self.config
        return {"left_mm": cfg.left.linear_channel, "right_mm": cfg.right.linear_channel,
                "left_deg": cfg.left.rotation_channel, "right_deg": cfg.right.rotation_channel}

    # ------------------------------------------------------------------ readings

    def state(self) -> FingerState:
        """Estimated extensions and angles (``measured=False``) with their targets."""
        self._raise_pending()
        now_s = self._now()
        with self._lock:
            e = self._estimates
            left = FingerReading(e["left_mm"].at(now_s), e["left_deg"].at(now_s),
                                 e["left_mm"].target, e["left_deg"].target, measured=False)
            right = FingerReading(e["right_mm"].at(now_s), e["right_deg"].at(now_s),
                                  e["right_mm"].target, e["right_deg"].target, measured=False)
        return FingerState(left=left, right=right, timestamp_s=now_s)

    def is_moving(self) -> bool:
        """True until every estimate has reached its target (and the start-up settle ended)."""
        now_s = self._now()
        cfg = self.config
        with self._lock:
            for axis, estimate in self._estimates.items():
                tolerance = cfg.tolerance_mm if axis.endswith("_mm") else cfg.tolerance_deg
                if now_s < estimate.settle_until_s:
                    return True
                if abs(estimate.at(now_s) - estimate.target) > tolerance:
                    return True
            return bool(self._pending)

    def describe(self) -> dict[str, Any]:
        """What check-hardware prints: port, channel map, last error bits and pulses."""
        return {
            "port": self.config.port,
            "channels": self._channels(),
            "errors": mp.error_names(self.last_errors),
            "pulses_us": {ch: q / 4.0 for ch, q in self.positions_qus.items()},
            "measured": False,
        }

    # ------------------------------------------------------------------ worker

    def _raise_pending(self) -> None:
        if not self._connected:
            raise DeviceDisconnectedError(self.name, "not connected (call connect())")
        with self._lock:
            error, self._error = self._error, None
        if error is not None:
            if isinstance(error, DeviceDisconnectedError):
                self._error = error  # sticky until connect()
            raise error
        if not self._link.is_open:
            raise DeviceDisconnectedError(self.name, f"{self.config.port} is closed")

    def _checked_errors(self, bits: int) -> int:
        """The error register if only defined bits are set; ImplausibleReadingError if not."""
        undefined = bits & ~_DEFINED_ERROR_BITS
        if undefined:
            raise ImplausibleReadingError(
                self.name, f"the error register reads 0x{bits:04x}, with undefined bits "
                           f"0x{undefined:04x}: not a Maestro's answer")
        return bits

    def _checked_pulse(self, channel: int, pulse_qus: int) -> int:
        """A channel's pulse (quarter-us) if 0 (off) or inside the channel window."""
        lo = round(self.config.channel_min_us * 4) - _PULSE_SLACK_QUS
        hi = round(self.config.channel_max_us * 4) + _PULSE_SLACK_QUS
        if pulse_qus and not lo <= pulse_qus <= hi:
            raise ImplausibleReadingError(
                self.name, f"channel {channel} reports a pulse of {pulse_qus / 4:g} us, outside "
                           f"its window [{self.config.channel_min_us:g}, "
                           f"{self.config.channel_max_us:g}] us (channel_min_us/max_us)")
        return pulse_qus

    def _work_loop(self) -> None:
        period_s = 1.0 / self.config.poll_hz
        while not self._closing.is_set():
            self._wake.wait(timeout=period_s)
            self._wake.clear()
            if self._closing.is_set():
                return
            with self._lock:
                pending, self._pending = self._pending, {}
            try:
                if pending:
                    self._link.write(self._target_bytes(pending))
                errors = mp.ErrorBit(self._checked_errors(
                    mp.decode_u16(self._link.query(mp.get_errors(), 2))))
                self.last_errors = errors
                if errors:
                    # Any Maestro error sends the outputs to their home/off settings.
                    raise DeviceError(self.name, f"Maestro reported errors "
                                                 f"{mp.error_names(errors)}; its outputs went "
                                                 "to their home settings")
                for channel in self._channels().values():
                    self.positions_qus[channel] = self._checked_pulse(
                        channel, mp.decode_u16(self._link.query(mp.get_position(channel), 2)))
            except DeviceError as exc:
                log.warning("%s", exc)
                with self._lock:
                    self._error = exc
                    if pending and not isinstance(exc, DeviceDisconnectedError):
                        for channel, pulse_qus in pending.items():
                            self._pending.setdefault(channel, pulse_qus)
                self.report_fault("disconnected" if isinstance(exc, DeviceDisconnectedError)
                                  else "timeout" if isinstance(exc, DeviceTimeoutError)
                                  else "device", exc.message)
                if isinstance(exc, DeviceDisconnectedError):
                    return
