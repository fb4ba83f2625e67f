"""The UR5e behind the Arm interface, through ur_rtde's control and receive interfaces.

Moves are started asynchronously and polled (``is_moving``). ur_rtde reports a refusal by
returning False, not by raising, so every call's result is checked and turned into a typed
error naming the cause (protective stop, emergency stop, control script not running). Its
connection errors arrive as RuntimeError, argument errors as ValueError. Units: mm, mm/s,
degrees here; m, m/s, rad and rotation vectors at ur_rtde's side (drivers.ur5e.conversions).
"""

from __future__ import annotations

import importlib
import logging
import math
import threading
from collections.abc import Callable, Sequence
from typing import Any

from drivers.base import (
    Arm,
    DeviceDisconnectedError,
    DeviceError,
    DeviceTimeoutError,
    EmergencyStopError,
    FaultReporter,
    Pose,
    ProtectiveStopError,
    SafetyLimitError,
    SafetyState,
    StaleSensorError,
)
from drivers.ur5e import conversions as cv
from drivers.ur5e.config import UR5eConfig
from drivers.ur5e.preflight import check_controller

log = logging.getLogger(__name__)

# ur_rtde's argument ranges (rtde_control_interface.h); values outside raise ValueError there.
MAX_TOOL_SPEED_MM_S = 3000.0
MAX_TOOL_ACCEL_MM_S2 = 150_000.0
MAX_JOINT_SPEED_DEG_S = math.degrees(3.14)
MAX_JOINT_ACCEL_DEG_S2 = math.degrees(40.0)

# UR safety modes (getSafetyMode) that stop the robot.
_PROTECTIVE_MODES = {3, 5, 12, 13}  # protective, safeguard, auto-mode safeguard, 3-position
_EMERGENCY_MODES = {6, 7}  # system / robot emergency stop
_FAULT_MODES = {8, 9}  # violation, fault
SAFETY_MODE_NAMES = {1: "normal", 2: "reduced", 3: "protective stop", 4: "recovery",
                     5: "safeguard stop", 6: "system emergency stop",
                     7: "robot emergency stop", 8: "violation", 9: "fault",
                     10: "validate joint id", 11: "undefined safety mode",
                     12: "automatic mode safeguard stop", 13: "three-position enabling stop"}
ROBOT_MODE_RUNNING = 7
ROBOT_MODE_NAMES = {-1: "no controller", 0: "disconnected", 1: "confirm safety", 2: "booting",
                    3: "power off", 4: "power on", 5: "idle", 6: "backdrive", 7: "running",
                    8: "updating firmware"}


class ArmCommandRefusedError(DeviceError):
    """ur_rtde returned False for a command (and no stop explains it)."""


def load_rtde(kind: str) -> tuple[Any, Any]:
    """The (RTDEControlInterface, RTDEReceiveInterface) classes of ``kind``."""
    if kind == "standin":
        module = importlib.import_module("drivers.fakes.ur_rtde_standin")
        return module.RTDEControlInterface, module.RTDEReceiveInterface
    control = importlib.import_module("rtde_control")
    receive = importlib.import_module("rtde_receive")
    return control.RTDEControlInterface, receive.RTDEReceiveInterface


