"""The WSG 32 behind the ParallelGripper interface: non-blocking goals, readings in the background.

Threads: the link's reader (decodes frames, files them by id, applies periodic updates), a
worker that owns the motion commands (coalesces the latest width goal, stops a running motion
before replacing it, collects final answers, sends high-rate goals through the gripper-side
script when it runs), and in ``update_mode: poll`` a poller. Callers never wait on the
gripper except in ``connect()``/``close()`` and the explicit setters; a failure on a
background thread is kept and raised by the next call.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from drivers.base import (
    DeviceDisconnectedError,
    DeviceError,
    DeviceTimeoutError,
    FaultReporter,
    GripperLimits,
    GripperState,
    ImplausibleReadingError,
    ParallelGripper,
    SafetyLimitError,
    StaleSensorError,
)
from drivers.wsg import protocol as p
from drivers.wsg.client import WsgClient
from drivers.wsg.config import WsgConfig
from drivers.wsg.errors import WsgProtocolError, WsgStatusError
from drivers.wsg.link import WsgLink
from drivers.wsg.protocol import CommandId, Frame, GraspState, Status, SystemFlag

log = logging.getLogger(__name__)

_IDLE_WAKE_S = 0.05  # worker re-checks motion deadlines at least this often


@dataclass(frozen=True)
class _Request:
    op: str  # "move" | "home" | "grasp" | "release"
    width_mm: float = 0.0
    speed_mm_s: float = 0.0


class WsgGripper(FaultReporter, ParallelGripper):
    """Weiss WSG 32 over TCP (binary protocol). Construct, then ``connect()``.

    Extra operations beyond ParallelGripper: :meth:`grasp`, :meth:`release` (non-blocking,
    like :meth:`move`), :meth:`fast_stop`, :meth:`acknowledge_fast_stop`,
    :meth:`set_force_limit`, :meth:`set_acceleration`, :meth:`system_flags`, :meth:`describe`.
    """

    name = "gripper"

    def __init__(self, config: WsgConfig, *, now: Callable[[], float],
                 name: str = "gripper") -> None:
        self.config = config
        self.name = name
        self._now = now
        self._link = WsgLink(config.host, config.port, device=name,
                             connect_timeout_s=config.connect_timeout_s,
                             io_timeout_s=config.io_timeout_s, on_fault=self.report_fault)
        self._link.add_frame_hook(self._on_frame)
        self.client = WsgClient(self._link, motion_timeout_s=config.motion_timeout_s)
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._closing = threading.Event()
        self._threads: list[threading.Thread] = []
        self._connected = False
        self._error: DeviceError | None = None
        self._request: _Request | None = None
        self._stop_generation = 0
        self._script_active = False
        self._subscribed: list[int] = []
        # readings (value, tree time of arrival)
        self._width = (0.0, -1.0)
        self._speed = 0.0
        self._force = 0.0
        self._grasp = GraspState.IDLE
        self._flags = SystemFlag(0)
        self.info: p.SystemInfo | None = None
        self.system_limits: p.SystemLimits | None = None
        self.last_motion_status: Status | int | None = None
        self.active_motion: int | None = None
        # worker-thread state
        self._active: tuple[int, float] | None = None  # (command id, monotonic start)
        self._goal: _Request | None = None  # the last goal sent
        self._stop_sent = False
        self._seen_generation = 0
        self._next_goal_s = 0.0


    # ------------------------------------------------------------------ lifecycle

    def connect(self) -> None:
        """Connects, reads info and limits, clears a FAST STOP (if configured), starts threads."""
        self.close()
        self._closing.clear()
        self._error = None
        self._request = None
        self._active = None
        self._goal = None
        self._stop_sent = False
        self._seen_generation = self._stop_generation
        self.active_motion = None
        try:
            self._link.open()
            self._setup()
        except Exception:
            self._link.close()
            raise
        self._connected = True
        self._spawn(self._work_loop, "wsg-worker")
        if self.config.update_mode == "poll":
            self._spawn(self._poll_loop, "wsg-poller")
        if self.config.home_on_connect:
            self.home()

    def _setup(self) -> None:
        client, cfg = self.client, self.config
        self.info = client.system_info()
        self.system_limits = _checked_limits(self.name, client.system_limits())
        flags = client.get_system_state()
        if flags & SystemFlag.FAST_STOP:
            if not cfg.acknowledge_fast_stop_on_connect:
                raise DeviceError(self.name, "the gripper is in FAST STOP; acknowledge it "
                                             "(real.gripper.acknowledge_fast_stop_on_connect)")
            log.warning("%s: FAST STOP active at connect; acknowledging", self.name)
            client.ack_fast_stop()
            flags = client.get_system_state()
        if cfg.acceleration_mm_s2 is not None:
            client.set_acceleration(cfg.acceleration_mm_s2)
        if cfg.force_limit_n is not None:
            client.set_force_limit(cfg.force_limit_n)
        stamp = self._now()
        self._flags = flags
        width, speed, force = client.get_width(), client.get_speed(), client.get_force()
        bad = self._bad_reading(width, speed, force)
        if bad is not None:
            raise bad
        self._width = (width, stamp)
        self._speed = speed
        self._force = force
        self._grasp = client.get_grasp_state()
        self._script_active = False
        if cfg.command_mode == "script":
            try:
                self._apply_script_reading(client.script_call(cfg.script_measure_id))
                self._script_active = True
                # Replies are applied by the reader, in arrival order with periodic updates.
                for command_id in (cfg.script_measure_id, cfg.script_position_id):
                    self._link.subscribe(command_id, self._on_script_reply)
            except WsgStatusError as exc:
                if exc.status != Status.E_CMD_UNKNOWN:
                    raise
                log.warning("%s: no gripper-side script answers 0x%02X; using move commands",
                            self.name, cfg.script_measure_id)
                self.report_fault("script_unavailable",
                                  "script mode configured but no script runs; using moves")
        if cfg.update_mode == "auto":
            self._subscribe_updates()

    def _subscribe_updates(self) -> None:
        period = self.config.update_period_ms
        handlers = {
            CommandId.GET_WIDTH: (period, self._on_width),
            CommandId.GET_SPEED: (period, self._on_speed),
            CommandId.GET_FORCE: (period, self._on_force),
            CommandId.GET_GRASP_STATE: (4 * period, self._on_grasp),
            CommandId.GET_SYSTEM_STATE: (4 * period, self._on_flags),
        }
        for command_id, (period_ms, handler) in handlers.items():
            self._link.subscribe(command_id, handler)
            self.client.start_updates(command_id, min(period_ms, 0xFFFF))
            self._subscribed.append(command_id)

    def close(self) -> None:
        """Stops the threads, ends periodic updates, announces the disconnect, closes."""
        self._closing.set()
        self._wake.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._threads.clear()
        if self._link.is_open:
            try:
                for command_id in self._subscribed:
                    self.client.stop_updates(command_id)
                    self._link.unsubscribe(command_id)
                self.client.announce_disconnect()
            except DeviceError as exc:
                log.warning("%s: disconnect announcement failed: %s", self.name, exc)
        self._subscribed.clear()
        self._link.close()
        self._connected = False

    def _spawn(self, target: Callable[[], None], name: str) -> None:
        thread = threading.Thread(target=target, name=name, daemon=True)
        thread.start()
        self._threads.append(thread)

    # ------------------------------------------------------------------ commands

    def move(self, width_mm: float, speed_mm_s: float) -> None:
        """Sets the width goal (coalesced: only the latest goal is sent); returns at once.

        Speed 0 means "hold": the fingers stop where they are (the WSG has no zero-speed move).
        """
        if speed_mm_s == 0:
            self._check_goal(width_mm, None)
            self._raise_pending()
            if self.is_moving():
                self.stop()
            return
        self._check_goal(width_mm, speed_mm_s)
        self._submit(_Request("move", width_mm, speed_mm_s))

    def home(self) -> None:
        """Starts a homing run; returns at once."""
        self._submit(_Request("home"))

    def grasp(self, width_mm: float, speed_mm_s: float) -> None:
        """Starts a grasp of a part of nominal width ``width_mm`` (force from the force limit)."""
        self._check_goal(width_mm, speed_mm_s)
        self._submit(_Request("grasp", width_mm, speed_mm_s))

    def release(self, width_mm: float, speed_mm_s: float) -> None:
        """Starts releasing a part, opening to ``width_mm``."""
        self._check_goal(width_mm, speed_mm_s)
        self._submit(_Request("release", width_mm, speed_mm_s))

    def stop(self) -> None:
        """Drops any queued goal and sends STOP at once (the worker collects the abort)."""
        with self._lock:
            self._request = None
            self._stop_generation += 1
        self._raise_if_lost()
        self._link.send(CommandId.STOP)
        self._wake.set()

    def fast_stop(self) -> None:
        """Issues a FAST STOP (motions are refused until :meth:`acknowledge_fast_stop`)."""
        with self._lock:
            self._request = None
            self._stop_generation += 1
        self._raise_if_lost()
        self._link.send(CommandId.FAST_STOP)
        self._wake.set()

    def acknowledge_fast_stop(self) -> None:
        """Clears a FAST STOP or fault state (blocking, one round trip)."""
        self.client.ack_fast_stop()

    def set_force_limit(self, force_n: float) -> None:
        """Sets the grasping force limit (blocking, one round trip)."""
        self.client.set_force_limit(force_n)

    def set_acceleration(self, accel_mm_s2: float) -> None:
        """Sets the finger acceleration (blocking, one round trip)."""
        self.client.set_acceleration(accel_mm_s2)

    def _check_goal(self, width_mm: float, speed_mm_s: float | None) -> None:
        # The gripper's own limits (0x53), on top of the safety layer's configured ones.
        limits = self.limits()
        if not limits.min_width_mm <= width_mm <= limits.max_width_mm:
            raise SafetyLimitError(self.name, f"{self.name}.device.width_mm", width_mm,
                                   f"[{limits.min_width_mm:g}, {limits.max_width_mm:g}]")
        if speed_mm_s is not None and not (
                limits.min_speed_mm_s <= speed_mm_s <= limits.max_speed_mm_s):
            raise SafetyLimitError(self.name, f"{self.name}.device.speed_mm_s", speed_mm_s,
                                   f"[{limits.min_speed_mm_s:g}, {limits.max_speed_mm_s:g}]")

    def _submit(self, request: _Request) -> None:
        self._raise_pending()
        with self._lock:
            self._request = request
        self._wake.set()

    # ------------------------------------------------------------------ readings

    def state(self) -> GripperState:
        """Latest readings; raises StaleSensorError if they stopped arriving."""
        self._raise_pending()
        with self._lock:
            width, stamp = self._width
            reading = GripperState(width_mm=width, speed_mm_s=self._speed, force_n=self._force,
                                   grasp_state=self._grasp, timestamp_s=stamp)
        age_s = self._now() - stamp
        if age_s > self.config.stale_after_s:
            raise StaleSensorError(self.name, f"newest width reading is {age_s:.3f} s old "
                                              f"(limit {self.config.stale_after_s} s)")
        return reading

    def system_flags(self) -> SystemFlag:
        """Latest system-state flags (FAST_STOP, REFERENCED, MOVING, ...)."""
        with self._lock:
            return self._flags

    def limits(self) -> GripperLimits:
        """The limits read from the gripper (0x53) at connect time."""
        lim = self.system_limits
        if lim is None:
            raise DeviceError(self.name, "limits are read from the gripper in connect()")
        return GripperLimits(min_width_mm=0.0, max_width_mm=lim.stroke_mm,
                             max_speed_mm_s=lim.max_speed_mm_s,
                             min_speed_mm_s=lim.min_speed_mm_s,
                             max_accel_mm_s2=lim.max_accel_mm_s2,
                             max_force_n=lim.nominal_force_n)

    def is_moving(self) -> bool:
        """True while a motion command runs or the gripper reports motion."""
        with self._lock:
            return (self.active_motion is not None or self._request is not None
                    or bool(self._flags & SystemFlag.MOVING) or abs(self._speed) > 1e-3)

    def describe(self) -> dict[str, Any]:
        """What check-hardware prints: identity, limits, mode, current state."""
        info, lim = self.info, self.system_limits
        return {
            "address": f"{self.config.host}:{self.config.port}",
            "device": info.device_name if info else None,
            "firmware": info.firmware_version if info else None,
            "serial": info.serial_number if info else None,
            "limits": vars(lim) if lim else None,
            "command_mode": "script" if self._script_active else "move",
            "update_mode": self.config.update_mode,
            "flags": p.flag_names(self.system_flags()),
        }

    def _bad_reading(self, width_mm: float | None = None, speed_mm_s: float | None = None,
                     force_n: float | None = None) -> ImplausibleReadingError | None:
        """Why a reading cannot be right (NaN, infinite, width outside the stroke), or None."""
        stroke = self.system_limits.stroke_mm if self.system_limits is not None else math.inf
        for what, value, lo, hi in (("width_mm", width_mm, -_WIDTH_SLACK_MM,
                                     stroke + _WIDTH_SLACK_MM),
                                    ("speed_mm_s", speed_mm_s, -math.inf, math.inf),
                                    ("force_n", force_n, -math.inf, math.inf)):
            if value is None:
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
                return ImplausibleReadingError(
                    self.name, f"the gripper reported {what} = {value!r}, outside "
                               f"[{lo:g}, {hi:g}]: not a reading")
        return None

    def _accept(self, **values: float) -> bool:
        """False (and the error kept for the next call) if a reading is implausible."""
        bad = self._bad_reading(**values)
        if bad is not None:
            self._keep_error(bad)
            return False
        return True

    def _apply_script_reading(self, reading: p.ScriptReading) -> None:
        if not self._accept(width_mm=reading.width_mm, speed_mm_s=reading.speed_mm_s,
                            force_n=reading.force_n):
            return
        with self._lock:
            self._width = (reading.width_mm, self._now())
            self._speed = reading.speed_mm_s
            self._force = reading.force_n

    def _on_script_reply(self, frame: Frame) -> None:
        if frame.payload[:2] == b"\x00\x00" and len(frame.values) == p.SCRIPT_REPLY_SIZE:
            self._apply_script_reading(p.parse_script_reply(frame.values))

    def _on_width(self, frame: Frame) -> None:
        if frame.payload[:2] == b"\x00\x00" and len(frame.values) >= 4:
            width = p.parse_f32(frame.values)
            if self._accept(width_mm=width):
                with self._lock:
                    self._width = (width, self._now())

    def _on_speed(self, frame: Frame) -> None:
        if frame.payload[:2] == b"\x00\x00" and len(frame.values) >= 4:
            speed = p.parse_f32(frame.values)
            if self._accept(speed_mm_s=speed):
                with self._lock:
                    self._speed = speed

    def _on_force(self, frame: Frame) -> None:
        if frame.payload[:2] == b"\x00\x00" and len(frame.values) >= 4:
            force = p.parse_f32(frame.values)
            if self._accept(force_n=force):
                with self._lock:
                    self._force = force

    def _on_grasp(self, frame: Frame) -> None:
        if frame.payload[:2] == b"\x00\x00" and frame.values:
            with self._lock:
                self._grasp = p.parse_grasp_state(frame.values)

    def _on_flags(self, frame: Frame) -> None:
        if frame.payload[:2] == b"\x00\x00" and len(frame.values) >= 4:
            flags = p.parse_system_state(frame.values)
            with self._lock:
                became_fast_stop = bool(flags & SystemFlag.FAST_STOP) and not (
                    self._flags & SystemFlag.FAST_STOP)
                self._flags = flags
            if became_fast_stop:
                self.report_fault("fast_stop", "the gripper entered FAST STOP")

    def _on_frame(self, command_id: int) -> None:
        if command_id in p.MOTION_COMMANDS or command_id < 0:
            self._wake.set()

    # ------------------------------------------------------------------ errors

    def _raise_if_lost(self) -> None:
        if not self._connected:
            raise DeviceDisconnectedError(self.name, "not connected (call connect())")
        if not self._link.is_open:
            raise DeviceDisconnectedError(self.name, "the link to the gripper is down")

    def _raise_pending(self) -> None:
        self._raise_if_lost()
        with self._lock:
            error, self._error = self._error, None
        if error is not None:
            raise error

    def _keep_error(self, error: DeviceError) -> None:
        log.warning("%s", error)
        with self._lock:
            self._error = error
        fault = ("timeout" if isinstance(error, DeviceTimeoutError)
                 else "protocol" if isinstance(error, WsgProtocolError)
                 else "status" if isinstance(error, WsgStatusError) else "device")
        self.report_fault(fault, error.message)

    # ------------------------------------------------------------------ worker

    def _work_loop(self) -> None:
        while not self._closing.is_set():
            self._wake.wait(timeout=self._next_wait_s())
            self._wake.clear()
            if self._closing.is_set() or not self._link.is_open:
                continue
            try:
                self._work_once()
            except DeviceError as exc:
                if isinstance(exc, DeviceDisconnectedError):
                    self._active = None
                    with self._lock:
                        self.active_motion = None
                self._keep_error(exc)

    def _next_wait_s(self) -> float:
        # With a motion running, its final answer wakes the worker (frame hook): no polling.
        if self._request is not None and self._active is None and self._link.is_open:
            return max(0.001, min(_IDLE_WAKE_S, self._next_goal_s - time.monotonic()))
        if self._script_active and self.config.update_mode == "poll":
            return 1.0 / self.config.goal_rate_hz
        return _IDLE_WAKE_S

    def _work_once(self) -> None:
        """One pass of the motion state machine (worker thread only)."""
        client = self.client
        if self._active is not None:
            command_id, started_s = self._active
            status = self._take_final(command_id)
            if status is not None:
                self._motion_ended(command_id, status)
            elif time.monotonic() - started_s > self.config.motion_timeout_s:
                self._active = None
                self._goal = None
                with self._lock:
                    self.active_motion = None
                raise DeviceTimeoutError(
                    self.name, f"{p.command_name(command_id)} got no final answer within "
                               f"{self.config.motion_timeout_s} s")
        with self._lock:
            request, generation = self._request, self._stop_generation
        if generation != self._seen_generation:
            # stop() sent STOP itself; the running motion's abort is collected above.
            self._seen_generation = generation
            self._goal = None
            self._stop_sent = True
        if request is None:
            if self._script_active and self._active is None and self.config.update_mode == "poll":
                client.script_call(self.config.script_measure_id)
            return
        goal = self._goal
        if (request.op == "move" and goal is not None and goal.op == "move"
                and abs(request.width_mm - goal.width_mm) <= self.config.goal_tolerance_mm
                and request.speed_mm_s == goal.speed_mm_s):
            self._clear_request(request)
            return
        if time.monotonic() < self._next_goal_s:
            return
        if request.op == "move" and self._script_active and self._active is None:
            self._clear_request(request)
            self._next_goal_s = time.monotonic() + 1.0 / self.config.goal_rate_hz
            self._goal = request
            client.script_call(self.config.script_position_id, request.width_mm,
                               request.speed_mm_s)
            return
        if self._active is not None:
            # A new goal replaces the running motion: stop it, send the goal after its abort.
            if not self._stop_sent:
                self._stop_sent = True
                client.stop()
            return
        command_id, payload = self._encode(request)
        with self._lock:
            # Taking the request and marking the motion active in one step keeps is_moving()
            # true throughout.
            if self._request is request:
                self._request = None
            self.active_motion = command_id
        self._next_goal_s = time.monotonic() + 1.0 / self.config.goal_rate_hz
        self._goal = request
        self._stop_sent = False
        try:
            running = client.start_motion(command_id, payload)
        except DeviceError:
            with self._lock:
                self.active_motion = None
            self._goal = None
            raise
        if not running:
            with self._lock:
                self.active_motion = None
            self.last_motion_status = Status.E_SUCCESS
            return
        self._active = (command_id, time.monotonic())
        with self._lock:
            stopped_meanwhile = self._stop_generation != generation
        if stopped_meanwhile:
            self._stop_sent = True
            client.stop()

    def _clear_request(self, request: _Request) -> None:
        with self._lock:
            if self._request is request:
                self._request = None

    def _encode(self, request: _Request) -> tuple[int, bytes]:
        if request.op == "home":
            return CommandId.HOMING, p.homing_payload()
        if request.op == "grasp":
            return CommandId.GRASP, p.grasp_payload(request.width_mm, request.speed_mm_s)
        if request.op == "release":
            return CommandId.RELEASE, p.release_payload(request.width_mm, request.speed_mm_s)
        return CommandId.MOVE, p.move_payload(request.width_mm, request.speed_mm_s,
                                              stop_on_block=self.config.stop_on_block)

    def _take_final(self, command_id: int) -> Status | int | None:
        try:
            return self.client.wait_motion(command_id, timeout_s=0.0)
        except DeviceTimeoutError:
            return None

    def _motion_ended(self, command_id: int, status: Status | int) -> None:
        self._active = None
        self._stop_sent = False
        with self._lock:
            self.active_motion = None
        self.last_motion_status = status
        if status != Status.E_SUCCESS:
            self._goal = None  # the goal was not reached: the same goal again must be sent
        if status in (Status.E_SUCCESS, Status.E_CMD_ABORTED):
            return
        if command_id == CommandId.GRASP and status == Status.E_CMD_FAILED:
            return  # no part found: the grasp state says so
        if status == Status.E_AXIS_BLOCKED:
            self.report_fault("blocked", f"{p.command_name(command_id)} ended blocked")
            return
        self._keep_error(WsgStatusError(self.name, command_id, status, "motion failed"))

    def _poll_loop(self) -> None:
        period_s = 1.0 / self.config.poll_hz
        client = self.client
        while not self._closing.wait(timeout=period_s):
            if not self._link.is_open:
                continue
            try:
                width = client.get_width()
                speed, force = client.get_speed(), client.get_force()
                grasp, flags = client.get_grasp_state(), client.get_system_state()
            except DeviceDisconnectedError:
                continue  # the worker reports the lost link
            except DeviceError as exc:
                self._keep_error(exc)
                continue
            if not self._accept(width_mm=width, speed_mm_s=speed, force_n=force):
                continue
            with self._lock:
                self._width = (width, self._now())
                self._speed, self._force, self._grasp, self._flags = speed, force, grasp, flags


_WIDTH_SLACK_MM = 1.0  # a width reading may pass the stroke's ends by this much (calibration)


def _checked_limits(device: str, lim: p.SystemLimits) -> p.SystemLimits:
    """The 0x53 limits if they are plausible; ImplausibleReadingError otherwise."""
    values = vars(lim)
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ImplausibleReadingError(device, f"the gripper's limits (0x53) report {name} = "
                                                  f"{value!r}: refused at connect")
    if not 0 < lim.stroke_mm <= 1000:
        raise ImplausibleReadingError(device, f"the gripper's limits (0x53) report a stroke of "
                                              f"{lim.stroke_mm!r} mm: refused at connect")
    for lo, hi in (("min_speed_mm_s", "max_speed_mm_s"), ("min_accel_mm_s2", "max_accel_mm_s2"),
                   ("min_force_n", "nominal_force_n")):
        if values[lo] > values[hi] or values[hi] <= 0:
            raise ImplausibleReadingError(device, f"the gripper's limits (0x53) report {lo} = "
                                                  f"{values[lo]!r} and {hi} = {values[hi]!r}: "
                                                  f"refused at connect")
    return lim
