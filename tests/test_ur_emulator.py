"""The UR controller emulator, driven by the real, unmodified ur_rtde 1.6.5 (and by our driver).

ur_rtde's constructors hold the GIL while they wait for the controller, so every test that
uses ur_rtde runs the emulator as a child process (``python -m drivers.emulators ur --host
127.0.0.N --control``) on its own loopback address. Tests of the codec, the control-script
interpreter and the arm model run in-process and need no sockets.
"""

from __future__ import annotations

import contextlib
import math
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from peers import eventually

from drivers.base import (
    DeviceError,
    Pose,
    ProtectiveStopError,
    SafetyLimitError,
    SafetyState,
    StaleSensorError,
)
from drivers.emulators.loopback import free_loopback_host, ports_free, require_loopback
from drivers.emulators.ur import kinematics as kin
from drivers.emulators.ur import rtde_codec as rc
from drivers.emulators.ur.arm_model import (
    MAX_JOINT_SPEED_RAD_S,
    MotionRejectedError,
    MoveJ,
    MoveL,
    Stop,
    UR5eArmModel,
)
from drivers.emulators.ur.codes import PORTS, RuntimeState, SafetyMode
from drivers.emulators.ur.control_script import DONE, READY, Cmd
from drivers.emulators.ur.controller import URController
from drivers.emulators.ur.emulator import UREmulator
from drivers.emulators.ur.remote import REPO_ROOT, EmulatorProcess
from drivers.sim.kinematics import ur5e_tcp_pose
from drivers.ur5e.config import UR5eConfig
from drivers.ur5e.driver import UR5eArm

rtde_control = pytest.importorskip("rtde_control")
rtde_receive = pytest.importorskip("rtde_receive")
dashboard_client = pytest.importorskip("dashboard_client")

UNLOCK_DELAY_S = 0.2


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture
def host() -> str:
    return free_loopback_host(PORTS)


@pytest.fixture
def emulator(host):
    """The emulator in a child process, with its control channel."""
    proc = EmulatorProcess(host, unlock_delay_s=UNLOCK_DELAY_S).start()
    yield proc
    proc.close()


def release(*interfaces: Any) -> None:
    """Disconnects ur_rtde interfaces in parallel (each disconnect sleeps 0.5 s, without the GIL).

    Always before the emulator goes away: a still-connected control interface whose controller
    vanishes keeps reconnecting in the background, and destroying it then crashed the process.
    (Destructors hold the GIL for another 0.5 s each; that part cannot overlap.)"""
    threads = [threading.Thread(target=i.disconnect) for i in interfaces if i is not None]
    for t in threads:
        t.start()
    for t in threads:
        t.join(5.0)


class Rtde:
    """The real ur_rtde receive and control interfaces on one emulator."""

    def __init__(self, host: str) -> None:
        self.r = rtde_receive.RTDEReceiveInterface(host)
        self.c = rtde_control.RTDEControlInterface(host)

    def release(self) -> None:
        for name in ("c", "r"):
            if sys.getrefcount(getattr(self, name)) <= 2:  # only this attribute holds it
                setattr(self, name, None)  # its destructor disconnects (0.5 s)
        release(self.c, self.r)  # still referenced (a failed test's traceback): disconnect
        self.r = self.c = None


@pytest.fixture
def ur(emulator, host):
    conn = Rtde(host)
    yield conn
    conn.release()


def hardware_arm_section(host: str) -> dict[str, Any]:
    """configs/hardware.yaml's real.arm section with the host replaced by ``host``."""
    config = yaml.safe_load((REPO_ROOT / "configs" / "hardware.yaml").read_text(encoding="utf-8"))
    section = dict(config["real"]["arm"])
    section["host"] = host  # never the cell's own address
    section["rtde"] = "ur_rtde"
    section["stale_after_s"] = 0.3  # hardware.yaml: 0.1 s; tests share two loaded cores
    return section


@pytest.fixture
def arm(emulator, host):
    driver = UR5eArm(UR5eConfig.parse(hardware_arm_section(host)), now=time.monotonic)
    driver.connect()
    yield driver
    driver.close()


def at_rest(r, dwell_s: float = 0.15, tol: float = 1e-9) -> bool:
    """No joint moves over ``dwell_s`` (after a few cycles for the stream to catch up)."""
    time.sleep(0.02)
    before = r.getActualQ()
    time.sleep(dwell_s)
    return max(abs(a - b) for a, b in zip(before, r.getActualQ(), strict=True)) < tol


# ----------------------------------------------------------------------------- required


