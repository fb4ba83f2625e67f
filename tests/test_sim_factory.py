"""Backend factory and the Robot bundle: registry, safety wrapping, events, lifecycle."""

from __future__ import annotations

import sys
import types
from typing import Any

import pytest
from _configs import checked, empty_cell_config

from drivers import factory, make_robot
from drivers.base import (
    ConfigFieldError,
    DeviceDisconnectedError,
    DeviceError,
    Devices,
    Observation,
    Robot,
    SafetyLimitError,
)
from drivers.safety import SafeArm, SafeFingers, SafeGripper
from drivers.sim.devices import SimFingers, SimGripper
from drivers.sim.tactile import SimGelSight
from drivers.sim.world import SimWorld


@pytest.fixture
def config() -> dict[str, Any]:
    """The simulated cell with an empty bin and no card, which a test may change."""
    return empty_cell_config()


@pytest.fixture
def registry():
    saved = dict(factory._BACKENDS)
    yield factory
    factory._BACKENDS.clear()
    factory._BACKENDS.update(saved)


def test_sim_backend_builds_a_guarded_robot(config):
    robot = make_robot(checked(config), now=lambda: 0.0)
    assert isinstance(robot, Robot)
    assert isinstance(robot.arm, SafeArm)
    assert isinstance(robot.gripper, SafeGripper)
    assert isinstance(robot.fingers, SafeFingers)
    assert isinstance(robot.sim_world, SimWorld)
    assert {robot.arm.name, robot.gripper.name, robot.fingers.name, robot.tactile.name} == {
        "arm", "gripper", "fingers", "tactile"}


def test_refused_command_never_reaches_the_sim(config):
    robot = make_robot(checked(config), now=lambda: 0.0)
    robot.connect()
    events: list[dict[str, Any]] = []
    robot.add_listener(events.append)
    with pytest.raises(SafetyLimitError):
        robot.gripper.move(90.0, 10.0)
    assert robot.sim_world.gripper.pending_goal is None
    robot.gripper.move(20.0, 10.0)
    assert robot.sim_world.gripper.pending_goal == (20.0, 10.0)
    assert [e["kind"] for e in events] == ["refused", "command"]


def test_step_advances_the_world_and_faults_reach_listeners(config):
    config["faults"] = [{"kind": "camera_stall", "at_s": 0.05}]
    robot = make_robot(checked(config), now=lambda: 0.0)
    events: list[dict[str, Any]] = []
    robot.add_listener(events.append)
    robot.connect()
    for _ in range(6):
        robot.step(1 / 60)
    assert robot.sim_world.time_s == pytest.approx(0.1)
    assert [e["fault"] for e in events if e["kind"] == "fault"] == ["camera_stall"]


def test_observe_gives_what_the_run_read_without_calling_a_device(config, monkeypatch):
    robot = make_robot(checked(config), now=lambda: 0.0)
    robot.connect()
    assert robot.observe() == Observation()
    robot.step(1 / 60)  # the safety layer watches: a gripper and a finger reading
    seen = robot.observe()
    assert seen.gripper is not None and seen.gripper.width_mm == robot.sim_world.gripper.width_mm
    assert seen.fingers is not None and seen.frame is None  # no one has read a frame yet
    frame = robot.tactile.latest()
    reads: list[str] = []
    for cls, method in ((SimGripper, "state"), (SimFingers, "state"), (SimGelSight, "latest")):
        original = getattr(cls, method)
        monkeypatch.setattr(cls, method, lambda self, _read=original: reads.append(self.name) or _read(self))
    again = robot.observe()
    assert again.frame is frame and again.gripper is seen.gripper and reads == []


def test_a_read_that_raises_leaves_no_reading_to_observe(config):
    config["faults"] = [{"kind": "finger_serial_timeout", "at_s": 0.05}]
    robot = make_robot(checked(config), now=lambda: 0.0)
    robot.connect()
    robot.step(1 / 60)
    assert robot.observe().fingers is not None
    with pytest.raises(DeviceError):
        for _ in range(6):
            robot.step(1 / 60)
    assert robot.observe().fingers is None and robot.observe().gripper is not None


