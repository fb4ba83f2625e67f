"""The simulated world: WSG sample-and-hold with lag, arm profile, fingers, cell, scene objects."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from _configs import checked, empty_cell_config

from bt_gripper.sections import Field, Number
from drivers.base import (
    ConfigFieldError,
    DeviceDisconnectedError,
    GraspState,
    Pose,
    ProtectiveStopError,
    SafetyState,
)
from drivers.sim import build_devices
from drivers.sim.kinematics import ur5e_tcp_pose
from drivers.sim.scene import SceneObject
from drivers.sim.scene_types import SceneItem, object_types, register_object_type
from drivers.sim.world import SimWorld


@pytest.fixture
def config() -> dict[str, Any]:
    """The simulated cell with an empty bin and no card, which a test may change."""
    return empty_cell_config()


def make(config: dict[str, Any]):
    devices = build_devices(checked(config), now=lambda: 0.0)
    for d in (devices.arm, devices.gripper, devices.fingers, devices.tactile):
        d.connect()
    return devices, devices.sim_world


def run(world: SimWorld, seconds: float, dt_s: float = 1e-3) -> None:
    for _ in range(round(seconds / dt_s)):
        world.step(dt_s)


# --------------------------------------------------------------------------- WSG model


def test_wsg_goal_waits_for_the_next_command_instant(config):
    devices, world = make(config)
    run(world, 0.005)  # the instant at t=0 has passed
    devices.gripper.move(40.0, 400.0)
    start = devices.gripper.state().width_mm
    run(world, 0.034)  # t = 0.039 s: still before the 25 Hz instant at 0.040 s
    assert devices.gripper.state().width_mm == start
    run(world, 0.003)
    assert devices.gripper.state().width_mm < start


def test_wsg_applies_only_the_latest_goal_at_each_instant(config):
    devices, world = make(config)
    run(world, 0.001)
    devices.gripper.move(10.0, 400.0)  # superseded before the next instant
    run(world, 0.010)
    devices.gripper.move(65.0, 400.0)
    run(world, 0.5)
    assert devices.gripper.state().width_mm == pytest.approx(65.0, abs=1e-3)
    assert world.gripper.samples == math.floor(0.511 * 25) + 1  # instants 0, 0.04, ... 0.48


@pytest.mark.parametrize("rate_hz", [10.0, 25.0, 30.0])
def test_wsg_command_rate_is_configurable(config, rate_hz):
    config["sim"]["gripper"]["command_rate_hz"] = rate_hz
    devices, world = make(config)
    run(world, 0.002)
    devices.gripper.move(30.0, 400.0)
    period = 1.0 / rate_hz
    run(world, period - 0.004)
    assert devices.gripper.state().width_mm == 60.0
    run(world, 0.006)
    assert devices.gripper.state().width_mm < 60.0


def test_wsg_follows_with_first_order_lag(config):
    config["sim"]["gripper"]["lag_s"] = 0.05
    devices, world = make(config)
    devices.gripper.move(50.0, 400.0)  # sampled at t=0; 10 mm step stays below the speed limit
    run(world, 0.05)
    # One time constant: 1/e of the error is left (speed limit not reached: 200 mm/s < 400).
    assert devices.gripper.state().width_mm == pytest.approx(50.0 + 10.0 / math.e, abs=0.02)
    run(world, 0.10)
    assert devices.gripper.state().width_mm == pytest.approx(50.0 + 10.0 * math.exp(-3), abs=0.02)


def test_wsg_speed_is_limited_to_the_commanded_speed(config):
    devices, world = make(config)
    devices.gripper.move(20.0, 25.0)
    run(world, 0.4)
    state = devices.gripper.state()
    assert state.width_mm == pytest.approx(60.0 - 25.0 * 0.4, abs=1e-6)
    assert state.speed_mm_s == pytest.approx(-25.0, abs=1e-6)
    assert state.grasp_state is GraspState.POSITIONING


def test_wsg_stop_holds_the_current_width(config):
    devices, world = make(config)
    devices.gripper.move(0.0, 100.0)
    run(world, 0.1)
    devices.gripper.stop()
    held = devices.gripper.state().width_mm
    run(world, 0.3)
    assert devices.gripper.state().width_mm == pytest.approx(held, abs=1e-9)
    assert devices.gripper.state().grasp_state is GraspState.IDLE


def test_wsg_stops_on_a_squeezed_sphere_at_its_force_limit(config):
    config["sim"]["scene"] = [{"type": "sphere", "radius_mm": 8.0}]
    devices, world = make(config)
    devices.gripper.move(0.0, 100.0)
    run(world, 1.5, dt_s=1 / 60)
    state = devices.gripper.state()
    assert state.force_n == pytest.approx(config["sim"]["gripper"]["grasp_force_n"], rel=1e-3)
    assert 13.0 < state.width_mm < 16.0
    assert state.grasp_state is GraspState.HOLDING


def test_gripper_refuses_calls_before_connect(config):
    devices = build_devices(checked(config), now=lambda: 0.0)
    with pytest.raises(DeviceDisconnectedError) as info:
        devices.gripper.move(10.0, 10.0)
    assert info.value.device == "gripper"


# --------------------------------------------------------------------------- arm model


def _trace(world: SimWorld, dt_s: float, max_s: float) -> np.ndarray:
    xs = [world.arm.pose[:3]]
    for _ in range(round(max_s / dt_s)):
        world.step(dt_s)
        xs.append(world.arm.pose[:3])
        if not world.arm.moving:
            break
    return np.array(xs)


@pytest.mark.parametrize(("speed", "accel"), [(100.0, 500.0), (250.0, 1200.0), (20.0, 50.0)])
def test_arm_linear_move_respects_speed_and_accel(config, speed, accel):
    devices, world = make(config)
    goal = Pose(-200.0, -450.0, 150.0, 180.0, 0.0, 0.0)
    devices.arm.move_linear(goal, speed, accel)
    dt = 1e-3
    xs = _trace(world, dt, 10.0)
    v = np.linalg.norm(np.diff(xs, axis=0), axis=1) / dt
    assert v.max() <= speed + 1e-6
    assert v.max() >= 0.99 * min(speed, v.max())  # reached cruise or the triangle peak
    assert np.abs(np.diff(v[:-1])).max() / dt <= accel * 1.01
    assert not devices.arm.is_moving()
    assert devices.arm.tcp_pose() == goal


def test_arm_move_duration_matches_trapezoid(config):
    devices, world = make(config)
    start = devices.arm.tcp_pose()
    devices.arm.move_linear(start._replace(z_mm=start.z_mm - 100.0), 100.0, 500.0)
    steps = 0
    while devices.arm.is_moving():
        world.step(1e-3)
        steps += 1
    # 100 mm at 100 mm/s with 0.2 s ramps: 1.2 s.
    assert steps * 1e-3 == pytest.approx(1.2, abs=0.01)


def test_arm_redirect_mid_motion_is_smooth(config):
    devices, world = make(config)
    p0 = devices.arm.tcp_pose()
    devices.arm.move_linear(p0._replace(x_mm=p0.x_mm + 100), 100.0, 500.0)
    run(world, 0.5)
    goal = p0._replace(y_mm=p0.y_mm - 100)
    devices.arm.move_linear(goal, 100.0, 500.0)
    dt = 1e-3
    xs = _trace(world, dt, 10.0)
    v = np.diff(xs, axis=0) / dt
    accel = np.linalg.norm(np.diff(v, axis=0), axis=1) / dt
    assert accel[:-1].max() <= 500.0 * 1.01
    assert accel[-1] <= 2 * 500.0  # the last step lands on the goal with a small rest speed
    assert devices.arm.tcp_pose() == goal


def test_arm_stop_brakes_within_accel(config):
    devices, world = make(config)
    p0 = devices.arm.tcp_pose()
    devices.arm.move_linear(p0._replace(x_mm=p0.x_mm + 200), 200.0, 1000.0)
    run(world, 0.5)
    devices.arm.stop()
    x_stop = world.arm.pose[0]
    run(world, 0.5)
    assert not devices.arm.is_moving()
    # From 200 mm/s at 1000 mm/s^2 the arm needs 20 mm to stop.
    assert world.arm.pose[0] - x_stop == pytest.approx(20.0, abs=0.5)


def test_arm_joint_move_ends_at_forward_kinematics_pose(config):
    devices, world = make(config)
    q = [90.0, -100.0, 100.0, -90.0, -90.0, 0.0]
    devices.arm.move_joint(q, 30.0, 60.0)
    run(world, 20.0, dt_s=0.01)
    tool = config["sim"]["arm"]["tool_length_mm"]
    assert devices.arm.tcp_pose() == pytest.approx(ur5e_tcp_pose(q, tool))


def test_forward_kinematics_zero_pose_matches_published_dimensions():
    pose = ur5e_tcp_pose([0.0] * 6)
    assert (pose.x_mm, pose.y_mm, pose.z_mm) == pytest.approx((-817.2, -232.9, 62.8))


# --------------------------------------------------------------------------- cell


def test_driving_into_the_table_latches_a_protective_stop(config):
    devices, world = make(config)
    events: list[dict[str, Any]] = []
    world.subscribe(events.append)
    p0 = devices.arm.tcp_pose()
    devices.arm.move_linear(p0._replace(z_mm=-50.0), 200.0, 1000.0)  # raw sim: no safety layer
    run(world, 3.0, dt_s=1 / 60)
    assert devices.arm.safety_state() is SafetyState.PROTECTIVE_STOP
    assert not devices.arm.is_moving()
    z = devices.arm.tcp_pose().z_mm
    assert -2.0 - 200.0 / 60 <= z < -2.0
    assert [e["fault"] for e in events] == ["protective_stop"]
    assert "table" in events[0]["detail"]
    with pytest.raises(ProtectiveStopError):
        devices.arm.move_linear(p0, 100.0, 500.0)
    devices.arm.unlock_protective_stop()
    devices.arm.move_linear(p0, 100.0, 500.0)


def test_moving_sideways_through_the_bin_wall_is_a_collision(config):
    devices, world = make(config)
    bin_x, bin_y = config["sim"]["cell"]["bin"]["center_mm"]
    devices.arm.move_linear(Pose(bin_x + 120, bin_y, 20.0, 180, 0, 0), 250.0, 1200.0)
    run(world, 3.0, dt_s=1 / 60)
    assert devices.arm.safety_state() is SafetyState.NORMAL
    devices.arm.move_linear(Pose(bin_x, bin_y, 20.0, 180, 0, 0), 250.0, 1200.0)
    run(world, 3.0, dt_s=1 / 60)
    assert devices.arm.safety_state() is SafetyState.PROTECTIVE_STOP
    assert "wall" in world.arm.stop_reason


def test_descending_into_the_rice_from_above_is_allowed(config):
    devices, world = make(config)
    bin_x, bin_y = config["sim"]["cell"]["bin"]["center_mm"]
    devices.arm.move_linear(Pose(bin_x, bin_y, 100.0, 180, 0, 0), 250.0, 1200.0)
    run(world, 3.0, dt_s=1 / 60)
    devices.arm.move_linear(Pose(bin_x, bin_y, 12.0, 180, 0, 0), 50.0, 500.0)
    run(world, 3.0, dt_s=1 / 60)
    assert devices.arm.safety_state() is SafetyState.NORMAL
    rice = config["sim"]["cell"]["bin"]
    expected = rice["wall_mm"] + rice["rice_depth_mm"] - 12.0
    assert world.cell.rice_depth_mm(bin_x, bin_y, 12.0) == pytest.approx(expected)


# --------------------------------------------------------------------------- fingers


def test_finger_axes_move_at_the_parts_speeds_and_report_estimates(config):
    devices, world = make(config)
    devices.fingers.set_targets(left_mm=30.0, right_deg=-45.0)
    run(world, 0.1)
    state = devices.fingers.state()
    assert state.left_mm == pytest.approx(12.0 * 0.1)
    assert state.right_deg == pytest.approx(-26.0)
    assert state.left.target_extension_mm == 30.0 and state.right.target_angle_deg == -45.0
    assert state.right_mm == 0.0 and state.left_deg == 0.0
    assert not state.left.measured and not state.right.measured
    assert devices.fingers.is_moving()
    run(world, 2.5)
    assert devices.fingers.state().left_mm == 30.0
    assert not devices.fingers.is_moving()


# --------------------------------------------------------------------------- determinism


def test_same_seed_same_commands_give_identical_worlds(config):
    config["sim"]["scene"] = [{"type": "sphere", "radius_mm": 6.0}]
    config["faults"] = [{"kind": "black_frames", "probability": 0.5}]

    def session():
        devices, world = make(config)
        devices.gripper.move(5.0, 80.0)
        devices.fingers.set_targets(left_mm=5.0)
        frames = []
        for i in range(90):
            world.step(1 / 60)
            if i % 7 == 0:
                frames.append(devices.tactile.latest().image.tobytes())
        return devices.gripper.state(), frames

    assert session() == session()


# --------------------------------------------------------------------------- config, scene


@pytest.mark.parametrize(("path", "value", "key"), [
    (("sim", "gripper", "command_rate_hz"), 0, "sim.gripper.command_rate_hz"),
    (("sim", "gripper", "lagg_s"), 0.1, "sim.gripper.lagg_s"),
    (("sim", "tactile", "fps"), -25, "sim.tactile.fps"),
    (("sim", "cell", "bin", "size_mm"), [135, 112], "sim.cell.bin.size_mm"),
    (("sim", "arm", "start_pose"), "nowhere", "sim.arm.start_pose"),
    (("sim", "scene"), [{"type": "teapot"}], "sim.scene[0].type"),
    (("sim", "scene"), [{"type": "sphere", "radius_mm": -1}], "sim.scene[0].radius_mm"),
    (("sim", "object"), "teapot", "sim.object"),
    (("sim", "scene"), [{"type": "sphere", "radius_mm": 5, "colour": 1}], "sim.scene[0].colour"),
    (("seed",), -1, "seed"),
])
def test_bad_sim_config_names_the_key(config, path, value, key):
    node = config
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    with pytest.raises(ConfigFieldError) as info:
        build_devices(checked(config), now=lambda: 0.0)
    assert info.value.key == key


def test_unknown_scene_type_lists_the_known_types(config):
    config["sim"]["scene"] = [{"type": "teapot"}]
    with pytest.raises(ConfigFieldError) as info:
        build_devices(checked(config), now=lambda: 0.0)
    assert {"sphere", "ellipsoid", "box"} <= set(object_types())
    assert "sphere" in info.value.message


def test_object_option_adds_one_object_with_its_defaults(config):
    config["sim"]["object"] = "sphere"
    devices, world = make(config)
    (ball,) = world.objects
    assert ball.grip_width_mm == 16.0
    devices.gripper.move(0.0, 100.0)
    run(world, 1.0, dt_s=1 / 60)
    assert devices.gripper.state().grasp_state is GraspState.HOLDING


class _Pebble(SceneObject):
    """A test object: counts its steps and presses a fixed sphere once the clock passes 0.1 s."""

    def __init__(self, radius_mm: float) -> None:
        self.radius_mm = radius_mm
        self.steps = 0
        self.attached_to: SimWorld | None = None

    def attach(self, world: SimWorld) -> None:
        self.attached_to = world

    def step(self, world: SimWorld, dt_s: float) -> None:
        self.steps += 1

    def gel_source(self, world: SimWorld):
        if world.time_s < 0.1:
            return None
        from drivers.sim import contact

        return lambda: contact.sphere(self.radius_mm, 0.5, shape=world.sensor_shape,
                                      mm_per_px=world.mm_per_px)


class _PebbleItem(SceneItem):
    radius_mm: Number = Field(gt=0)


register_object_type("test_pebble", _PebbleItem)(lambda item: _Pebble(item.radius_mm))


def test_registered_scene_object_plugs_into_the_world(config):
    config["sim"]["scene"] = [{"type": "test_pebble", "radius_mm": 4.0}]
    _, world = make(config)
    (pebble,) = world.objects
    assert isinstance(pebble, _Pebble) and pebble.attached_to is world
    run(world, 0.05, dt_s=0.01)
    assert pebble.steps == 5
    assert not np.any(world.gel_height_mm() > 0)
    run(world, 0.06, dt_s=0.01)
    assert np.count_nonzero(world.gel_height_mm() > 0) > 0