def test_real_ur_rtde_drives_the_cli_emulator(emulator, host):
    """The real rtde_control / rtde_receive against ``python -m drivers.emulators ur``."""
    assert emulator.command[1:6] == ["-m", "drivers.emulators", "ur", "--host", host]
    assert emulator.ready_line.startswith(f"ready {host} ")
    conn = Rtde(host)
    r, c = conn.r, conn.c
    try:
        # A synchronous moveL of 50 mm along z.
        start = r.getActualTCPPose()
        target = list(start)
        target[2] += 0.050
        assert c.moveL(target, 0.25, 1.2) is True
        # (the receive stream may trail the control stream by a cycle or two)
        assert eventually(lambda: abs(r.getActualTCPPose()[2] - target[2]) < 1e-5)
        end = r.getActualTCPPose()
        assert end[2] - start[2] == pytest.approx(0.050, abs=1e-4)
        assert max(abs(end[i] - start[i]) for i in (0, 1)) < 1e-4

        # An asynchronous moveJ, stopped halfway: it stops short and stays put.
        q0 = r.getActualQ()
        goal = list(q0)
        goal[0] += 0.6
        assert c.moveJ(goal, 0.5, 1.0, True) is True
        status = c.getAsyncOperationProgressEx()
        assert status.isAsyncOperationRunning() and status.progress() == 0
        assert eventually(lambda: r.getActualQ()[0] - q0[0] >= 0.3, 5.0)
        c.stopJ(2.0)
        assert not c.getAsyncOperationProgressEx().isAsyncOperationRunning()
        assert at_rest(r)
        stopped = r.getActualQ()[0] - q0[0]
        assert 0.3 <= stopped <= 0.55  # 0.3 (or later, under load) + braking 0.5^2 / (2 * 2)
        time.sleep(0.2)
        assert r.getActualQ()[0] - q0[0] == pytest.approx(stopped, abs=1e-9)

        # ur_rtde's pose agrees with the emulated arm's own state.
        state = emulator.state()
        assert state["mode"] == "idle"
        pose = r.getActualTCPPose()
        assert math.dist(pose[:3], state["tcp_pose"][:3]) < 1e-4
        assert kin.pose_error(kin.pose_to_matrix(pose), kin.pose_to_matrix(state["tcp_pose"]))[
            3:] == pytest.approx([0.0] * 3, abs=1e-6)
    finally:
        r = c = None
        conn.release()


# ----------------------------------------------------------------------------- ur_rtde


def test_receive_recipes_default_custom_and_unknown(emulator, host):
    full = rtde_receive.RTDEReceiveInterface(host)  # the 58-name default recipe
    few = rtde_receive.RTDEReceiveInterface(host, 100.0, ["timestamp", "actual_q"])
    try:
        assert len(full.getActualQ()) == 6 and full.getRobotMode() == 7
        assert full.getSafetyStatusBits() == 1 and full.getActualTCPForce() == [0.0] * 6
        assert full.getActualToolAccelerometer() == pytest.approx([0.0, 0.0, 9.81])
        with pytest.raises(RuntimeError, match="not found"):
            rtde_receive.RTDEReceiveInterface(host, -1.0, ["timestamp", "no_such_field"])
        t0 = few.getTimestamp()
        time.sleep(0.2)
        assert few.getTimestamp() - t0 == pytest.approx(0.2, abs=0.05)  # 100 Hz stream
    finally:
        release(full, few)


def test_speedl_then_stopl_and_speedj_then_stopj(emulator, ur):
    r, c = ur.r, ur.c
    z0 = r.getActualTCPPose()[2]
    assert c.speedL([0.0, 0.0, 0.05, 0.0, 0.0, 0.0], 0.5, 0.0) is True
    time.sleep(0.3)
    assert r.getActualTCPSpeed()[2] == pytest.approx(0.05, abs=1e-3)
    c.stopL(1.0)
    assert at_rest(r)
    assert 0.005 < r.getActualTCPPose()[2] - z0 < 0.06
    assert r.getActualTCPSpeed() == pytest.approx([0.0] * 6, abs=1e-9)
    assert emulator.state()["mode"] == "idle"

    q0 = r.getActualQ()[5]
    assert c.speedJ([0.0, 0.0, 0.0, 0.0, 0.0, 0.4], 2.0, 0.0) is True
    time.sleep(0.25)
    assert r.getActualQd()[5] == pytest.approx(0.4, abs=1e-6)
    c.stopJ(4.0)
    assert at_rest(r)
    assert 0.05 < r.getActualQ()[5] - q0 < 0.3

    assert c.speedJ([0.0, 0.0, 0.0, 0.0, 0.0, -0.4], 2.0, 0.0) is True
    time.sleep(0.1)
    assert c.speedStop(4.0) is True  # speedStop blocks until at rest
    assert at_rest(r)


