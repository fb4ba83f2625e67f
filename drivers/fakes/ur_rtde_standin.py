"""Python stand-ins for ur_rtde's RTDEControlInterface and RTDEReceiveInterface.

The real control interface cannot be faked on the wire without a robot controller (it uploads
a URScript program and handshakes over RTDE registers), so this module fakes it one level up:
the two classes keep ur_rtde 1.6.5's constructor signatures, method names, units (m, rad,
rotation vectors) and return conventions: commands return ``False`` when the robot refuses
(protective or emergency stop, control script not running), connection failures raise
``RuntimeError``, out-of-range arguments raise ``ValueError``.

Behind a hostname sits a :class:`FakeURController` (register it with ``controller.serve(
"127.0.0.1")``); constructing an interface for an unregistered host fails like a refused
connection. The controller runs on explicit time (``step(dt_s)``; ``realtime=True`` adds a
ticker thread) and offers faults: protective and emergency stops, refusing the next commands,
a lost connection, and frozen data (a stalled RTDE stream).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from drivers.fakes.wsg_server import require_loopback

FLAG_UPLOAD_SCRIPT = 1
FLAG_USE_EXT_UR_CAP = 2
FLAG_VERBOSE = 4
FLAG_UPPER_RANGE_REGISTERS = 8
FLAG_NO_WAIT = 16
FLAG_CUSTOM_SCRIPT = 32
FLAG_NO_EXT_FT = 64
FLAG_DISABLE_REMOTE_CONTROL_CHECK = 128
FLAGS_DEFAULT = FLAG_UPLOAD_SCRIPT

SAFETY_NORMAL = 1
SAFETY_PROTECTIVE_STOP = 3
SAFETY_ROBOT_EMERGENCY_STOP = 7
ROBOT_MODE_RUNNING = 7

_CONTROLLERS: dict[str, FakeURController] = {}
_REGISTRY_LOCK = threading.Lock()


@dataclass
class _Motion:
    kind: str  # "linear" | "joint"
    start: np.ndarray
    target: np.ndarray
    speed: float
    accel: float
    elapsed_s: float = 0.0
    stopping_decel: float | None = None


class AsyncOperationStatus:
    """Mirror of rtde_control.AsyncOperationStatus (the parts the driver reads)."""

    def __init__(self, running: bool, operation_id: int) -> None:
        self._running = running
        self._operation_id = operation_id

    def isAsyncOperationRunning(self) -> bool:  # noqa: N802 - ur_rtde's name
        """True while an asynchronous move runs."""
        return self._running

    def operationId(self) -> int:  # noqa: N802 - ur_rtde's name
        """Id of the latest asynchronous operation."""
        return self._operation_id

    def progress(self) -> int:
        """-1 when idle, 0 while running (single-segment moves)."""
        return 0 if self._running else -1


class FakeURController:
    """The simulated controller: TCP pose, joints, motion, safety state, RTDE clock."""

    def __init__(self, *, tcp_pose: Sequence[float] = (0.4, -0.1, 0.3, math.pi, 0.0, 0.0),
                 q: Sequence[float] = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0),
                 realtime: bool = False, tick_s: float = 0.002) -> None:
        self.tcp_pose = np.array(tcp_pose, dtype=float)
        self.q = np.array(q, dtype=float)
        self.tcp_speed = np.zeros(6)
        self.tcp_force = np.zeros(6)
        self.timestamp_s = 0.0
        self.safety_mode = SAFETY_NORMAL
        self.robot_mode = ROBOT_MODE_RUNNING
        self.protective_stopped = False
        self.emergency_stopped = False
        self.script_running = False
        self.connected = True
        self.frozen = False
        self.refuse_commands = 0
        self.realtime = realtime
        self.tick_s = tick_s
        self.calls: list[tuple[str, tuple[object, ...]]] = []
        self.operation_id = 0
        self._motion: _Motion | None = None
        self._lock = threading.RLock()
        self._hosts: list[str] = []
        self._ticker: threading.Thread | None = None
        self._running = False

    # ------------------------------------------------------------------ registry

    def serve(self, host: str = "127.0.0.1") -> FakeURController:
        """Makes interfaces constructed with ``host`` connect to this controller."""
        require_loopback(host)
        with _REGISTRY_LOCK:
            _CONTROLLERS[host] = self
        self._hosts.append(host)
        if self.realtime and self._ticker is None:
            self._running = True
            self._ticker = threading.Thread(target=self._tick_loop, name="fake-ur", daemon=True)
            self._ticker.start()
        return self

    def shutdown(self) -> None:
        """Unregisters the controller (interfaces built later fail to connect)."""
        self._running = False
        if self._ticker is not None:
            self._ticker.join(timeout=1.0)
            self._ticker = None
        with _REGISTRY_LOCK:
            for host in self._hosts:
                if _CONTROLLERS.get(host) is self:
                    del _CONTROLLERS[host]
        self._hosts.clear()

    def __enter__(self) -> FakeURController:
        return self.serve()

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    # ------------------------------------------------------------------ faults

    def trigger_protective_stop(self) -> None:
        """The arm stops (e.g. a collision); commands are refused until unlocked."""
        with self._lock:
            self.protective_stopped = True
            self.safety_mode = SAFETY_PROTECTIVE_STOP
            self._halt()

    def trigger_emergency_stop(self) -> None:
        """The e-stop button is pressed."""
        with self._lock:
            self.emergency_stopped = True
            self.safety_mode = SAFETY_ROBOT_EMERGENCY_STOP
            self._halt()

    def set_modes(self, *, safety_mode: int | None = None, robot_mode: int | None = None) -> None:
        """Puts the controller into another safety / robot mode (a violation, power off ...);
        anything but normal and running halts the motion."""
        with self._lock:
            if safety_mode is not None:
                self.safety_mode = safety_mode
            if robot_mode is not None:
                self.robot_mode = robot_mode
            if self.safety_mode != SAFETY_NORMAL or self.robot_mode != ROBOT_MODE_RUNNING:
                self._halt()

    def unlock(self) -> None:
        """Clears protective and emergency stops (the pendant's unlock / release)."""
        with self._lock:
            self.protective_stopped = self.emergency_stopped = False
            self.safety_mode = SAFETY_NORMAL
            self.robot_mode = ROBOT_MODE_RUNNING

    def drop_connection(self) -> None:
        """Every interface loses the robot (``isConnected()`` becomes False)."""
        with self._lock:
            self.connected = False
            self._halt()

    def _halt(self) -> None:
        self._motion = None
        self.tcp_speed = np.zeros(6)

    # ------------------------------------------------------------------ model

    def step(self, dt_s: float) -> None:
        """Advances the controller clock and the running motion by ``dt_s``."""
        with self._lock:
            if self.frozen:
                return
            self.timestamp_s += dt_s
            motion = self._motion
            if motion is None:
                self.tcp_speed = np.zeros(6)
                return
            motion.elapsed_s += dt_s
            if motion.kind == "linear":
                self._step_linear(motion, dt_s)
            else:
                self._step_joint(motion, dt_s)

    def _progress(self, motion: _Motion, distance: float) -> float:
        # Constant-speed profile with a bounded acceleration phase: close enough for polling.
        t = motion.elapsed_s
        ramp_s = motion.speed / motion.accel if motion.accel > 0 else 0.0
        travelled = (0.5 * motion.accel * t * t if t < ramp_s
                     else 0.5 * motion.accel * ramp_s ** 2 + motion.speed * (t - ramp_s))
        return 1.0 if distance <= 0 else min(1.0, travelled / distance)

    def _step_linear(self, motion: _Motion, dt_s: float) -> None:
        distance = float(np.linalg.norm(motion.target[:3] - motion.start[:3]))
        angle = float((Rotation.from_rotvec(motion.start[3:]).inv()
                       * Rotation.from_rotvec(motion.target[3:])).magnitude())
        # Rotation-only moves progress at 1 rad per m of the commanded speed.
        fraction = self._progress(motion, max(distance, angle * 0.1))
        before = self.tcp_pose.copy()
        position = motion.start[:3] + fraction * (motion.target[:3] - motion.start[:3])
        slerp = Slerp([0.0, 1.0], Rotation.from_rotvec([motion.start[3:], motion.target[3:]]))
        rotvec = slerp([fraction]).as_rotvec()[0] if fraction < 1.0 else motion.target[3:]
        self.tcp_pose = np.concatenate([position, rotvec])
        self.tcp_speed = np.concatenate([(position - before[:3]) / dt_s, np.zeros(3)])
        if fraction >= 1.0:
            self._finish()

    def _step_joint(self, motion: _Motion, dt_s: float) -> None:
        distance = float(np.max(np.abs(motion.target - motion.start)))
        fraction = self._progress(motion, distance)
        self.q = motion.start + fraction * (motion.target - motion.start)
        if fraction >= 1.0:
            self._finish()

    def _finish(self) -> None:
        self._motion = None
        self.tcp_speed = np.zeros(6)

    def _tick_loop(self) -> None:
        last = time.monotonic()
        while self._running:
            time.sleep(self.tick_s)
            now = time.monotonic()
            self.step(now - last)
            last = now

    # ------------------------------------------------------------------ command side

    def _command_allowed(self) -> bool:
        if not self.connected or not self.script_running:
            return False
        if self.protective_stopped or self.emergency_stopped:
            return False
        if self.refuse_commands > 0:
            self.refuse_commands -= 1
            return False
        return True

    def start_motion(self, kind: str, target: Sequence[float], speed: float,
                     accel: float) -> bool:
        """What the control script does with moveL/moveJ (asynchronous)."""
        with self._lock:
            if not self._command_allowed():
                return False
            start = self.tcp_pose.copy() if kind == "linear" else self.q.copy()
            self._motion = _Motion(kind, start, np.array(target, dtype=float), speed, accel)
            self.operation_id += 1
            return True

    def stop_motion(self) -> None:
        """stopL/stopJ: the motion ends (deceleration is not modelled)."""
        with self._lock:
            self._halt()

    def async_running(self) -> bool:
        """True while a motion runs."""
        with self._lock:
            return self._motion is not None


def _controller(hostname: str) -> FakeURController:
    with _REGISTRY_LOCK:
        controller = _CONTROLLERS.get(hostname)
    if controller is None:
        raise RuntimeError(f"Error: Could not connect to: {hostname} at 30004, verify the IP")
    return controller


def _check(name: str, value: float, lo: float, hi: float) -> None:
    if not lo <= value <= hi:
        raise ValueError(f"{name} is not within the range [{lo}, {hi}], got {value}")


def _check_vector(name: str, values: Sequence[float]) -> list[float]:
    if len(values) != 6:
        raise ValueError(f"{name} must have 6 elements, got {len(values)}")
    return [float(v) for v in values]


class RTDEControlInterface:
    """Stand-in of ``rtde_control.RTDEControlInterface`` (ur_rtde 1.6.5)."""

    def __init__(self, hostname: str, frequency: float = -1.0, flags: int = FLAG_UPLOAD_SCRIPT,
                 ur_cap_port: int = 50002, rt_priority: int = 0) -> None:
        self._c = _controller(hostname)
        with self._c._lock:
            if not self._c.connected:
                raise RuntimeError(f"Error: Could not connect to: {hostname} at 30004, "
                                   "verify the IP")
            if flags & FLAG_UPLOAD_SCRIPT:
                self._c.script_running = True
        self.hostname = hostname
        self.frequency = 500.0 if frequency == -1.0 else frequency
        self.flags = flags
        self._open = True

    def _log(self, name: str, *args: object) -> None:
        self._c.calls.append((name, args))

    def moveL(self, pose: Sequence[float], speed: float = 0.25,  # noqa: N802 - ur_rtde's name
              acceleration: float = 1.2, asynchronous: bool = False) -> bool:
        """Linear move to ``pose`` (m, rotation vector); False if the robot refuses."""
        target = _check_vector("pose", pose)
        _check("speed", speed, 0.0, 3.0)
        _check("acceleration", acceleration, 0.0, 150.0)
        self._log("moveL", target, speed, acceleration, asynchronous)
        if not self._open:
            return False
        ok = self._c.start_motion("linear", target, speed, acceleration)
        if ok and not asynchronous:
            self._wait()
        return ok

    def moveJ(self, q: Sequence[float], speed: float = 1.05,  # noqa: N802 - ur_rtde's name
              acceleration: float = 1.4, asynchronous: bool = False) -> bool:
        """Joint move to ``q`` (rad); False if the robot refuses."""
        target = _check_vector("q", q)
        _check("speed", speed, 0.0, 3.14)
        _check("acceleration", acceleration, 0.0, 40.0)
        self._log("moveJ", target, speed, acceleration, asynchronous)
        if not self._open:
            return False
        ok = self._c.start_motion("joint", target, speed, acceleration)
        if ok and not asynchronous:
            self._wait()
        return ok

    def _wait(self) -> None:
        # A synchronous move blocks until done; with explicit time the move completes at once.
        if not self._c.realtime:
            with self._c._lock:
                motion = self._c._motion
                if motion is not None:
                    if motion.kind == "linear":
                        self._c.tcp_pose = motion.target.copy()
                    else:
                        self._c.q = motion.target.copy()
                    self._c._finish()
            return
        deadline = time.monotonic() + 300.0  # ur_rtde's UR_EXECUTION_TIMEOUT
        while self._c.async_running() and time.monotonic() < deadline:
            time.sleep(0.002)

    def stopL(self, a: float = 10.0, asynchronous: bool = False) -> None:  # noqa: N802
        """Decelerate the tool to rest."""
        self._log("stopL", a, asynchronous)
        self._c.stop_motion()

    def stopJ(self, a: float = 2.0, asynchronous: bool = False) -> None:  # noqa: N802
        """Decelerate the joints to rest."""
        self._log("stopJ", a, asynchronous)
        self._c.stop_motion()

    def getAsyncOperationProgressEx(self) -> AsyncOperationStatus:  # noqa: N802
        """Progress of the asynchronous operation."""
        return AsyncOperationStatus(self._c.async_running(), self._c.operation_id)

    def getAsyncOperationProgress(self) -> int:  # noqa: N802
        """Deprecated progress value: >= 0 while running, < 0 when finished."""
        return 0 if self._c.async_running() else -1

    def isSteady(self) -> bool:  # noqa: N802
        """True when the robot is at rest."""
        return not self._c.async_running()

    def isProgramRunning(self) -> bool:  # noqa: N802
        """True while the control script runs on the controller."""
        return self._open and self._c.script_running and self._c.connected

    def isConnected(self) -> bool:  # noqa: N802
        """True while connected to the controller."""
        return self._open and self._c.connected

    def reconnect(self) -> bool:
        """Reconnects if the controller is reachable again."""
        self._log("reconnect")
        if _CONTROLLERS.get(self.hostname) is not self._c:
            return False
        if self._c.connected:
            self._open = True
            self._c.script_running = True
        return self.isConnected()

    def reuploadScript(self) -> bool:  # noqa: N802
        """Restarts the control script (after a protective stop was unlocked)."""
        self._c.script_running = self._c.connected
        return self._c.script_running

    def stopScript(self) -> None:  # noqa: N802
        """Terminates the control script."""
        self._log("stopScript")
        self._c.script_running = False

    def disconnect(self) -> None:
        """Closes the connection."""
        self._log("disconnect")
        self._open = False

    def getRobotStatus(self) -> int:  # noqa: N802
        """Bits: 0 power on, 1 program running."""
        return 1 | (2 if self.isProgramRunning() else 0)


class RTDEReceiveInterface:
    """Stand-in of ``rtde_receive.RTDEReceiveInterface`` (ur_rtde 1.6.5)."""

    def __init__(self, hostname: str, frequency: float = -1.0,
                 variables: Sequence[str] = (), verbose: bool = False,
                 use_upper_range_registers: bool = False, rt_priority: int = 0) -> None:
        self._c = _controller(hostname)
        if not self._c.connected:
            raise RuntimeError(f"Error: Could not connect to: {hostname} at 30004, verify the IP")
        self.hostname = hostname
        self.variables = tuple(variables)
        self._open = True

    def _get(self, variable: str) -> None:
        # ur_rtde only has data for the variables it subscribed to (all of them if none given).
        if self.variables and variable not in self.variables:
            raise RuntimeError(f"RTDE output {variable!r} was not in the subscribed variables")

    def getActualTCPPose(self) -> list[float]:  # noqa: N802
        """TCP pose in the base frame: m and a rotation vector in rad."""
        self._get("actual_TCP_pose")
        with self._c._lock:
            return [float(v) for v in self._c.tcp_pose]

    def getActualTCPSpeed(self) -> list[float]:  # noqa: N802
        """TCP speed: m/s and rad/s."""
        self._get("actual_TCP_speed")
        with self._c._lock:
            return [float(v) for v in self._c.tcp_speed]

    def getActualTCPForce(self) -> list[float]:  # noqa: N802
        """Generalised forces at the TCP: N and N m."""
        self._get("actual_TCP_force")
        with self._c._lock:
            return [float(v) for v in self._c.tcp_force]

    def getActualQ(self) -> list[float]:  # noqa: N802
        """Joint angles in rad."""
        self._get("actual_q")
        with self._c._lock:
            return [float(v) for v in self._c.q]

    def getTimestamp(self) -> float:  # noqa: N802
        """Seconds since the controller started."""
        self._get("timestamp")
        return self._c.timestamp_s

    def getSafetyMode(self) -> int:  # noqa: N802
        """UR safety mode (1 normal, 3 protective stop, 7 robot emergency stop, ...)."""
        self._get("safety_mode")
        return self._c.safety_mode

    def getSafetyStatusBits(self) -> int:  # noqa: N802
        """Bits: 0 normal, 2 protective stopped, 7 emergency stopped."""
        self._get("safety_status_bits")
        c = self._c
        return ((1 if c.safety_mode == SAFETY_NORMAL else 0) | (4 if c.protective_stopped else 0)
                | (128 if c.emergency_stopped else 0))

    def isProtectiveStopped(self) -> bool:  # noqa: N802
        """True in a protective stop."""
        self._get("safety_status_bits")
        return self._c.protective_stopped

    def isEmergencyStopped(self) -> bool:  # noqa: N802
        """True while an emergency stop is active."""
        self._get("safety_status_bits")
        return self._c.emergency_stopped

    def getRobotMode(self) -> int:  # noqa: N802
        """UR robot mode (7 running)."""
        self._get("robot_mode")
        return self._c.robot_mode

    def isConnected(self) -> bool:  # noqa: N802
        """True while connected."""
        return self._open and self._c.connected

    def reconnect(self) -> bool:
        """Reconnects if the controller is reachable again."""
        if _CONTROLLERS.get(self.hostname) is not self._c:
            return False
        self._open = self._c.connected
        return self._open

    def disconnect(self) -> None:
        """Closes the connection."""
        self._open = False
