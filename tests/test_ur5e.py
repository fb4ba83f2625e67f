"""UR5e driver: unit conversions, and the driver against the ur_rtde stand-in."""

from __future__ import annotations

import inspect
import math
import threading
import time

import pytest
from peers import Clock
from scipy.spatial.transform import Rotation

from drivers.base import (
    DeviceDisconnectedError,
    DeviceTimeoutError,
    EmergencyStopError,
    Pose,
    ProtectiveStopError,
    SafetyLimitError,
    SafetyState,
    StaleSensorError,
)
from drivers.fakes import ur_rtde_standin as standin
from drivers.ur5e import conversions as cv
from drivers.ur5e.config import UR5eConfig
from drivers.ur5e.driver import ArmCommandRefusedError, UR5eArm

HOST = "127.0.0.1"


@pytest.fixture
def controller():
    ctl = standin.FakeURController(tcp_pose=(-0.3, -0.4, 0.3, math.pi, 0.0, 0.0))
    ctl.serve(HOST)
    yield ctl
    ctl.shutdown()


@pytest.fixture
def clock():
    return Clock()


@pytest.fixture
def arm(controller, clock):
    driver = UR5eArm(UR5eConfig.parse({"host": HOST, "rtde": "standin",
                                              "connect_timeout_s": 1.0}), now=clock)
    driver.connect()
    yield driver
    driver.close()


def advance(controller, clock, seconds, dt=0.01):
    for _ in range(round(seconds / dt)):
        controller.step(dt)
        clock.t += dt


# ----------------------------------------------------------------------------- conversions


@pytest.mark.parametrize("pose", [
    Pose(-300.0, -400.0, 300.0, 180.0, 0.0, 0.0),
    Pose(123.4, -56.7, 8.9, 0.0, 0.0, 0.0),
    Pose(0.0, 0.0, 0.0, -179.999, 0.001, 0.0),
    Pose(1.0, 2.0, 3.0, 127.27, 127.27, 0.0),  # |r| = 180 deg about a diagonal axis
])
def test_pose_round_trips_both_ways(pose):
    rtde = cv.pose_to_rtde(pose)
    assert cv.pose_from_rtde(rtde) == pytest.approx(pose, abs=1e-9)
    assert cv.pose_to_rtde(cv.pose_from_rtde(rtde)) == pytest.approx(rtde, abs=1e-12)


def test_pose_units_are_metres_and_radians():
    rtde = cv.pose_to_rtde(Pose(-300.0, -400.0, 300.0, 180.0, 0.0, 90.0))
    assert rtde == pytest.approx([-0.3, -0.4, 0.3, math.pi, 0.0, math.pi / 2])
    assert cv.pose_from_rtde([0.1, 0.2, 0.3, math.pi, 0.0, 0.0]) == pytest.approx(
        Pose(100.0, 200.0, 300.0, 180.0, 0.0, 0.0))


@pytest.mark.parametrize("eps", [0.0, 1e-6, 1e-3])
def test_rotation_vectors_near_pi(eps):
    # UR reports (pi - e) n or -(pi - e) n for nearly the same orientation: after conversion
    # both must still describe rotations 2e apart, and each must survive the round trip.
    a = cv.pose_from_rtde([0, 0, 0, math.pi - eps, 0, 0])
    b = cv.pose_from_rtde([0, 0, 0, -(math.pi - eps), 0, 0])
    assert a.rx_deg == pytest.approx(180.0 - math.degrees(eps))
    assert cv.orientation_error_deg(a, b) == pytest.approx(math.degrees(2 * eps), abs=1e-6)
    for pose in (a, b):
        back = cv.pose_to_rtde(pose)[3:]
        original = Rotation.from_rotvec([math.copysign(math.pi - eps, pose.rx_deg), 0, 0])
        assert (Rotation.from_rotvec(back).inv() * original).magnitude() == pytest.approx(
            0.0, abs=1e-9)


def test_orientation_error_and_joints():
    down = Pose(0, 0, 0, 180.0, 0.0, 0.0)
    tilted = Pose(0, 0, 0, 0.0, 180.0, 0.0)
    assert cv.orientation_error_deg(down, tilted) == pytest.approx(180.0)
    assert cv.orientation_error_deg(down, down) == pytest.approx(0.0)
    assert cv.position_error_mm(Pose(0, 0, 0, 0, 0, 0), Pose(3, 4, 0, 0, 0, 0)) == 5.0
    q = [0.0, -90.0, 90.0, -90.0, -90.0, 45.0]
    assert cv.joints_from_rtde(cv.joints_to_rtde(q)) == pytest.approx(q)
    assert cv.joints_to_rtde(q)[1] == pytest.approx(-math.pi / 2)
    with pytest.raises(ValueError, match="6"):
        cv.pose_from_rtde([0.0] * 5)
    with pytest.raises(ValueError, match="non-finite"):
        cv.pose_from_rtde([0.0, 0.0, float("nan"), 0.0, 0.0, 0.0])