def test_servol_follows_a_dense_trajectory(emulator, ur):
    r, c = ur.r, ur.c
    start = r.getActualTCPPose()
    dt = 0.002
    for i in range(1, 151):  # 10 mm along y in 0.3 s
        t0 = c.initPeriod()
        pose = list(start)
        pose[1] += 0.010 * i / 150
        assert c.servoL(pose, 0.5, 0.5, dt, 0.1, 300) is True
        c.waitPeriod(t0)
    time.sleep(0.05)
    assert r.getActualTCPPose()[1] - start[1] == pytest.approx(0.010, abs=1e-4)
    assert c.servoStop(10.0) is True
    assert emulator.state()["mode"] == "idle"


def test_move_paths_run_their_waypoints(emulator, ur):
    r, c = ur.r, ur.c
    p0 = r.getActualTCPPose()
    p1 = list(p0)
    p1[0] += 0.02
    p2 = list(p1)
    p2[1] += 0.02
    # ur_rtde re-uploads the script with the waypoints injected, then sends movePath (45).
    assert c.moveL([[*p1, 0.25, 1.2, 0.0], [*p2, 0.25, 1.2, 0.0]], False) is True
    assert eventually(lambda: math.dist(r.getActualTCPPose()[:3], p2[:3]) < 1e-4)

    q0 = r.getActualQ()
    q1 = list(q0)
    q1[0] += 0.15
    q2 = list(q1)
    q2[5] += 0.15
    assert c.moveJ([[*q1, 0.5, 2.0, 0.0], [*q2, 0.5, 2.0, 0.0]], True) is True
    seen = set()
    deadline = time.monotonic() + 5.0
    while c.getAsyncOperationProgressEx().isAsyncOperationRunning() and time.monotonic() < deadline:
        seen.add(c.getAsyncOperationProgress())  # the waypoint being run
        time.sleep(0.01)
    assert seen == {0, 1}
    assert c.getAsyncOperationProgress() < 0  # finished
    assert r.getActualQ() == pytest.approx(q2, abs=1e-5)


def test_speed_limit_refused_by_ur_rtde_and_the_driver(emulator, ur, host):
    pose = ur.r.getActualTCPPose()
    with pytest.raises(ValueError, match="not within"):
        ur.c.moveL(pose, 3.5, 1.2)  # ur_rtde's own check: tool speed 0..3 m/s
    with pytest.raises(ValueError, match="not within"):
        ur.c.moveJ(ur.r.getActualQ(), 3.5, 1.4)  # joint speed 0..3.14 rad/s
    driver = UR5eArm(UR5eConfig.parse(hardware_arm_section(host)), now=time.monotonic)
    with pytest.raises(SafetyLimitError):  # checked before any I/O
        driver.move_linear(Pose(*(v * 1000.0 for v in pose[:3]), 180.0, 0.0, 0.0), 3500.0, 1000.0)
    with pytest.raises(SafetyLimitError):
        driver.move_joint([0.0] * 6, 200.0, 100.0)
    assert emulator.state()["mode"] == "idle"
    assert ur.c.moveL(pose, 2.9, 1.2) is True  # within the range: accepted


def test_reconnect_after_a_lost_connection(emulator, ur):
    r, c = ur.r, ur.c
    emulator.fault("lose_connection")
    assert eventually(lambda: not r.isConnected(), 5.0)
    with pytest.raises(RuntimeError):
        rtde_receive.RTDEReceiveInterface(emulator.host)  # refused while lost
    emulator.fault("restore_connection")
    assert r.reconnect() is True
    assert c.reconnect() is True
    assert c.isProgramRunning()
    pose = r.getActualTCPPose()
    pose[0] += 0.01
    assert c.moveL(pose, 0.25, 1.2) is True
    assert eventually(lambda: abs(r.getActualTCPPose()[0] - pose[0]) < 1e-4)


def test_protective_stop_refuses_commands_until_unlocked(emulator, ur, host):
    r, c = ur.r, ur.c
    pose = r.getActualTCPPose()
    emulator.fault("protective_stop")
    assert eventually(r.isProtectiveStopped)
    assert r.getSafetyMode() == SafetyMode.PROTECTIVE_STOP and not r.isEmergencyStopped()
    assert r.getSafetyStatusBits() & 0b100
    assert c.moveL(pose, 0.25, 1.2) is False
    dash = dashboard_client.DashboardClient(host)
    dash.connect()
    try:
        assert dash.safetystatus() == "Safetystatus: PROTECTIVE_STOP"
        assert dash.programState().startswith("PAUSED")
        time.sleep(UNLOCK_DELAY_S + 0.1)
        dash.unlockProtectiveStop()  # raises unless "Protective stop releasing"
        dash.closeSafetyPopup()
        assert dash.safetymode() == "Safetymode: NORMAL"
        dash.play()  # resume the paused control script
        assert eventually(c.isProgramRunning)
        assert eventually(lambda: not r.isProtectiveStopped())  # the receive stream may trail
        pose[2] += 0.01
        assert c.moveL(pose, 0.25, 1.2) is True
    finally:
        dash.disconnect()