class UR5eArm(FaultReporter, Arm):
    """UR5e over ur_rtde. Construct, then ``connect()`` (uploads ur_rtde's control script)."""

    name = "arm"

    def __init__(self, config: UR5eConfig, *, now: Callable[[], float], name: str = "arm",
                 interfaces: tuple[Any, Any] | None = None) -> None:
        self.config = config
        self.name = name
        self._now = now
        self._interfaces = interfaces
        self._control: Any = None
        self._receive: Any = None
        self._last_stamp: tuple[float, float] | None = None  # (controller s, our now)
        self._reconnects_left = config.reconnect_attempts
        self._next_reconnect_s = -math.inf
        self._lock = threading.RLock()


    # ------------------------------------------------------------------ lifecycle

    def connect(self) -> None:
        """Opens the receive then the control interface, each within ``connect_timeout_s``.

        Through the ur_rtde library the controller is asked its first questions first, each
        within that timeout (:mod:`drivers.ur5e.preflight`): a controller that accepts and never
        answers would otherwise hang the process in ur_rtde's constructor."""
        self.close()
        cfg = self.config
        if self._interfaces is None and cfg.rtde == "ur_rtde":
            check_controller(cfg.host, cfg.connect_timeout_s, self.name)
        control_cls, receive_cls = self._interfaces or load_rtde(cfg.rtde)
        self._receive = self._construct(
            "RTDEReceiveInterface",
            lambda: receive_cls(cfg.host, cfg.frequency_hz, list(cfg.receive_variables)))
        try:
            self._control = self._construct(
                "RTDEControlInterface",
                lambda: control_cls(cfg.host, cfg.frequency_hz, cfg.flags_value))
        except DeviceError:
            self._disconnect_quietly(self._receive)
            self._receive = None
            raise
        self._reconnects_left = cfg.reconnect_attempts
        self._last_stamp = None

    def _construct(self, what: str, build: Callable[[], Any]) -> Any:
        # The constructors block while they connect and start the control script; on a helper
        # thread, a constructor that raises or returns late is a typed error (one that never
        # returns holds the GIL: the preflight check is what prevents that).
        result: dict[str, Any] = {}

        def run() -> None:
            try:
                result["value"] = build()
            except Exception as exc:  # RuntimeError from ur_rtde; kept for the caller
                result["error"] = exc

        thread = threading.Thread(target=run, name=f"ur5e-{what}", daemon=True)
        thread.start()
        thread.join(timeout=self.config.connect_timeout_s)
        if thread.is_alive():
            raise DeviceTimeoutError(self.name, f"{what}({self.config.host}) did not connect "
                                                f"within {self.config.connect_timeout_s} s")
        if "error" in result:
            raise DeviceDisconnectedError(self.name, f"{what}({self.config.host}): "
                                                     f"{result['error']}") from result["error"]
        return result["value"]

    def close(self) -> None:
        """Stops motion, stops the control script, disconnects both interfaces."""
        control, receive = self._control, self._receive
        self._control = self._receive = None
        if control is not None:
            try:
                control.stopL(self.config.stop_decel_mm_s2 / 1000.0, False)
                control.stopScript()
            except RuntimeError as exc:
                log.warning("%s: stopping the control script failed: %s", self.name, exc)
            self._disconnect_quietly(control)
        self._disconnect_quietly(receive)

    def _disconnect_quietly(self, interface: Any) -> None:
        if interface is None:
            return
        try:
            interface.disconnect()
        except RuntimeError as exc:
            log.warning("%s: disconnect failed: %s", self.name, exc)

    # ------------------------------------------------------------------ motion

    def move_linear(self, pose: Pose, speed_mm_s: float, accel_mm_s2: float) -> None:
        """Starts an asynchronous moveL (stopping a running move first); returns at once."""
        _check_range("speed_mm_s", speed_mm_s, 0.0, MAX_TOOL_SPEED_MM_S, self.name)
        _check_range("accel_mm_s2", accel_mm_s2, 0.0, MAX_TOOL_ACCEL_MM_S2, self.name)
        target = cv.pose_to_rtde(Pose(*pose))
        if not all(math.isfinite(v) for v in target):
            raise SafetyLimitError(self.name, f"{self.name}.pose", list(pose), "finite numbers")
        self._start("moveL", lambda c: c.moveL(target, speed_mm_s / 1000.0,
                                                accel_mm_s2 / 1000.0, True))

    def move_joint(self, q_deg: Sequence[float], speed_deg_s: float,
                   accel_deg_s2: float) -> None:
        """Starts an asynchronous moveJ to six joint angles (degrees); returns at once."""
        _check_range("speed_deg_s", speed_deg_s, 0.0, MAX_JOINT_SPEED_DEG_S, self.name)
        _check_range("accel_deg_s2", accel_deg_s2, 0.0, MAX_JOINT_ACCEL_DEG_S2, self.name)
        try:
            target = cv.joints_to_rtde(q_deg)
        except (TypeError, ValueError) as exc:
            raise SafetyLimitError(self.name, f"{self.name}.q_deg", q_deg,
                                   "six finite joint angles") from exc
        self._start("moveJ", lambda c: c.moveJ(target, math.radians(speed_deg_s),
                                                math.radians(accel_deg_s2), True))

    def _start(self, op: str, send: Callable[[Any], bool]) -> None:
        with self._lock:
            control = self._require_control()
            self._raise_if_stopped()
            if self._async_running(control):
                # A running asynchronous move is replaced: decelerate it, then send the new one.
                self._call(op, lambda: control.stopL(self.config.stop_decel_mm_s2 / 1000.0,
                                                     False))
            ok = self._call(op, lambda: send(control))
            if ok is not True:
                raise self._refusal(op)

    def stop(self) -> None:
        """Decelerates the TCP to rest (stopL); returns without waiting."""
        with self._lock:
            control = self._require_control()
            self._call("stopL", lambda: control.stopL(self.config.stop_decel_mm_s2 / 1000.0,
                                                      True))

    def is_moving(self) -> bool:
        """True while an asynchronous move runs or the TCP still moves."""
        with self._lock:
            control = self._require_control()
            if self._async_running(control):
                return True
            speed = self._read("getActualTCPSpeed", lambda r: r.getActualTCPSpeed())
            return math.hypot(*speed[:3]) * 1000.0 > self.config.moving_speed_mm_s

    def _async_running(self, control: Any) -> bool:
        status = self._call("getAsyncOperationProgressEx",
                            control.getAsyncOperationProgressEx)
        return bool(status.isAsyncOperationRunning())

    # ------------------------------------------------------------------ state

    def tcp_pose(self) -> Pose:
        """The actual TCP pose in mm and rotation-vector degrees."""
        values = self._read("getActualTCPPose", lambda r: r.getActualTCPPose())
        try:
            return cv.pose_from_rtde(values)
        except ValueError as exc:
            raise DeviceError(self.name, f"getActualTCPPose: {exc}") from exc

    def tcp_force(self) -> list[float]:
        """The generalised TCP force ``[Fx, Fy, Fz]`` in N and ``[Tx, Ty, Tz]`` in N m."""
        return [float(v) for v in self._read("getActualTCPForce",
                                             lambda r: r.getActualTCPForce())]

    def joints_deg(self) -> list[float]:
        """The actual joint angles in degrees."""
        return cv.joints_from_rtde(self._read("getActualQ", lambda r: r.getActualQ()))

    def safety_state(self) -> SafetyState:
        """NORMAL, PROTECTIVE_STOP (protective or safeguard stop), EMERGENCY_STOP, or FAULT
        (a safety violation or fault, or the robot mode no longer "running")."""
        receive = self._require_receive()
        if self._call("isEmergencyStopped", receive.isEmergencyStopped):
            return SafetyState.EMERGENCY_STOP
        if self._call("isProtectiveStopped", receive.isProtectiveStopped):
            return SafetyState.PROTECTIVE_STOP
        mode = int(self._call("getSafetyMode", receive.getSafetyMode))
        if mode in _EMERGENCY_MODES:
            return SafetyState.EMERGENCY_STOP
        if mode in _PROTECTIVE_MODES:
            return SafetyState.PROTECTIVE_STOP
        if mode in _FAULT_MODES:
            return SafetyState.FAULT
        if int(self._call("getRobotMode", receive.getRobotMode)) != ROBOT_MODE_RUNNING:
            return SafetyState.FAULT
        return SafetyState.NORMAL

    def stop_detail(self) -> str:
        """The controller's safety and robot modes in words, for a failure report."""
        try:
            receive = self._require_receive()
            safety = int(self._call("getSafetyMode", receive.getSafetyMode))
            robot = int(self._call("getRobotMode", receive.getRobotMode))
        except DeviceError as exc:
            return f"modes unreadable: {exc.message}"
        return (f"safety_mode {safety} ({SAFETY_MODE_NAMES.get(safety, 'unknown')}), "
                f"robot_mode {robot} ({ROBOT_MODE_NAMES.get(robot, 'unknown')})")

    def describe(self) -> dict[str, Any]:
        """What check-hardware prints: address, modes, pose, joints, force."""
        receive = self._require_receive()
        return {
            "host": self.config.host,
            "rtde": self.config.rtde,
            "robot_mode": int(self._call("getRobotMode", receive.getRobotMode)),
            "safety_mode": int(self._call("getSafetyMode", receive.getSafetyMode)),
            "safety_state": self.safety_state().value,
            "tcp_pose": self.tcp_pose().as_list(),
            "joints_deg": self.joints_deg(),
            "tcp_force": self.tcp_force(),
        }

    # ------------------------------------------------------------------ plumbing

    def _require_control(self) -> Any:
        if self._control is None:
            raise DeviceDisconnectedError(self.name, "not connected (call connect())")
        if not self._call("isConnected", self._control.isConnected):
            self._reconnect("control", self._control)
        return self._control

    def _require_receive(self) -> Any:
        if self._receive is None:
            raise DeviceDisconnectedError(self.name, "not connected (call connect())")
        if not self._call("isConnected", self._receive.isConnected):
            self._reconnect("receive", self._receive)
        return self._receive

    def _reconnect(self, which: str, interface: Any) -> None:
        # Reconnect policy: a bounded number of attempts, at most one per interval, so a
        # dead controller costs one quick failure per call rather than a retry loop.
        now_s = self._now()
        if self._reconnects_left <= 0 or now_s < self._next_reconnect_s:
            raise DeviceDisconnectedError(self.name, f"the {which} interface lost the robot")
        self._reconnects_left -= 1
        self._next_reconnect_s = now_s + self.config.reconnect_interval_s
        log.warning("%s: %s interface disconnected; reconnecting (%d attempts left)",
                    self.name, which, self._reconnects_left)
        self.report_fault("disconnected", f"{which} interface lost the robot; reconnecting")
        if self._interfaces is None and self.config.rtde == "ur_rtde":
            check_controller(self.config.host, self.config.connect_timeout_s, self.name)
        if self._call("reconnect", interface.reconnect) is not True:
            raise DeviceDisconnectedError(self.name, f"the {which} interface could not "
                                                     "reconnect")
        self._reconnects_left = self.config.reconnect_attempts

    def _read(self, what: str, get: Callable[[Any], Any]) -> Any:
        receive = self._require_receive()
        values = self._call(what, lambda: get(receive))
        self._check_fresh(receive)
        return values

    def _check_fresh(self, receive: Any) -> None:
        stamp = float(self._call("getTimestamp", receive.getTimestamp))
        now_s = self._now()
        last = self._last_stamp
        if last is None or stamp != last[0]:
            self._last_stamp = (stamp, now_s)
            return
        age_s = now_s - last[1]
        if age_s > self.config.stale_after_s:
            raise StaleSensorError(self.name, f"RTDE data has not changed for {age_s:.3f} s "
                                              f"(limit {self.config.stale_after_s} s)")

    def _call(self, what: str, fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except RuntimeError as exc:
            self.report_fault("rtde_error", f"{what}: {exc}")
            raise DeviceDisconnectedError(self.name, f"{what}: {exc}") from exc
        except ValueError as exc:
            raise DeviceError(self.name, f"{what} rejected its arguments: {exc}") from exc

    def _raise_if_stopped(self) -> None:
        state = self.safety_state()
        if state is SafetyState.EMERGENCY_STOP:
            raise EmergencyStopError(self.name, "an emergency stop is active")
        if state is SafetyState.PROTECTIVE_STOP:
            raise ProtectiveStopError(self.name, "the arm is in a protective stop; unlock it "
                                                 "on the teach pendant")
        if state is SafetyState.FAULT:
            raise EmergencyStopError(self.name, f"the controller is not running normally: "
                                                f"{self.stop_detail()}")

    def _refusal(self, op: str) -> DeviceError:
        """Why ur_rtde returned False: the stop that explains it, or a plain refusal."""
        try:
            self._raise_if_stopped()
            running = self._control.isProgramRunning() if self._control is not None else False
        except DeviceError as exc:
            self.report_fault("refused", f"{op}: {exc.message}")
            return exc
        except RuntimeError as exc:
            return DeviceDisconnectedError(self.name, f"{op} refused and {exc}")
        detail = ("the ur_rtde control script is not running on the controller"
                  if not running else "the controller refused it")
        self.report_fault("refused", f"{op}: {detail}")
        return ArmCommandRefusedError(self.name, f"{op} returned False: {detail}")


def _check_range(name: str, value: float, lo: float, hi: float, device: str) -> None:
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or not math.isfinite(value) or not lo < value <= hi):
        raise SafetyLimitError(device, f"{device}.ur_rtde.{name}", value, f"({lo:g}, {hi:g}]")