# ----------------------------------------------------------------------------- stand-in


def test_standin_keeps_ur_rtde_signatures():
    rtde_control = pytest.importorskip("rtde_control")
    rtde_receive = pytest.importorskip("rtde_receive")
    real_init = rtde_control.RTDEControlInterface.__init__.__doc__
    assert "hostname: str, frequency: float = -1.0" in real_init
    fake = inspect.signature(standin.RTDEControlInterface.__init__)
    assert list(fake.parameters)[1:] == ["hostname", "frequency", "flags", "ur_cap_port",
                                         "rt_priority"]
    fake = inspect.signature(standin.RTDEReceiveInterface.__init__)
    assert list(fake.parameters)[1:] == ["hostname", "frequency", "variables", "verbose",
                                         "use_upper_range_registers", "rt_priority"]
    for cls, real in ((standin.RTDEControlInterface, rtde_control.RTDEControlInterface),
                      (standin.RTDEReceiveInterface, rtde_receive.RTDEReceiveInterface)):
        for name in [n for n in vars(cls) if not n.startswith("_")]:
            assert hasattr(real, name), f"{cls.__name__}.{name} is not in ur_rtde"
    assert inspect.signature(standin.RTDEControlInterface.moveL).parameters[
        "asynchronous"].default is False


def test_standin_refuses_like_ur_rtde(controller):
    control = standin.RTDEControlInterface(HOST)
    with pytest.raises(ValueError):
        control.moveL([0.0] * 6, 5.0, 1.0)  # tool speed above 3 m/s
    controller.trigger_protective_stop()
    assert control.moveL([0.0] * 6, 0.1, 1.0, True) is False
    with pytest.raises(RuntimeError, match="Could not connect"):
        standin.RTDEReceiveInterface("127.0.0.2")


# ----------------------------------------------------------------------------- driver


def test_connect_reads_pose_in_our_units(arm):
    assert arm.tcp_pose() == pytest.approx(Pose(-300.0, -400.0, 300.0, 180.0, 0.0, 0.0))
    assert arm.safety_state() is SafetyState.NORMAL
    assert not arm.is_moving()
    assert arm.describe()["robot_mode"] == standin.ROBOT_MODE_RUNNING


def test_move_linear_sends_metres_and_radians(arm, controller, clock):
    goal = Pose(-300.0, -400.0, 250.0, 180.0, 0.0, 0.0)
    arm.move_linear(goal, 100.0, 500.0)
    name, args = controller.calls[-1]
    assert name == "moveL"
    target, speed, accel, asynchronous = args
    assert target == pytest.approx([-0.3, -0.4, 0.25, math.pi, 0.0, 0.0])
    assert (speed, accel, asynchronous) == (pytest.approx(0.1), pytest.approx(0.5), True)
    assert arm.is_moving()
    advance(controller, clock, 1.0)
    assert not arm.is_moving()
    assert arm.tcp_pose() == pytest.approx(goal, abs=1e-6)


def test_move_joint_sends_radians(arm, controller):
    arm.move_joint([0.0, -90.0, 90.0, -90.0, -90.0, 180.0], 30.0, 60.0)
    name, (q, speed, accel, asynchronous) = controller.calls[-1]
    assert name == "moveJ" and asynchronous is True
    assert q == pytest.approx([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2,
                               math.pi])
    assert speed == pytest.approx(math.radians(30.0))
    assert accel == pytest.approx(math.radians(60.0))


def test_a_running_move_is_stopped_before_it_is_replaced(arm, controller, clock):
    arm.move_linear(Pose(-300.0, -400.0, 200.0, 180.0, 0.0, 0.0), 50.0, 500.0)
    advance(controller, clock, 0.1)
    arm.move_linear(Pose(-300.0, -400.0, 280.0, 180.0, 0.0, 0.0), 50.0, 500.0)
    assert [c[0] for c in controller.calls[-3:]] == ["moveL", "stopL", "moveL"]


def test_refused_move_is_a_typed_error(arm, controller):
    controller.refuse_commands = 1
    with pytest.raises(ArmCommandRefusedError, match="moveL returned False"):
        arm.move_linear(Pose(-300.0, -400.0, 250.0, 180.0, 0.0, 0.0), 50.0, 500.0)
    arm.move_linear(Pose(-300.0, -400.0, 250.0, 180.0, 0.0, 0.0), 50.0, 500.0)  # next one ok