def test_emergency_stop_stops_the_script_and_powers_off(emulator, ur, host):
    r, c = ur.r, ur.c
    q = r.getActualQ()
    q[0] += 0.5
    assert c.moveJ(q, 1.0, 1.4, True) is True
    emulator.fault("emergency_stop")
    assert eventually(r.isEmergencyStopped)
    assert r.getSafetyMode() == SafetyMode.ROBOT_EMERGENCY_STOP
    assert eventually(lambda: not c.isProgramRunning())
    assert c.moveJ(q, 1.0, 1.4, False) is False
    assert at_rest(r)
    emulator.fault("release_emergency_stop")
    dash = dashboard_client.DashboardClient(host)
    dash.connect()
    try:
        assert dash.robotmode() == "Robotmode: POWER_OFF"
        dash.powerOn()
        dash.brakeRelease()
        assert eventually(lambda: r.getRobotMode() == 7)
    finally:
        dash.disconnect()
    assert c.reuploadScript() is True
    assert eventually(c.isProgramRunning)
    assert c.moveJ(q, 1.0, 1.4, False) is True


def test_stopped_script_and_reupload(emulator, ur):
    r, c = ur.r, ur.c
    emulator.fault("stop_script")
    assert eventually(lambda: not c.isProgramRunning())
    assert eventually(lambda: r.getRuntimeState() == RuntimeState.STOPPED)
    pose = r.getActualTCPPose()
    assert c.moveL(pose, 0.25, 1.2) is False
    assert c.reuploadScript() is True
    assert eventually(c.isProgramRunning)
    pose[1] -= 0.01
    assert c.moveL(pose, 0.25, 1.2) is True
    c.stopScript()  # 255: the script ends, runtime_state leaves 2
    assert not c.isProgramRunning()
    assert emulator.state()["runtime_state"] == RuntimeState.STOPPED


def test_manual_clock_moves_only_when_told(host):
    with EmulatorProcess(host, clock="manual") as proc:
        r = rtde_receive.RTDEReceiveInterface(host)
        try:
            time.sleep(0.1)
            assert r.getTimestamp() == 0.0  # the stream runs, controller time does not
            state = proc.advance_to(0.5)
            assert state["time_s"] == pytest.approx(0.5)
            assert eventually(lambda: r.getTimestamp() == pytest.approx(0.5))
            assert proc.request("step 0.25")["time_s"] == pytest.approx(0.75)
            with pytest.raises(RuntimeError, match="at most"):
                proc.request("step 5")
        finally:
            release(r)


def test_dashboard_answers(emulator, host):
    dash = dashboard_client.DashboardClient(host)
    dash.connect()
    try:
        assert dash.polyscopeVersion() == "5.15.0.0"
        assert dash.getSerialNumber().isdigit()
        assert dash.isInRemoteControl() is True
        assert dash.robotmode() == "Robotmode: RUNNING"
        assert dash.programState().startswith("STOPPED")
        assert dash.running() is False
        dash.stop()
        dash.closePopup()
        assert dash.getRobotModel() == "UR5"
        dash.loadURP("cell.urp")
        assert dash.getLoadedProgram() == "Loaded program: cell.urp"
        with pytest.raises(RuntimeError):
            dash.play()  # nothing to play: the emulator runs only uploaded control scripts
    finally:
        dash.disconnect()


# ----------------------------------------------------------------------------- driver


def test_driver_units_moves_and_async_stop(emulator, arm):
    # Units: the driver's mm / deg against ur_rtde's m / rad and the emulator's own state.
    pose = arm.tcp_pose()
    rtde_pose = arm._receive.getActualTCPPose()
    assert pose.as_list()[:3] == pytest.approx([v * 1000.0 for v in rtde_pose[:3]])
    assert pose.as_list()[3:] == pytest.approx([math.degrees(v) for v in rtde_pose[3:]])
    assert arm.joints_deg() == pytest.approx([math.degrees(v) for v in emulator.state()["q_rad"]])
    assert arm.safety_state() is SafetyState.NORMAL

    # move_linear: 20 mm in x at 100 mm/s (async, polled with is_moving).
    target = Pose(pose.x_mm + 20.0, *pose.as_list()[1:])
    arm.move_linear(target, 100.0, 500.0)
    assert arm.is_moving()
    assert eventually(lambda: not arm.is_moving(), 3.0)
    assert emulator.state()["tcp_pose"][0] == pytest.approx(rtde_pose[0] + 0.020, abs=1e-4)

    # move_joint, stopped on the way with stop(): it ends short of the goal.
    q = arm.joints_deg()
    goal = list(q)
    goal[0] += 30.0
    arm.move_joint(goal, 30.0, 60.0)
    assert eventually(lambda: arm.joints_deg()[0] - q[0] > 10.0, 3.0)
    arm.stop()
    assert eventually(lambda: not arm.is_moving(), 3.0)
    assert 10.0 < arm.joints_deg()[0] - q[0] < 29.0