def test_failing_listener_does_not_break_commands(config):
    robot = make_robot(checked(config), now=lambda: 0.0)
    robot.connect()
    seen: list[str] = []

    def broken(event: dict[str, Any]) -> None:
        raise RuntimeError("listener bug")

    robot.add_listener(broken)
    robot.add_listener(lambda e: seen.append(e["op"]))
    robot.gripper.move(20.0, 10.0)
    assert seen == ["move"]


@pytest.mark.parametrize(("backend", "says"), [
    ("simulated", "expected one of sim, real, emulated, got 'simulated'"),
    ("rael", "expected one of sim, real, emulated, got 'rael' (did you mean 'real'?)"),
    (3, "expected one of sim, real, emulated, got 3"),
])
def test_bad_backend_is_a_config_error(config, backend, says):
    config["backend"] = backend
    with pytest.raises(ConfigFieldError) as info:
        make_robot(checked(config), now=lambda: 0.0)
    assert info.value.key == "backend"
    assert says in info.value.message


def test_missing_backend_module_gives_a_clear_error(config, registry):
    registry._BACKENDS["ghost"] = "drivers.ghost_backend_that_does_not_exist"
    config["backend"] = "ghost"
    with pytest.raises(ConfigFieldError) as info:
        make_robot(checked(config), now=lambda: 0.0)
    assert info.value.key == "backend"
    assert "not available" in info.value.message
    assert "drivers.ghost_backend_that_does_not_exist" in info.value.message


def test_backend_is_imported_only_when_chosen(config, registry, monkeypatch):
    calls: list[Any] = []
    sim_world_module = sys.modules["drivers.sim"]

    def build_devices(cfg: Any, *, now: Any) -> Devices:
        calls.append(now)
        return sim_world_module.build_devices(cfg, now=now)

    module = types.ModuleType("fake_backend_for_test")
    module.build_devices = build_devices  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "fake_backend_for_test", module)
    registry._BACKENDS["fake"] = "fake_backend_for_test"
    config["backend"] = "fake"

    def clock() -> float:
        return 1.5

    robot = make_robot(checked(config), now=clock)
    assert calls == [clock]
    assert isinstance(robot.gripper, SafeGripper)


def test_bad_pose_in_config_is_reported_before_building(config):
    config["poses"]["home"] = [0.0, 0.0, 300.0, 180.0, 0.0]
    with pytest.raises(ConfigFieldError) as info:
        make_robot(checked(config), now=lambda: 0.0)
    assert info.value.key == "poses.home"


def test_connect_rolls_back_when_a_device_fails(config, monkeypatch):
    robot = make_robot(checked(config), now=lambda: 0.0)
    world = robot.sim_world
    closed: list[str] = []
    for device in robot.devices:
        original = device.close

        def spy(original=original, name=device.name) -> None:
            closed.append(name)
            original()

        monkeypatch.setattr(device, "close", spy)

    def refuse() -> None:
        raise DeviceDisconnectedError("fingers", "no such port")

    monkeypatch.setattr(robot.fingers, "connect", refuse)
    with pytest.raises(DeviceDisconnectedError):
        robot.connect()
    assert set(closed) == {"arm", "gripper", "fingers", "tactile"}
    with pytest.raises(DeviceDisconnectedError):
        robot.gripper.state()
    assert world.time_s == 0.0


def test_safe_stop_stops_everything_and_never_raises(config):
    robot = make_robot(checked(config), now=lambda: 0.0)
    robot.connect()
    home = robot.arm.tcp_pose()
    robot.arm.move_linear(home._replace(z_mm=100.0), 100.0, 500.0)
    robot.gripper.move(0.0, 50.0)
    robot.fingers.set_targets(left_mm=30.0, right_deg=40.0)
    robot.step(0.3)
    robot.safe_stop()
    robot.step(1.0)
    assert not robot.arm.is_moving()
    assert not robot.fingers.is_moving()
    width = robot.gripper.state().width_mm
    robot.step(0.5)
    assert robot.gripper.state().width_mm == width
    robot.close()
    robot.safe_stop()  # devices closed: logged, not raised


def test_step_is_a_no_op_without_a_world():
    class Dummy:
        pass

    robot = Robot(Dummy(), Dummy(), Dummy(), Dummy())  # type: ignore[arg-type]
    robot.step(0.1)
