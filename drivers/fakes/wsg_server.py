"""A fake WSG 32 on 127.0.0.1 that speaks the binary protocol, for tests and dry runs.

It accepts one TCP client at a time and answers like the gripper: frames with the Weiss
CRC, a u16 status before the values, E_CMD_PENDING then a final answer for motions
(0x20/0x21/0x25/0x26) driven by a kinematic width model, STOP aborting the running motion,
FAST STOP refusing motions until acknowledged with ``"ack"``, periodic updates of 0x40-0x45,
the announced disconnect (an unannounced one enters FAST STOP), and optionally the script
commands of the nalt ``cmd_measure.lua`` (0xB0 measure, 0xB1 position goal; 23-byte reply).

Faults on demand: corrupt CRC, replies split into single bytes, garbage before a reply, an
error status for a given command, silence, and dropping the connection.

The model runs on explicit time: ``step(dt_s)`` advances it. With ``realtime=True`` a
ticker thread calls ``step`` from the wall clock (for interactive dry runs); tests pass
``realtime=False`` and step it themselves, so nothing depends on scheduling.
"""

from __future__ import annotations

import contextlib
import logging
import math
import select
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from types import TracebackType

from drivers.wsg import protocol as p
from drivers.wsg.protocol import CommandId, Frame, GraspState, Status, SystemFlag

log = logging.getLogger(__name__)

WSG32_LIMITS = p.SystemLimits(
    stroke_mm=68.0, min_speed_mm_s=5.0, max_speed_mm_s=420.0, min_accel_mm_s2=100.0,
    max_accel_mm_s2=5000.0, min_force_n=5.0, nominal_force_n=45.0, overdrive_force_n=80.0)
WSG32_INFO = p.SystemInfo(device_type=3, hardware_revision=1, firmware_version_raw=0x4012,
                          serial_number=32001)


def require_loopback(host: str) -> None:
    """Refuses any address outside 127.0.0.0/8: fakes never listen on the cell's network."""
    if not host.startswith("127."):
        raise ValueError(f"fake peers listen on loopback only (127.x.x.x), got {host!r}")


@dataclass
class _Motion:
    command_id: int
    target_mm: float
    speed_mm_s: float
    stop_on_block: bool = True
    answered_pending: bool = True


@dataclass
class _Faults:
    corrupt_replies: int = 0
    split_replies: int = 0
    garbage: bytes = b""
    error_status: dict[int, int] = field(default_factory=dict)
    disconnect_on: set[int] = field(default_factory=set)
    silent: bool = False