def test_driver_raises_protective_stop_and_detects_frozen_data(emulator, arm):
    arm.tcp_pose()
    emulator.fault("freeze_data")
    time.sleep(0.05)  # packages already in flight arrive
    stamp = arm._receive.getTimestamp()
    time.sleep(0.1)
    assert arm._receive.getTimestamp() == stamp  # the receive interface's data stopped
    with contextlib.suppress(StaleSensorError):
        arm.tcp_pose()  # notes the last change of the timestamp
    time.sleep(arm.config.stale_after_s + 0.05)
    with pytest.raises(StaleSensorError):
        arm.tcp_pose()
    emulator.fault("unfreeze_data")
    assert eventually(lambda: _fresh(arm))

    emulator.fault("protective_stop")
    t0 = time.monotonic()
    assert eventually(lambda: arm.safety_state() is SafetyState.PROTECTIVE_STOP)
    with pytest.raises(ProtectiveStopError):
        arm.move_linear(arm.tcp_pose(), 50.0, 500.0)
    assert time.monotonic() - t0 < arm.config.connect_timeout_s


LOST_CONNECTION_SCRIPT = """
import json, os, sys, time
sys.path.insert(0, "tests")
from peers import eventually
from test_ur_emulator import _fresh_or_reconnecting, hardware_arm_section
from drivers.base import DeviceError, Pose
from drivers.emulators.ur.remote import EmulatorProcess
from drivers.ur5e.config import UR5eConfig
from drivers.ur5e.driver import UR5eArm

host = sys.argv[1]
emulator = EmulatorProcess(host).start()
arm = UR5eArm(UR5eConfig.parse(hardware_arm_section(host)), now=time.monotonic)
arm.connect()
cfg, out = arm.config, {}
pose = arm.tcp_pose()
emulator.fault("lose_connection")
t0, error = time.monotonic(), None
while error is None and time.monotonic() - t0 < 2 * cfg.connect_timeout_s:
    try:
        arm.tcp_pose()
    except DeviceError as exc:  # the typed error (no RuntimeError from ur_rtde)
        error = exc
    time.sleep(0.01)
out["error"] = type(error).__name__ if error else None
out["device"] = getattr(error, "device", None)
out["within_s"] = time.monotonic() - t0
out["timeout_s"] = cfg.connect_timeout_s
print(json.dumps(out), flush=True)
emulator.fault("restore_connection")
time.sleep(cfg.reconnect_interval_s)  # one reconnect try per interval
out["reconnected"] = eventually(lambda: _fresh_or_reconnecting(arm), 2 * cfg.connect_timeout_s)
target = Pose(pose.x_mm + 10.0, *pose.as_list()[1:])
arm.move_linear(target, 100.0, 500.0)
out["stopped"] = eventually(lambda: not arm.is_moving(), 3.0)
out["moved_mm"] = arm.tcp_pose().x_mm - pose.x_mm
print(json.dumps(out), flush=True)
emulator.close()
os._exit(0)  # ur_rtde's destructors after a lost controller may crash the process (see release())
"""


def test_driver_lost_connection_is_typed_in_time_and_the_reconnect_works(host):
    """In a child process of its own: ur_rtde interfaces that lived through a lost controller
    crashed the pytest process later, in another test, when they were destroyed."""
    import json

    try:
        done = subprocess.run([sys.executable, "-c", LOST_CONNECTION_SCRIPT, host], cwd=REPO_ROOT,
                              capture_output=True, text=True, timeout=90)
        stdout, stderr, code = done.stdout, done.stderr, done.returncode
    except subprocess.TimeoutExpired as exc:  # the child is killed; what it printed is kept
        stdout, stderr, code = _text(exc.stdout), _text(exc.stderr), None
    lines = [line for line in stdout.splitlines() if line.startswith("{")]  # ur_rtde prints too
    assert lines, stderr[-2000:]
    out = json.loads(lines[-1])
    assert out["error"] in ("DeviceDisconnectedError", "StaleSensorError") and out["device"] == "arm", out
    assert out["within_s"] < out["timeout_s"], out
    if code in (-signal.SIGSEGV, None) and len(lines) == 1:
        # Seen under CI's busy loops: ur_rtde 1.6.5's own background reconnect crashes the
        # process, or hangs it, after a lost controller, after the driver's typed error (above).
        pytest.xfail("ur_rtde 1.6.5 crashed or hung in its reconnect after the typed error")
    assert code == 0, stderr[-2000:]
    assert out["reconnected"] and out["stopped"] and out["moved_mm"] == pytest.approx(10.0, abs=0.1), out


