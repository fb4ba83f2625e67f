"""Fault injection: config and CLI forms, and each kind surfacing as the real device's fault."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
from _configs import checked, empty_cell_config

from drivers import make_robot
from drivers.base import (
    ConfigFieldError,
    DeviceDisconnectedError,
    DeviceTimeoutError,
    Pose,
    ProtectiveStopError,
    Robot,
    SafetyState,
    StaleSensorError,
)
from drivers.sim import build_devices
from drivers.sim.faults import FAULT_KINDS, parse_fault_arg


@pytest.fixture
def config() -> dict[str, Any]:
    """The simulated cell with an empty bin and no card, which a test may change."""
    return empty_cell_config()

DT = 1 / 60
AT_S = 1.0


class Session:
    """The sim's raw devices (no safety layer, whose latch would stop everything at the first
    fault: tests/test_safety_latch.py covers that), ticked at 60 Hz, with their events."""

    def __init__(self, config: dict[str, Any]) -> None:
        self.t_s = 0.0
        make_robot(checked(config), now=lambda: self.t_s)  # validates the config as a run would
        d = build_devices(checked(config), now=lambda: self.t_s)
        camera = getattr(d.tactile, "camera", d.tactile)  # without the frame-health guard
        self.robot = Robot(d.arm, d.gripper, d.fingers, camera, step=d.step,
                           sim_world=d.sim_world)
        assert d.subscribe is not None
        d.subscribe(self.robot.emit)
        self.events: list[dict[str, Any]] = []
        self.robot.add_listener(self.events.append)
        self.robot.connect()

    def tick(self) -> None:
        self.t_s += DT
        self.robot.step(DT)

    def run_until(self, t_s: float) -> None:
        """Ticks until the clock reads ``t_s`` (within float error of the summed ticks)."""
        while self.t_s < t_s - 1e-6:
            self.tick()

    def faults(self) -> list[dict[str, Any]]:
        return [e for e in self.events if e["kind"] == "fault"]


def session_with(config: dict[str, Any], *faults: dict[str, Any]) -> Session:
    config["faults"] = list(faults)
    return Session(config)


# --------------------------------------------------------------------------- parsing


@pytest.mark.parametrize(("text", "expected"), [
    ("camera_stall@3", {"kind": "camera_stall", "at_s": 3.0}),
    ("gripper_link_drop@12.5", {"kind": "gripper_link_drop", "at_s": 12.5}),
    ("black_frames~0.05", {"kind": "black_frames", "probability": 0.05}),
    ("duplicated_frames@2+0.5", {"kind": "duplicated_frames", "at_s": 2.0, "duration_s": 0.5}),
    (" arm_protective_stop @ 0 ", {"kind": "arm_protective_stop", "at_s": 0.0}),
])
def test_parse_fault_arg_accepts_the_cli_forms(text, expected):
    assert parse_fault_arg(text) == expected


@pytest.mark.parametrize(("text", "says"), [
    ("camera_stal@3", "unknown fault kind 'camera_stal'"),
    ("camera_stall", "expected KIND@SECONDS or KIND~PROBABILITY"),
    ("camera_stall@soon", "at_s must be a number"),
    ("camera_stall~-1", "finite number >= 0"),
    ("camera_stall@1+0", "duration_s must be > 0"),
])
def test_parse_fault_arg_explains_bad_input(text, says):
    with pytest.raises(ValueError) as info:
        parse_fault_arg(text)
    assert says in str(info.value)
    assert "camera_stall, black_frames" in str(info.value) or "must" in str(info.value)


def test_unknown_kind_error_lists_every_known_kind():
    with pytest.raises(ValueError) as info:
        parse_fault_arg("meteor@1")
    for kind in FAULT_KINDS:
        assert kind in str(info.value)


@pytest.mark.parametrize(("faults", "key"), [
    ([{"kind": "meteor", "at_s": 1}], "faults[0].kind"),
    ([{"kind": "camera_stall"}], "faults[0]"),
    ([{"kind": "camera_stall", "at_s": 1, "probability": 0.1}], "faults[0]"),
    ([{"kind": "camera_stall", "at_s": 1}, {"kind": "black_frames", "at_s": -2}],
     "faults[1].at_s"),
    ([{"kind": "camera_stall", "at_s": 1, "duration_s": 0}], "faults[0].duration_s"),
    ([{"kind": "camera_stall", "at_s": 1, "when": 2}], "faults[0].when"),
    ("camera_stall@1", "faults"),
])
def test_bad_fault_config_names_the_key(config, faults, key):
    config["faults"] = faults
    with pytest.raises(ConfigFieldError) as info:
        make_robot(checked(config), now=lambda: 0.0)
    assert info.value.key == key


def test_cli_form_is_accepted_by_the_config(config):
    s = session_with(config, parse_fault_arg("black_frames@0.5"))
    s.run_until(0.6)
    assert [e["fault"] for e in s.faults()] == ["black_frames"]


# --------------------------------------------------------------------------- each kind


def _before_and_after(s: Session, probe) -> tuple[Any, Any]:
    """Runs to the last tick before AT_S, probes, ticks onto AT_S, probes again."""
    s.run_until(AT_S - DT)
    before = probe(s)
    assert s.faults() == []
    s.tick()
    return before, probe(s)


def test_gripper_link_drop_raises_disconnected_at_injection_time(config):
    s = session_with(config, {"kind": "gripper_link_drop", "at_s": AT_S})
    s.robot.gripper.move(0.0, 20.0)
    before, _ = _before_and_after(s, lambda s: s.robot.sim_world.gripper.width_mm)
    assert 20.0 < before < 60.0
    with pytest.raises(DeviceDisconnectedError) as info:
        s.robot.gripper.state()
    assert info.value.device == "gripper"
    with pytest.raises(DeviceDisconnectedError):
        s.robot.gripper.move(30.0, 10.0)
    stopped = s.robot.sim_world.gripper.width_mm
    s.run_until(AT_S + 0.5)
    assert s.robot.sim_world.gripper.width_mm == pytest.approx(stopped, abs=0.5)
    (event,) = s.faults()
    assert event["device"] == "gripper" and event["fault"] == "gripper_link_drop"
    assert "t=1.000 s" in event["detail"]
    with pytest.raises(DeviceDisconnectedError):
        s.robot.gripper.connect()


def test_gripper_link_comes_back_after_its_duration_on_reconnect(config):
    s = session_with(config, {"kind": "gripper_link_drop", "at_s": AT_S, "duration_s": 0.5})
    s.run_until(AT_S + 0.1)
    with pytest.raises(DeviceDisconnectedError):
        s.robot.gripper.connect()
    s.run_until(AT_S + 0.6)
    with pytest.raises(DeviceDisconnectedError):
        s.robot.gripper.state()  # a dropped link stays down until reconnected
    s.robot.gripper.connect()
    assert s.robot.gripper.state().width_mm > 0


def test_finger_serial_timeout_raises_timeout_and_stops_the_actuators(config):
    s = session_with(config, {"kind": "finger_serial_timeout", "at_s": AT_S})
    s.robot.fingers.set_targets(left_mm=30.0)
    before, _ = _before_and_after(s, lambda s: s.robot.sim_world.fingers.position["left_mm"])
    with pytest.raises(DeviceTimeoutError) as info:
        s.robot.fingers.state()
    assert info.value.device == "fingers"
    with pytest.raises(DeviceTimeoutError):
        s.robot.fingers.set_targets(left_mm=0.0)
    s.run_until(AT_S + 0.5)
    assert s.robot.sim_world.fingers.position["left_mm"] == pytest.approx(before, abs=0.3)
    assert s.faults()[0]["device"] == "fingers"


def test_camera_stall_freezes_frames_then_raises_stale(config):
    s = session_with(config, {"kind": "camera_stall", "at_s": AT_S, "duration_s": 1.0})
    before, after = _before_and_after(s, lambda s: s.robot.tactile.latest().frame_number)
    assert after == before  # no new frame although a period began
    stale_after = config["sim"]["tactile"]["stale_after_s"]
    s.run_until(before / 25.0 + stale_after - DT)
    assert s.robot.tactile.latest().frame_number == before
    s.run_until(before / 25.0 + stale_after + DT)
    with pytest.raises(StaleSensorError) as info:
        s.robot.tactile.latest()
    assert info.value.device == "tactile"
    s.run_until(AT_S + 1.05)
    assert s.robot.tactile.latest().frame_number > before  # the stream resumed


def test_black_frames_start_at_injection_time(config):
    s = session_with(config, {"kind": "black_frames", "at_s": AT_S})
    before, after = _before_and_after(s, lambda s: s.robot.tactile.latest())
    assert before.image.max() > 100
    assert after.frame_number == before.frame_number + 1
    assert after.image.max() == 0
    assert after.timestamp_s == pytest.approx(AT_S)


def test_duplicated_frames_repeat_the_last_good_image(config):
    s = session_with(config, {"kind": "duplicated_frames", "at_s": AT_S})
    before, after = _before_and_after(s, lambda s: s.robot.tactile.latest())
    s.run_until(AT_S + 0.2)
    later = s.robot.tactile.latest()
    assert before.frame_number < after.frame_number < later.frame_number
    assert after.image.tobytes() == before.image.tobytes() == later.image.tobytes()


def test_arm_protective_stop_halts_and_refuses_moves(config):
    s = session_with(config, {"kind": "arm_protective_stop", "at_s": AT_S})
    home = s.robot.arm.tcp_pose()
    s.robot.arm.move_linear(home._replace(z_mm=100.0), 100.0, 500.0)
    before, after = _before_and_after(s, lambda s: s.robot.arm.safety_state())
    assert before is SafetyState.NORMAL and after is SafetyState.PROTECTIVE_STOP
    assert not s.robot.arm.is_moving()
    z = s.robot.arm.tcp_pose().z_mm
    s.run_until(AT_S + 0.5)
    assert s.robot.arm.tcp_pose().z_mm == z
    with pytest.raises(ProtectiveStopError) as info:
        s.robot.arm.move_linear(Pose(*home), 50.0, 500.0)
    assert info.value.device == "arm"
    assert s.faults()[0]["fault"] == "arm_protective_stop"


@pytest.mark.parametrize("kind", sorted(FAULT_KINDS))
def test_every_kind_emits_one_fault_event_at_its_time(config, kind):
    s = session_with(config, {"kind": kind, "at_s": 0.5})
    s.run_until(0.5 - DT)
    assert s.faults() == []
    s.run_until(0.9)
    (event,) = s.faults()
    assert event == {"kind": "fault", "device": FAULT_KINDS[kind][0], "fault": kind,
                     "detail": event["detail"]}
    assert event["detail"].startswith("injected at t=0.500 s")


def test_safe_stop_never_raises_during_faults(config):
    s = session_with(config, {"kind": "gripper_link_drop", "at_s": 0.1},
                     {"kind": "finger_serial_timeout", "at_s": 0.1},
                     {"kind": "arm_protective_stop", "at_s": 0.1})
    s.run_until(0.2)
    s.robot.safe_stop()


# --------------------------------------------------------------------------- random faults


def _first_fault_time(config: dict[str, Any], seed: int, rate: float) -> float | None:
    config = copy.deepcopy(config)
    config["seed"] = seed
    s = session_with(config, {"kind": "black_frames", "probability": rate, "duration_s": 0.1})
    for _ in range(600):
        s.tick()
        if s.faults():
            return s.t_s
    return None


def test_random_faults_are_reproducible_per_seed(config):
    times = [_first_fault_time(config, seed, rate=2.0) for seed in (1, 1, 2)]
    assert times[0] is not None and times[0] == times[1]
    assert times[2] is not None and times[2] != times[0]
    assert _first_fault_time(config, 1, rate=0.0) is None


def test_random_fault_rate_is_per_second(config):
    config["faults"] = [{"kind": "duplicated_frames", "probability": 4.0, "duration_s": 1e-3}]
    s = Session(config)
    for _ in range(60 * 30):
        s.tick()
    # Poisson with mean 120 in 30 s: 3 sigma is about 33.
    assert abs(len(s.faults()) - 120) < 35
    starts = [float(f["detail"].split("t=")[1].split(" s")[0]) for f in s.faults()]
    assert np.all(np.diff(starts) > 0)