class FakeWsgServer:
    """The fake gripper. Use as a context manager or call ``start()``/``stop()``.

    Args:
        host: loopback address to listen on; ``port=0`` picks a free port (see ``address``).
        limits, info: what 0x53 and 0x50 report.
        width_mm: initial opening.
        part_width_mm: width of a part between the fingers (None = nothing to grasp).
        referenced: whether the fingers are homed at start (motions need it).
        script_running: whether the measure/position script commands are registered.
        realtime: run a ticker thread that steps the model from the wall clock.
    """

    def __init__(self, *, host: str = "127.0.0.1", port: int = 0,
                 limits: p.SystemLimits = WSG32_LIMITS, info: p.SystemInfo = WSG32_INFO,
                 width_mm: float = 40.0, part_width_mm: float | None = None,
                 referenced: bool = True, script_running: bool = False,
                 script_ids: tuple[int, int] = (p.DEFAULT_SCRIPT_MEASURE_ID,
                                                p.DEFAULT_SCRIPT_POSITION_ID),
                 fast_stop_on_disconnect: bool = True, realtime: bool = False,
                 tick_s: float = 0.005, grasp_tolerance_mm: float = 5.0) -> None:
        require_loopback(host)
        self.host = host
        self._requested_port = port
        self.limits = limits
        self.info = info
        self.part_width_mm = part_width_mm
        self.script_running = script_running
        self.script_measure_id, self.script_position_id = script_ids
        self.fast_stop_on_disconnect = fast_stop_on_disconnect
        self.grasp_tolerance_mm = grasp_tolerance_mm
        self.realtime = realtime
        self.tick_s = tick_s
        # model
        self.width_mm = width_mm
        self.speed_mm_s = 0.0
        self.force_n = 0.0
        self.grasp_state = GraspState.IDLE
        self.referenced = referenced
        self.fast_stop = False
        self.accel_mm_s2 = 1000.0
        self.force_limit_n = limits.nominal_force_n
        self.time_s = 0.0
        self.soft_limits_mm: tuple[float, float] | None = None
        self.overdrive = False
        self.device_tag = "WSG32-FAKE"
        self.grasp_stats = p.GraspStatistics(0, 0, 0)
        self._motion: _Motion | None = None
        self._updates: dict[int, tuple[float, float]] = {}  # id -> (period_s, next_due_s)
        # bookkeeping
        self.faults = _Faults()
        self.received: list[Frame] = []
        self.connections = 0
        self.announced_disconnects = 0
        self.unannounced_disconnects = 0
        self._cond = threading.Condition(threading.RLock())
        self._listener: socket.socket | None = None
        self._client: socket.socket | None = None
        self._announced_clients: set[socket.socket] = set()
        self._running = False
        self._threads: list[threading.Thread] = []

    # ------------------------------------------------------------------ lifecycle

    @property
    def address(self) -> tuple[str, int]:
        """``(host, port)`` the server listens on (after ``start()``)."""
        if self._listener is None:
            raise RuntimeError("FakeWsgServer is not started")
        return self._listener.getsockname()[:2]

    @property
    def port(self) -> int:
        """The listening port."""
        return self.address[1]

    def start(self) -> FakeWsgServer:
        """Starts listening and serving on background threads."""
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind((self.host, self._requested_port))
        listener.listen(2)
        self._listener = listener
        self._running = True
        self._spawn(self._accept_loop, "fake-wsg-accept")
        if self.realtime:
            self._spawn(self._tick_loop, "fake-wsg-tick")
        return self

    def stop(self) -> None:
        """Stops serving and closes every socket."""
        self._running = False
        self.drop_connection()
        if self._listener is not None:
            self._listener.close()
        for thread in self._threads:
            thread.join(timeout=1.0)
        self._threads.clear()
        with self._cond:
            client, self._client = self._client, None
        if client is not None:
            client.close()

    def __enter__(self) -> FakeWsgServer:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    def _spawn(self, target: Callable[[], None], name: str) -> None:
        thread = threading.Thread(target=target, name=name, daemon=True)
        thread.start()
        self._threads.append(thread)

    # ------------------------------------------------------------------ fault injection

    def corrupt_next_replies(self, count: int = 1) -> None:
        """The next ``count`` frames sent go out with a wrong CRC."""
        with self._cond:
            self.faults.corrupt_replies += count

    def split_next_replies(self, count: int = 1) -> None:
        """The next ``count`` frames sent go out one byte per TCP write."""
        with self._cond:
            self.faults.split_replies += count

    def garbage_before_next_reply(self, data: bytes = b"\x00\x13\xaa\x37\xaa\xaa") -> None:
        """Sends ``data`` in front of the next frame."""
        with self._cond:
            self.faults.garbage += data

    def fail_next(self, command_id: int, status: int) -> None:
        """Answers the next ``command_id`` with ``status`` instead of executing it."""
        with self._cond:
            self.faults.error_status[command_id] = status

    def set_silent(self, silent: bool = True) -> None:
        """While silent the server reads but answers nothing (a hung gripper)."""
        with self._cond:
            self.faults.silent = silent

    def disconnect_on_next(self, command_id: int) -> None:
        """Drops the connection (no answer) when ``command_id`` next arrives."""
        with self._cond:
            self.faults.disconnect_on.add(command_id)

    def drop_connection(self) -> None:
        """Closes the client's socket abruptly (a cable pulled at the gripper side)."""
        with self._cond:
            client = self._client
        if client is not None:
            with contextlib.suppress(OSError):
                client.shutdown(socket.SHUT_RDWR)

    # ------------------------------------------------------------------ observation

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float = 2.0) -> bool:
        """Waits (on the server's condition) until ``predicate()`` holds; False on timeout."""
        with self._cond:
            return self._cond.wait_for(predicate, timeout=timeout_s)

    def count(self, command_id: int) -> int:
        """How many frames with ``command_id`` were received so far."""
        with self._cond:
            return sum(1 for f in self.received if f.command_id == command_id)

    def wait_for_command(self, command_id: int, count: int = 1, timeout_s: float = 2.0) -> bool:
        """Waits until ``count`` frames with ``command_id`` have been received."""
        return self.wait_for(lambda: self.count(command_id) >= count, timeout_s)

    @property
    def moving(self) -> bool:
        """True while a motion runs."""
        with self._cond:
            return self._motion is not None

    def system_flags(self) -> SystemFlag:
        """The 0x40 flags of the current model state."""
        with self._cond:
            flags = SystemFlag(0)
            if self.referenced:
                flags |= SystemFlag.REFERENCED
            if self._motion is not None:
                flags |= SystemFlag.MOVING
            else:
                flags |= SystemFlag.AXIS_STOPPED
            if self.fast_stop:
                flags |= SystemFlag.FAST_STOP
            if self.script_running:
                flags |= SystemFlag.SCRIPT_RUNNING
            return flags

    # ------------------------------------------------------------------ model

    def step(self, dt_s: float) -> None:
        """Advances the width model by ``dt_s`` and sends due finals and periodic updates."""
        with self._cond:
            self.time_s += dt_s
            self._advance_motion(dt_s)
            for command_id, (period_s, due_s) in list(self._updates.items()):
                if self.time_s + 1e-9 >= due_s:
                    self._updates[command_id] = (period_s, max(due_s + period_s, self.time_s))
                    self._reply(command_id, Status.E_SUCCESS, self._getter_values(command_id))
            self._cond.notify_all()

    def _advance_motion(self, dt_s: float) -> None:
        motion = self._motion
        if motion is None:
            self.speed_mm_s = 0.0
            return
        error_mm = motion.target_mm - self.width_mm
        direction = math.copysign(1.0, error_mm) if error_mm else 0.0
        # Accelerate up to the commanded speed, decelerate to stop at the target.
        v_max = min(motion.speed_mm_s, abs(self.speed_mm_s) + self.accel_mm_s2 * dt_s,
                    math.sqrt(2.0 * self.accel_mm_s2 * abs(error_mm)) + self.accel_mm_s2 * dt_s)
        step_mm = min(abs(error_mm), v_max * dt_s)
        new_width = self.width_mm + direction * step_mm
        self.speed_mm_s = direction * v_max if step_mm < abs(error_mm) else 0.0
        part = self.part_width_mm
        contact_target = (motion.target_mm <= part if motion.command_id == CommandId.GRASP
                          else motion.target_mm < part) if part is not None else False
        if (part is not None and direction < 0 and contact_target
                and self.width_mm >= part >= new_width):
            self.width_mm = part
            self.speed_mm_s = 0.0
            self._blocked_by_part(motion)
            return
        self.width_mm = new_width
        if abs(motion.target_mm - self.width_mm) < 1e-6:
            self.width_mm = motion.target_mm
            self._target_reached(motion)

    def _count_grasp(self, *, found: bool) -> None:
        stats = self.grasp_stats
        self.grasp_stats = p.GraspStatistics(stats.total + 1,
                                             stats.no_part + (0 if found else 1),
                                             stats.lost_part)

    def _blocked_by_part(self, motion: _Motion) -> None:
        self.force_n = self.force_limit_n
        if motion.command_id == CommandId.GRASP:
            self._count_grasp(found=True)
            self.grasp_state = GraspState.HOLDING
            self._finish(Status.E_SUCCESS)
        elif motion.command_id == CommandId.MOVE and not motion.stop_on_block:
            self.grasp_state = GraspState.IDLE
            self._finish(Status.E_SUCCESS)
        else:
            self.grasp_state = GraspState.IDLE
            self._finish(Status.E_AXIS_BLOCKED)

    def _target_reached(self, motion: _Motion) -> None:
        self.force_n = 0.0
        if motion.command_id == CommandId.GRASP:
            self._count_grasp(found=False)
            self.grasp_state = GraspState.NO_PART_FOUND
            self._finish(Status.E_CMD_FAILED)
            return
        if motion.command_id == CommandId.HOMING:
            self.referenced = True
        self.grasp_state = GraspState.IDLE
        self._finish(Status.E_SUCCESS)

    def _finish(self, status: int) -> None:
        motion, self._motion = self._motion, None
        self.speed_mm_s = 0.0
        if motion is not None and motion.answered_pending:
            self._reply(motion.command_id, status)

    def _start_motion(self, motion: _Motion) -> None:
        self._motion = motion
        self._reply(motion.command_id, Status.E_CMD_PENDING)
        if motion.command_id == CommandId.GRASP:
            self.grasp_state = GraspState.GRASPING
        elif motion.command_id == CommandId.RELEASE:
            self.grasp_state = GraspState.RELEASING
        else:
            self.grasp_state = GraspState.POSITIONING
        if motion.command_id != CommandId.GRASP:
            self.force_n = 0.0
        if abs(motion.target_mm - self.width_mm) < 1e-6:
            self._target_reached(motion)

    # ------------------------------------------------------------------ serving

    def _accept_loop(self) -> None:
        listener = self._listener
        assert listener is not None
        while self._running:
            try:
                readable, _, _ = select.select([listener], [], [], 0.05)
                if not readable:
                    continue
                client, _ = listener.accept()
            except OSError:
                return
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            client.settimeout(1.0)  # a client that stops reading must not wedge the fake
            self.drop_connection()
            with self._cond:
                self._client = client
                self.connections += 1
                self._updates.clear()
                self._cond.notify_all()
            self._spawn(lambda c=client: self._serve(c), "fake-wsg-client")

    def _serve(self, client: socket.socket) -> None:
        decoder = p.FrameDecoder()
        while self._running:
            try:
                readable, _, _ = select.select([client], [], [], 0.05)
                data = client.recv(4096) if readable else None
            except (OSError, ValueError):
                data = b""
            if data is None:
                with self._cond:
                    if self._client is client:
                        continue
                data = b""  # dropped by drop_connection() or replaced by a new client
            if not data:
                self._client_gone(client)
                return
            for item in decoder.feed(data):
                with self._cond:
                    if self._client is not client:
                        break
                    if isinstance(item, p.CorruptFrame):
                        self._reply(item.command_id, Status.E_CHECKSUM_ERROR)
                    else:
                        self.received.append(item)
                        self._handle(item)
                    self._cond.notify_all()

    def _client_gone(self, client: socket.socket) -> None:
        """Accounts for a closed connection exactly once (called by its serving thread)."""
        with self._cond:
            current = self._client is client
            if current:
                self._client = None
            with contextlib.suppress(OSError):
                client.close()
            if client in self._announced_clients:
                self._announced_clients.discard(client)
                self.announced_disconnects += 1
            else:
                self.unannounced_disconnects += 1
                if self.fast_stop_on_disconnect:
                    self._enter_fast_stop()
            if self._client is None:
                self._updates.clear()
            self._cond.notify_all()

    def _tick_loop(self) -> None:
        last = time.monotonic()
        while self._running:
            time.sleep(self.tick_s)
            now = time.monotonic()
            self.step(now - last)
            last = now

    def _send_raw(self, data: bytes) -> None:
        client = self._client
        if client is None:
            return
        faults = self.faults
        if faults.garbage:
            data = faults.garbage + data
            faults.garbage = b""
        if faults.corrupt_replies:
            faults.corrupt_replies -= 1
            data = data[:-1] + bytes([data[-1] ^ 0xFF])
        try:
            if faults.split_replies:
                faults.split_replies -= 1
                for i in range(len(data)):
                    client.sendall(data[i : i + 1])
                    time.sleep(0.001)  # force separate TCP segments
            else:
                client.sendall(data)
        except OSError:
            log.debug("fake WSG: client vanished while sending")

    def _reply(self, command_id: int, status: int, values: bytes = b"") -> None:
        if self.faults.silent:
            return
        self._send_raw(p.encode_response(command_id, status, values))

    # ------------------------------------------------------------------ commands

    def _handle(self, frame: Frame) -> None:
        command_id, payload = frame.command_id, frame.payload
        faults = self.faults
        if command_id in faults.disconnect_on:
            faults.disconnect_on.discard(command_id)
            client = self._client
            if client is not None:
                with contextlib.suppress(OSError):
                    client.shutdown(socket.SHUT_RDWR)
            return
        if command_id in faults.error_status:
            self._reply(command_id, faults.error_status.pop(command_id))
            return
        handler = self._handlers().get(command_id)
        if handler is None:
            self._reply(command_id, Status.E_CMD_UNKNOWN)
            return
        handler(payload)

    def _handlers(self) -> dict[int, Callable[[bytes], None]]:
        handlers: dict[int, Callable[[bytes], None]] = {
            CommandId.LOOP: lambda data: self._reply(CommandId.LOOP, Status.E_SUCCESS, data),
            CommandId.DISCONNECT: self._on_disconnect,
            CommandId.HOMING: self._on_homing,
            CommandId.MOVE: self._on_move,
            CommandId.STOP: self._on_stop,
            CommandId.FAST_STOP: self._on_fast_stop,
            CommandId.ACK_FAST_STOP: self._on_ack,
            CommandId.GRASP: lambda data: self._on_grasp_release(CommandId.GRASP, data),
            CommandId.RELEASE: lambda data: self._on_grasp_release(CommandId.RELEASE, data),
            CommandId.SET_ACCELERATION: self._on_set_accel,
            CommandId.GET_ACCELERATION: lambda data: self._float_reply(
                CommandId.GET_ACCELERATION, data, self.accel_mm_s2),
            CommandId.SET_FORCE_LIMIT: self._on_set_force,
            CommandId.GET_FORCE_LIMIT: lambda data: self._float_reply(
                CommandId.GET_FORCE_LIMIT, data, self.force_limit_n),
            CommandId.TARE_FORCE: lambda data: self._no_param(CommandId.TARE_FORCE, data),
            CommandId.SET_SOFT_LIMITS: self._on_set_soft_limits,
            CommandId.GET_SOFT_LIMITS: self._on_get_soft_limits,
            CommandId.CLEAR_SOFT_LIMITS: self._on_clear_soft_limits,
            CommandId.OVERDRIVE_MODE: self._on_overdrive,
            CommandId.GET_GRASP_STATISTICS: self._on_grasp_statistics,
            CommandId.SET_DEVICE_TAG: self._on_set_tag,
            CommandId.GET_DEVICE_TAG: lambda data: self._reply(
                CommandId.GET_DEVICE_TAG, Status.E_SUCCESS, self.device_tag.encode("ascii")),
            CommandId.GET_TEMPERATURE: lambda data: self._reply(
                CommandId.GET_TEMPERATURE, Status.E_SUCCESS, struct.pack("<h", 325)),
            CommandId.GET_SYSTEM_INFO: lambda data: self._reply(
                CommandId.GET_SYSTEM_INFO, Status.E_SUCCESS, p.encode_system_info(self.info)),
            CommandId.GET_SYSTEM_LIMITS: lambda data: self._reply(
                CommandId.GET_SYSTEM_LIMITS, Status.E_SUCCESS,
                p.encode_system_limits(self.limits)),
        }
        for getter in p.AUTO_UPDATE_COMMANDS:
            handlers[getter] = lambda data, g=getter: self._on_getter(g, data)
        if self.script_running:
            handlers[self.script_measure_id] = lambda data: self._on_script(
                self.script_measure_id, data, goal=False)
            handlers[self.script_position_id] = lambda data: self._on_script(
                self.script_position_id, data, goal=True)
        return handlers

    def _expect_len(self, command_id: int, data: bytes, size: int) -> bool:
        if len(data) == size:
            return True
        status = Status.E_NOT_ENOUGH_PARAMS if len(data) < size else Status.E_CMD_FORMAT_ERROR
        self._reply(command_id, status)
        return False

    def _no_param(self, command_id: int, data: bytes) -> None:
        if data:
            self._reply(command_id, Status.E_NO_PARAM_EXPECTED)
            return
        self._reply(command_id, Status.E_SUCCESS)

    def _float_reply(self, command_id: int, data: bytes, value: float) -> None:
        if data:
            self._reply(command_id, Status.E_NO_PARAM_EXPECTED)
            return
        self._reply(command_id, Status.E_SUCCESS, p.f32(value))

    def _motion_refusal(self, *, homing: bool = False) -> Status | None:
        if self.fast_stop:
            return Status.E_ACCESS_DENIED
        if self._motion is not None:
            return Status.E_ALREADY_RUNNING
        if not homing and not self.referenced:
            return Status.E_NOT_INITIALIZED
        return None

    def _check_width_speed(self, width_mm: float, speed_mm_s: float) -> bool:
        lim = self.limits
        return (math.isfinite(width_mm) and 0.0 <= width_mm <= lim.stroke_mm
                and math.isfinite(speed_mm_s)
                and lim.min_speed_mm_s <= speed_mm_s <= lim.max_speed_mm_s)

    def _on_disconnect(self, data: bytes) -> None:
        if self._client is not None:
            self._announced_clients.add(self._client)
        self._updates.clear()
        self._reply(CommandId.DISCONNECT, Status.E_SUCCESS)

    def _on_homing(self, data: bytes) -> None:
        if not self._expect_len(CommandId.HOMING, data, 1):
            return
        refusal = self._motion_refusal(homing=True)
        if refusal is not None:
            self._reply(CommandId.HOMING, refusal)
            return
        direction = data[0]
        if direction not in (0, 1, 2):
            self._reply(CommandId.HOMING, Status.E_INVALID_PARAMETER)
            return
        target = 0.0 if direction == p.HomingDirection.NEGATIVE else self.limits.stroke_mm
        self._start_motion(_Motion(CommandId.HOMING, target, self.limits.max_speed_mm_s / 4))

    def _on_move(self, data: bytes) -> None:
        if not self._expect_len(CommandId.MOVE, data, 9):
            return
        flags = data[0]
        width_mm, speed_mm_s = struct.unpack_from("<ff", data, 1)
        if flags & p.MOVE_FLAG_RELATIVE:
            width_mm += self.width_mm
        refusal = self._motion_refusal()
        if refusal is not None:
            self._reply(CommandId.MOVE, refusal)
            return
        if not self._check_width_speed(width_mm, speed_mm_s):
            self._reply(CommandId.MOVE, Status.E_RANGE_ERROR)
            return
        self._start_motion(_Motion(CommandId.MOVE, width_mm, speed_mm_s,
                                   stop_on_block=bool(flags & p.MOVE_FLAG_STOP_ON_BLOCK)))

    def _on_grasp_release(self, command_id: int, data: bytes) -> None:
        if not self._expect_len(command_id, data, 8):
            return
        width_mm, speed_mm_s = struct.unpack("<ff", data)
        refusal = self._motion_refusal()
        if refusal is not None:
            self._reply(command_id, refusal)
            return
        if not self._check_width_speed(width_mm, speed_mm_s):
            self._reply(command_id, Status.E_RANGE_ERROR)
            return
        target = width_mm
        if command_id == CommandId.GRASP:
            # Closing past the nominal width by the tolerance without contact means no part.
            target = max(0.0, width_mm - self.grasp_tolerance_mm)
        self._start_motion(_Motion(command_id, target, speed_mm_s))

    def _on_stop(self, data: bytes) -> None:
        if self._motion is not None:
            self._finish(Status.E_CMD_ABORTED)
        self.grasp_state = (GraspState.HOLDING if self.grasp_state == GraspState.HOLDING
                            else GraspState.IDLE)
        self._no_param(CommandId.STOP, data)

    def _enter_fast_stop(self) -> None:
        if self._motion is not None:
            self._finish(Status.E_CMD_ABORTED)
        self.fast_stop = True
        self.grasp_state = GraspState.ERROR

    def _on_fast_stop(self, data: bytes) -> None:
        self._enter_fast_stop()
        self._reply(CommandId.FAST_STOP, Status.E_SUCCESS)

    def _on_ack(self, data: bytes) -> None:
        if data != p.ACK_FAST_STOP_PAYLOAD:
            self._reply(CommandId.ACK_FAST_STOP, Status.E_INVALID_PARAMETER)
            return
        self.fast_stop = False
        self.grasp_state = GraspState.IDLE
        self._reply(CommandId.ACK_FAST_STOP, Status.E_SUCCESS)

    def _on_set_accel(self, data: bytes) -> None:
        if not self._expect_len(CommandId.SET_ACCELERATION, data, 4):
            return
        (value,) = struct.unpack("<f", data)
        if not self.limits.min_accel_mm_s2 <= value <= self.limits.max_accel_mm_s2:
            self._reply(CommandId.SET_ACCELERATION, Status.E_RANGE_ERROR)
            return
        self.accel_mm_s2 = value
        self._reply(CommandId.SET_ACCELERATION, Status.E_SUCCESS)

    def _on_set_force(self, data: bytes) -> None:
        if not self._expect_len(CommandId.SET_FORCE_LIMIT, data, 4):
            return
        (value,) = struct.unpack("<f", data)
        if not self.limits.min_force_n <= value <= self.limits.overdrive_force_n:
            self._reply(CommandId.SET_FORCE_LIMIT, Status.E_RANGE_ERROR)
            return
        self.force_limit_n = value
        self._reply(CommandId.SET_FORCE_LIMIT, Status.E_SUCCESS)

    def _on_set_soft_limits(self, data: bytes) -> None:
        if not self._expect_len(CommandId.SET_SOFT_LIMITS, data, 8):
            return
        minus, plus = struct.unpack("<ff", data)
        if not 0.0 <= minus < plus <= self.limits.stroke_mm:
            self._reply(CommandId.SET_SOFT_LIMITS, Status.E_RANGE_ERROR)
            return
        self.soft_limits_mm = (minus, plus)
        self._reply(CommandId.SET_SOFT_LIMITS, Status.E_SUCCESS)

    def _on_get_soft_limits(self, data: bytes) -> None:
        if self.soft_limits_mm is None:
            self._reply(CommandId.GET_SOFT_LIMITS, Status.E_NOT_AVAILABLE)
            return
        self._reply(CommandId.GET_SOFT_LIMITS, Status.E_SUCCESS,
                    struct.pack("<ff", *self.soft_limits_mm))

    def _on_clear_soft_limits(self, data: bytes) -> None:
        self.soft_limits_mm = None
        self._no_param(CommandId.CLEAR_SOFT_LIMITS, data)

    def _on_overdrive(self, data: bytes) -> None:
        if self._expect_len(CommandId.OVERDRIVE_MODE, data, 1):
            self.overdrive = bool(data[0] & 0x01)
            self._reply(CommandId.OVERDRIVE_MODE, Status.E_SUCCESS)

    def _on_grasp_statistics(self, data: bytes) -> None:
        if not self._expect_len(CommandId.GET_GRASP_STATISTICS, data, 1):
            return
        values = p.encode_grasp_statistics(self.grasp_stats)
        if data[0] & 0x01:
            self.grasp_stats = p.GraspStatistics(0, 0, 0)
        self._reply(CommandId.GET_GRASP_STATISTICS, Status.E_SUCCESS, values)

    def _on_set_tag(self, data: bytes) -> None:
        try:
            self.device_tag = data.decode("ascii")
        except UnicodeDecodeError:
            self._reply(CommandId.SET_DEVICE_TAG, Status.E_INVALID_PARAMETER)
            return
        self._reply(CommandId.SET_DEVICE_TAG, Status.E_SUCCESS)

    def _getter_values(self, command_id: int) -> bytes:
        if command_id == CommandId.GET_SYSTEM_STATE:
            return struct.pack("<I", int(self.system_flags()))
        if command_id == CommandId.GET_GRASP_STATE:
            return bytes([int(self.grasp_state)])
        if command_id == CommandId.GET_WIDTH:
            return p.f32(self.width_mm)
        if command_id == CommandId.GET_SPEED:
            return p.f32(self.speed_mm_s)
        return p.f32(self.force_n)

    def _on_getter(self, command_id: int, data: bytes) -> None:
        if not self._expect_len(command_id, data, 3):
            return
        flags = data[0]
        period_ms = int.from_bytes(data[1:3], "little")
        if flags & 0x01 and period_ms:
            period_s = period_ms / 1000.0
            self._updates[command_id] = (period_s, self.time_s + period_s)
        else:
            self._updates.pop(command_id, None)
        self._reply(command_id, Status.E_SUCCESS, self._getter_values(command_id))

    def _on_script(self, command_id: int, data: bytes, *, goal: bool) -> None:
        if not self._expect_len(command_id, data, 9):
            return
        width_mm, speed_mm_s = struct.unpack_from("<ff", data, 1)
        if goal:
            if self.fast_stop:
                self._reply(command_id, Status.E_ACCESS_DENIED)
                return
            if not self._check_width_speed(width_mm, abs(speed_mm_s)):
                self._reply(command_id, Status.E_RANGE_ERROR)
                return
            # The script's mc.move replaces the running motion without a pending answer.
            self._motion = _Motion(command_id, width_mm, abs(speed_mm_s),
                                   answered_pending=False)
            self.grasp_state = GraspState.POSITIONING
        flags = int(self.system_flags()) & 0xFF
        reading = p.ScriptReading(flags, self.width_mm, self.speed_mm_s, self.force_n,
                                  math.nan, math.nan)
        self._reply(command_id, Status.E_SUCCESS, p.encode_script_reply(reading))