def _text(output: bytes | str | None) -> str:
    return output.decode(errors="replace") if isinstance(output, bytes) else output or ""


def _fresh_or_reconnecting(arm: UR5eArm) -> bool:
    try:
        arm.tcp_pose()
        arm.is_moving()  # the control interface too
    except DeviceError:
        return False
    return True


def _fresh(arm: UR5eArm) -> bool:
    try:
        arm.tcp_pose()
    except StaleSensorError:
        return False
    return True


# ----------------------------------------------------------------------------- CLI


def _cli(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "drivers.emulators", "ur", *args],
                            cwd=REPO_ROOT, text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, stdin=subprocess.DEVNULL)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_cli_ready_line_and_clean_exit(host, sig):
    proc = _cli("--host", host)
    try:
        line = proc.stdout.readline()
        assert line == f"ready {host} rtde=30004 dashboard=29999 script=30003\n"
        with socket.create_connection((host, 29999), timeout=2.0) as s:
            assert s.makefile("rb").readline().startswith(b"Connected: Universal Robots")
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=5.0)
    finally:
        proc.kill()
    assert proc.returncode == 0
    assert out == "" and "Traceback" not in err
    assert ports_free(host, PORTS)


def test_cli_refuses_non_loopback_and_busy_ports(local, host):
    for bad in ("192.168.1.10", "localhost"):  # more addresses in the in-process test
        proc = _cli("--host", bad)
        out, err = proc.communicate(timeout=10.0)
        assert proc.returncode == 2 and out == ""
        assert err.count("\n") == 1 and "loopback" in err
    proc = _cli("--host", host)  # the in-process emulator holds this host's ports
    out, err = proc.communicate(timeout=10.0)
    assert proc.returncode == 2 and out == ""
    assert err.count("\n") == 1 and "cannot serve" in err


def test_emulator_refuses_non_loopback_hosts():
    for bad in ("192.168.1.10", "8.8.8.8", "::1", "", "127.0.0.300", "localhost"):
        with pytest.raises(ValueError, match="loopback"):
            UREmulator(bad)
        with pytest.raises(ValueError, match="loopback"):
            require_loopback(bad)
    assert require_loopback("127.0.0.1") == "127.0.0.1"
    assert require_loopback("127.5.6.7") == "127.5.6.7"


# ----------------------------------------------------------------------------- in-process


def _rtde_request(sock: socket.socket, kind: int, payload: bytes = b"") -> tuple[int, bytes]:
    sock.sendall(rc.encode_package(kind, payload))
    header = _recv_exact(sock, 3)
    size, got = struct.unpack(">HB", header)
    return got, _recv_exact(sock, size - 3)