def test_protective_and_emergency_stops(arm, controller):
    controller.trigger_protective_stop()
    assert arm.safety_state() is SafetyState.PROTECTIVE_STOP
    with pytest.raises(ProtectiveStopError):
        arm.move_linear(Pose(-300.0, -400.0, 250.0, 180.0, 0.0, 0.0), 50.0, 500.0)
    controller.unlock()
    controller.trigger_emergency_stop()
    assert arm.safety_state() is SafetyState.EMERGENCY_STOP
    with pytest.raises(EmergencyStopError):
        arm.move_joint([0.0] * 6, 10.0, 10.0)
    controller.unlock()
    assert arm.safety_state() is SafetyState.NORMAL


@pytest.mark.parametrize(("mode", "state"), [(1, SafetyState.NORMAL), (2, SafetyState.NORMAL),
                                             (5, SafetyState.PROTECTIVE_STOP),
                                             (7, SafetyState.EMERGENCY_STOP),
                                             (8, SafetyState.FAULT),
                                             (9, SafetyState.FAULT)])
def test_safety_modes_map_to_states(arm, controller, mode, state):
    controller.safety_mode = mode
    assert arm.safety_state() is state


@pytest.mark.parametrize("robot_mode", [3, 5, 6])
def test_robot_mode_other_than_running_is_a_fault(arm, controller, robot_mode):
    controller.set_modes(robot_mode=robot_mode)
    assert arm.safety_state() is SafetyState.FAULT
    assert f"robot_mode {robot_mode}" in arm.stop_detail()


def test_stopped_control_script_explains_the_refusal(arm, controller):
    controller.script_running = False
    with pytest.raises(ArmCommandRefusedError, match="control script is not running"):
        arm.move_linear(Pose(-300.0, -400.0, 250.0, 180.0, 0.0, 0.0), 50.0, 500.0)


@pytest.mark.parametrize(("speed", "accel"), [(0.0, 500.0), (5000.0, 500.0), (50.0, -1.0),
                                              (float("nan"), 500.0)])
def test_out_of_range_arguments_never_reach_ur_rtde(arm, controller, speed, accel):
    calls = len(controller.calls)
    with pytest.raises(SafetyLimitError):
        arm.move_linear(Pose(-300.0, -400.0, 250.0, 180.0, 0.0, 0.0), speed, accel)
    with pytest.raises(SafetyLimitError):
        arm.move_linear(Pose(-300.0, float("inf"), 250.0, 180.0, 0.0, 0.0), 50.0, 500.0)
    assert len(controller.calls) == calls


def test_stale_rtde_data_is_detected(arm, controller, clock):
    arm.tcp_pose()
    controller.frozen = True
    clock.t += 0.05
    arm.tcp_pose()  # within stale_after_s
    clock.t += 0.1
    with pytest.raises(StaleSensorError, match="not changed"):
        arm.tcp_pose()
    controller.frozen = False
    controller.step(0.002)
    arm.tcp_pose()


def test_lost_connection_reconnects_within_the_policy(arm, controller, clock):
    controller.drop_connection()
    with pytest.raises(DeviceDisconnectedError, match="could not reconnect"):
        arm.tcp_pose()
    with pytest.raises(DeviceDisconnectedError, match="lost the robot"):
        arm.tcp_pose()  # the next attempt waits reconnect_interval_s
    controller.connected = True
    clock.t += 1.0
    controller.step(0.002)
    assert arm.tcp_pose().z_mm == pytest.approx(300.0)


def test_connect_failures_are_typed(clock):
    arm = UR5eArm(UR5eConfig.parse({"host": HOST, "rtde": "standin"}), now=clock)
    with pytest.raises(DeviceDisconnectedError, match="Could not connect"):
        arm.connect()  # nothing serves 127.0.0.1


def test_hanging_constructor_times_out_within_the_deadline(clock):
    release = threading.Event()

    class Hanging:
        def __init__(self, *args: object, **kwargs: object) -> None:
            release.wait(5.0)

    arm = UR5eArm(UR5eConfig.parse({"host": HOST, "connect_timeout_s": 0.2}),
                  now=clock, interfaces=(Hanging, Hanging))
    start = time.monotonic()
    with pytest.raises(DeviceTimeoutError, match=r"within 0\.2 s"):
        arm.connect()
    assert 0.18 <= time.monotonic() - start < 0.7
    release.set()


def test_close_stops_the_script(arm, controller):
    arm.close()
    names = [c[0] for c in controller.calls]
    assert names[-3:] == ["stopL", "stopScript", "disconnect"]
    assert not controller.script_running
    with pytest.raises(DeviceDisconnectedError):
        arm.tcp_pose()


@pytest.mark.parametrize(("key", "value"), [("rtde", "mock"), ("frequency_hz", 1000),
                                            ("control_flags", ["FAST"]), ("hots", "x")])
def test_config_errors_name_the_key(key, value):
    with pytest.raises(ValueError, match=f"real.arm.{key}"):
        UR5eConfig.parse({"host": HOST, key: value}, "real.arm")