def _recv_exact(sock: socket.socket, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError("closed")
        data += chunk
    return data


@pytest.fixture
def local(host):
    """An in-process emulator (for raw-socket tests only: no ur_rtde in this process)."""
    emu = UREmulator(host).start()
    yield emu
    emu.close()


def test_rtde_setup_replies_and_not_found(local, host):
    with socket.create_connection((host, 30004), timeout=2.0) as s:
        assert _rtde_request(s, rc.MessageType.REQUEST_PROTOCOL_VERSION, b"\x00\x02") == (86, b"\x01")
        kind, payload = _rtde_request(s, rc.MessageType.GET_URCONTROL_VERSION)
        assert struct.unpack(">IIII", payload) == (5, 15, 0, 0)
        kind, payload = _rtde_request(s, rc.MessageType.CONTROL_PACKAGE_SETUP_OUTPUTS,
                                      struct.pack(">d", 50.0) + b"timestamp,bogus,joint_mode,")
        assert payload[1:] == b"DOUBLE,NOT_FOUND,VECTOR6INT32"
        kind, payload = _rtde_request(s, rc.MessageType.CONTROL_PACKAGE_SETUP_OUTPUTS,
                                      struct.pack(">d", 50.0) + b"timestamp,runtime_state,")
        assert payload == b"\x02DOUBLE,UINT32"
        kind, payload = _rtde_request(s, rc.MessageType.CONTROL_PACKAGE_SETUP_INPUTS,
                                      b"input_int_register_0,input_double_register_3,")
        assert payload == b"\x01INT32,DOUBLE"
        assert _rtde_request(s, rc.MessageType.CONTROL_PACKAGE_START) == (83, b"\x01")
        size, kind = struct.unpack(">HB", _recv_exact(s, 3))
        assert kind == rc.MessageType.DATA_PACKAGE and size == 3 + 1 + 8 + 4
        recipe = rc.Recipe(2, ("timestamp", "runtime_state"), ("DOUBLE", "UINT32"))
        timestamp, runtime_state = recipe.decode(_recv_exact(s, size - 3))
        assert timestamp >= 0.0 and runtime_state == RuntimeState.STOPPED
        s.sendall(rc.encode_package(rc.MessageType.DATA_PACKAGE, b"\x01" + struct.pack(">id", 7, 1.5)))
        s.sendall(rc.encode_package(rc.MessageType.CONTROL_PACKAGE_PAUSE))
        while True:  # data packages already in flight, then the pause reply
            size, kind = struct.unpack(">HB", _recv_exact(s, 3))
            body = _recv_exact(s, size - 3)
            if kind != rc.MessageType.DATA_PACKAGE:
                break
        assert (kind, body) == (rc.MessageType.CONTROL_PACKAGE_PAUSE, b"\x01")
    assert local.sample().input_int[0] == 7 and local.sample().input_double[3] == 1.5


@pytest.mark.parametrize("port,data", [
    (30004, b"\x00\x01V"),  # size below the header
    (30004, rc.encode_package(rc.MessageType.DATA_PACKAGE, b"\x07\x00")),  # unknown recipe
    (30004, rc.encode_package(0x42)),  # unknown package type
    (30004, rc.encode_package(rc.MessageType.CONTROL_PACKAGE_SETUP_INPUTS,
                              b"input_int_register_0," * 300)),  # too many recipe fields
    (29999, b"x" * 5000),  # a dashboard line beyond the cap
    (30003, b"def rtde_control():\n" + b"#" * (1024 * 1024 + 10)),  # a script beyond 1 MiB
])
def test_malformed_input_closes_only_that_connection(local, host, port, data, caplog):
    with socket.create_connection((host, port), timeout=2.0) as s:
        if port == 29999:
            s.makefile("rb").readline()
        with contextlib.suppress(OSError):  # the server may close before all is sent
            s.sendall(data)
        s.settimeout(10.0)  # the server's close may come late on a loaded machine
        try:
            while s.recv(65536):
                pass  # the greeting, then EOF
        except ConnectionResetError:
            pass
    assert eventually(lambda: any("malformed" in rec.getMessage() for rec in caplog.records))
    with socket.create_connection((host, 30004), timeout=2.0) as s:  # still serving
        assert _rtde_request(s, rc.MessageType.REQUEST_PROTOCOL_VERSION, b"\x00\x02")[0] == 86


def test_close_joins_threads_within_a_second(host):
    emu = UREmulator(host).start()
    socks = [socket.create_connection((host, port), timeout=2.0) for port in PORTS]
    assert eventually(lambda: emu.connection_count() == 3)
    t0 = time.monotonic()
    emu.close()
    assert time.monotonic() - t0 < 1.0
    assert not [t for t in threading.enumerate() if t.name.startswith("ur-emu")]
    for s in socks:
        s.close()
    assert ports_free(host, PORTS)


def test_loopback_allocator_per_worker(monkeypatch):
    a = free_loopback_host(PORTS, worker="gw0")
    b = free_loopback_host(PORTS, worker="gw3")
    assert a != b and a.startswith("127.0.0.") and b.startswith("127.0.0.")
    assert 2 <= int(a.rsplit(".", 1)[1]) <= 254
    busy = UREmulator(free_loopback_host(PORTS)).start()
    try:
        assert not ports_free(busy.host, PORTS)
        for _ in range(5):
            assert free_loopback_host(PORTS) != busy.host
    finally:
        busy.close()


# ----------------------------------------------------------------------------- logic


class _Library:
    """Plays ur_rtde's side of the register protocol on a manually stepped controller."""

    def __init__(self) -> None:
        self.ctl = URController()
        self.ctl.upload_script("def rtde_control():\n# int register offset\n0\nend\n")
        self.ctl.step()

    def send(self, cmd: int, doubles: list[float] = (), ints: list[int] = ()) -> None:
        names = (["input_int_register_0"]
                 + [f"input_double_register_{i}" for i in range(len(doubles))]
                 + [f"input_int_register_{i + 1}" for i in range(len(ints))])
        self.ctl.write_inputs(names, [cmd, *doubles, *ints])

    def out(self, index: int) -> int:
        return self.ctl.sample().output_int[index]

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / 0.002)):
            self.ctl.step()


def test_control_script_handshake_and_async_word():
    lib = _Library()
    assert lib.ctl.runtime_state == RuntimeState.PLAYING and lib.out(0) == READY
    assert lib.out(2) & (1 << 15) == 0  # reset_async_progress: not running
    q = list(lib.ctl.arm.state().q_rad)
    q[0] += 0.2
    lib.send(Cmd.MOVEJ, [*q, 1.0, 2.0], [1])  # async
    lib.ctl.step()
    word = lib.out(2)
    assert lib.out(0) == DONE and word & (1 << 15) and word & 0x7FFF == 0
    op_id = word >> 24
    lib.send(Cmd.NONE)
    lib.ctl.step()
    assert lib.out(0) == READY
    lib.run(1.0)
    assert lib.out(2) & (1 << 15) == 0 and lib.out(2) >> 24 == op_id  # finished
    assert lib.ctl.arm.state().q_rad[0] == pytest.approx(q[0], abs=1e-12)

    q[0] -= 0.2
    lib.send(Cmd.MOVEJ, [*q, 1.0, 2.0], [0])  # sync: stays 1 until the motion ends
    lib.run(0.1)
    assert lib.out(0) == READY
    lib.run(1.0)
    assert lib.out(0) == DONE
    lib.send(Cmd.NONE)  # ur_rtde clears after each command
    lib.ctl.step()
    lib.send(Cmd.STOP_SCRIPT)
    lib.ctl.step()
    assert lib.ctl.runtime_state == RuntimeState.STOPPED


def test_moves_outside_the_joint_ranges_stop_the_program():
    lib = _Library()
    q = list(lib.ctl.arm.state().q_rad)
    q[2] = math.radians(200.0)  # the elbow is limited to +-180 deg
    lib.send(Cmd.MOVEJ, [*q, 1.0, 2.0], [0])
    lib.ctl.step()
    assert lib.ctl.runtime_state == RuntimeState.STOPPED
    assert "joint ranges" in lib.ctl.stop_reason


def test_kinematics_match_the_sim_and_invert():
    q = [0.3, -1.2, 1.5, -1.9, -1.57, 0.2]
    ours = kin.forward_pose(q, kin.pose_to_matrix([0, 0, 0.21, 0, 0, 0]))
    sim = ur5e_tcp_pose([math.degrees(v) for v in q], tool_length_mm=210.0)
    assert [v * 1000 for v in ours[:3]] == pytest.approx(sim.as_list()[:3], abs=1e-6)
    assert [math.degrees(v) for v in ours[3:]] == pytest.approx(sim.as_list()[3:], abs=1e-6)
    near = np.add(q, 0.05)
    solved = kin.inverse(kin.pose_to_matrix(ours), near,
                         kin.pose_to_matrix([0, 0, 0.21, 0, 0, 0]))
    assert solved == pytest.approx(q, abs=1e-7)


def test_arm_profiles_run_at_the_commanded_speed():
    model = UR5eArmModel()
    start = np.array(model.state().tcp_pose)
    target = start.copy()
    target[0] += 0.1
    model.command(MoveL(target, 0.2, 1.0))
    xs = []
    while model.state().mode != "idle":
        model.step(0.002)
        xs.append(model.state().tcp_pose[0])
    speeds = np.diff(xs) / 0.002
    assert np.all(speeds >= -1e-9)  # monotone
    assert speeds.max() == pytest.approx(0.2, rel=1e-3)  # cruises at the commanded speed
    assert len(xs) * 0.002 == pytest.approx(0.1 / 0.2 + 0.2 / 1.0, abs=0.02)
    assert model.state().tcp_pose[0] == pytest.approx(target[0], abs=1e-9)

    q0 = model.state().q_rad
    goal = list(q0)
    goal[1] += 1.0
    model.command(MoveJ(goal, 1.0, 2.0))
    for _ in range(250):
        model.step(0.002)
    assert model.state().qd_rad_s[1] == pytest.approx(1.0, rel=1e-6)
    model.command(Stop(4.0))
    while model.state().mode != "idle":
        model.step(0.002)
    assert model.state().q_rad[1] - q0[1] < 1.0  # stopped short
    with pytest.raises(MotionRejectedError):
        model.command(MoveJ([0.0, 0.0, 4.0, 0.0, 0.0, 0.0], 1.0, 1.0))
    assert pytest.approx(math.pi) == MAX_JOINT_SPEED_RAD_S


def test_time_advances_only_through_step_without_the_realtime_clock(host):
    emu = UREmulator(host, realtime=False)
    emu.advance_to(0.1)
    assert emu.sample().timestamp_s == pytest.approx(0.1)
    emu.step(0.002)
    assert emu.sample().timestamp_s == pytest.approx(0.102)
    assert Path(kin.__file__).is_relative_to(REPO_ROOT)  # this worktree's code
