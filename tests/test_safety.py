"""The one safety layer: refusals name the limit and value, never clamp, never reach a device."""

from __future__ import annotations

import math
from typing import Any

import pytest

from drivers.base import (
    Arm,
    ConfigFieldError,
    FingerActuators,
    FingerReading,
    FingerState,
    GraspState,
    GripperLimits,
    GripperState,
    ParallelGripper,
    Pose,
    SafetyLimitError,
    SafetyState,
)
from drivers.safety import SafetyLimits, guard_devices

INSIDE = Pose(-300.0, -400.0, 300.0, 180.0, 0.0, 0.0)


class RecordingArm(Arm):
    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple[Any, ...]]] = []

    def connect(self) -> None:
        self.calls.append(("connect", ()))

    def close(self) -> None:
        self.calls.append(("close", ()))

    def move_linear(self, pose, speed_mm_s, accel_mm_s2) -> None:
        self.calls.append(("move_linear", (pose, speed_mm_s, accel_mm_s2)))

    def move_joint(self, q_deg, speed_deg_s, accel_deg_s2) -> None:
        self.calls.append(("move_joint", (q_deg, speed_deg_s, accel_deg_s2)))

    def stop(self) -> None:
        self.calls.append(("stop", ()))

    def is_moving(self) -> bool:
        return False

    def tcp_pose(self) -> Pose:
        return INSIDE

    def safety_state(self) -> SafetyState:
        return SafetyState.NORMAL


class RecordingGripper(ParallelGripper):
    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple[Any, ...]]] = []

    def connect(self) -> None:
        self.calls.append(("connect", ()))

    def close(self) -> None:
        self.calls.append(("close", ()))

    def move(self, width_mm, speed_mm_s) -> None:
        self.calls.append(("move", (width_mm, speed_mm_s)))

    def stop(self) -> None:
        self.calls.append(("stop", ()))

    def home(self) -> None:
        self.calls.append(("home", ()))

    def state(self) -> GripperState:
        return GripperState(30.0, 0.0, 0.0, GraspState.IDLE, 0.0)

    def limits(self) -> GripperLimits:
        return GripperLimits(0.0, 68.0, 400.0)


class RecordingFingers(FingerActuators):
    def __init__(self) -> None:
        self.calls: list[tuple[str, dict[str, Any]]] = []

    def connect(self) -> None:
        self.calls.append(("connect", {}))

    def close(self) -> None:
        self.calls.append(("close", {}))

    def set_targets(self, **targets: float) -> None:
        self.calls.append(("set_targets", targets))

    def state(self) -> FingerState:
        r = FingerReading(0.0, 0.0, 0.0, 0.0, False)
        return FingerState(r, r, 0.0)

    def is_moving(self) -> bool:
        return False


@pytest.fixture
def guarded(config):
    """(safe arm, safe gripper, safe fingers, raw devices, events) with the default limits."""
    limits = SafetyLimits.parse(config["limits"], "limits")
    raw = RecordingArm(), RecordingGripper(), RecordingFingers()
    events: list[dict[str, Any]] = []
    safe = guard_devices(*raw, limits, events.append)
    return (*safe, raw, events)


def _pose(**change: float) -> Pose:
    return INSIDE._replace(**change)


NAN = float("nan")

# (device index, method, args, kwargs, limit key, offending value, allowed text)
REFUSALS = [
    (0, "move_linear", (_pose(x_mm=100.5), 100, 500), {}, "limits.arm.workspace_mm.x", 100.5,
     "[-650, 100]"),
    (0, "move_linear", (_pose(x_mm=-651.0), 100, 500), {}, "limits.arm.workspace_mm.x", -651.0,
     "[-650, 100]"),
    (0, "move_linear", (_pose(y_mm=-149.0), 100, 500), {}, "limits.arm.workspace_mm.y", -149.0,
     "[-800, -150]"),
    (0, "move_linear", (_pose(z_mm=0.0), 100, 500), {}, "limits.arm.workspace_mm.z", 0.0,
     "[0.5, 600]"),
    (0, "move_linear", (_pose(z_mm=NAN), 100, 500), {}, "limits.arm.workspace_mm.z", NAN,
     "[0.5, 600]"),
    (0, "move_linear", (_pose(rz_deg=math.inf), 100, 500), {}, "pose.rz_deg", math.inf,
     "a finite number"),
    (0, "move_linear", (INSIDE, 250.1, 500), {}, "limits.arm.max_speed_mm_s", 250.1, "(0, 250]"),
    (0, "move_linear", (INSIDE, 0.0, 500), {}, "limits.arm.max_speed_mm_s", 0.0, "(0, 250]"),
    (0, "move_linear", (INSIDE, 100, 1300), {}, "limits.arm.max_accel_mm_s2", 1300, "(0, 1200]"),
    (0, "move_joint", ([0, -90, 361, -90, 0, 0], 30, 60), {}, "limits.arm.joint_deg", 361,
     "[-360, 360]"),
    (0, "move_joint", ([0, -90, 90, -90, 0, 0], 61, 60), {}, "limits.arm.max_joint_speed_deg_s",
     61, "(0, 60]"),
    (0, "move_joint", ([0, -90, 90, -90, 0, 0], 30, 121), {},
     "limits.arm.max_joint_accel_deg_s2", 121, "(0, 120]"),
    (1, "move", (68.5, 50), {}, "limits.gripper.width_mm", 68.5, "[0, 68]"),
    (1, "move", (-0.1, 50), {}, "limits.gripper.width_mm", -0.1, "[0, 68]"),
    (1, "move", (NAN, 50), {}, "limits.gripper.width_mm", NAN, "[0, 68]"),
    (1, "move", (30, 400.5), {}, "limits.gripper.max_speed_mm_s", 400.5, "[0, 400]"),
    (1, "move", (30, -5), {}, "limits.gripper.max_speed_mm_s", -5, "[0, 400]"),
    (2, "set_targets", (), {"left_mm": 30.2}, "limits.fingers.stroke_mm", 30.2, "[0, 30]"),
    (2, "set_targets", (), {"right_mm": -1}, "limits.fingers.stroke_mm", -1, "[0, 30]"),
    (2, "set_targets", (), {"left_deg": 45.5}, "limits.fingers.angle_deg", 45.5, "[-45, 45]"),
    (2, "set_targets", (), {"left_mm": 10, "right_deg": -46}, "limits.fingers.angle_deg", -46,
     "[-45, 45]"),
]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


@pytest.mark.parametrize(("index", "method", "args", "kwargs", "limit", "value", "allowed"),
                         REFUSALS, ids=[f"{r[1]}-{r[4]}-{r[5]}" for r in REFUSALS])
def test_command_beyond_limit_is_refused_and_never_reaches_device(
        guarded, index, method, args, kwargs, limit, value, allowed):
    *safe, raw, events = guarded
    with pytest.raises(SafetyLimitError) as info:
        getattr(safe[index], method)(*args, **kwargs)
    err = info.value
    assert err.limit == limit
    assert _same(err.value, value)
    assert err.allowed == allowed
    assert limit in str(err) and allowed in str(err)
    assert raw[index].calls == []
    assert [e["kind"] for e in events] == ["refused"]
    assert events[0]["limit"] == limit and events[0]["op"] == method


@pytest.mark.parametrize(("index", "method", "args", "kwargs", "expected"), [
    (0, "move_linear", (Pose(100.0, -150.0, 0.5, 180.0, 0.0, 0.0), 250.0, 1200.0), {},
     ("move_linear", (Pose(100.0, -150.0, 0.5, 180.0, 0.0, 0.0), 250.0, 1200.0))),
    (0, "move_joint", ([-360, -90, 90, -90, 0, 360], 60, 120), {},
     ("move_joint", ([-360.0, -90.0, 90.0, -90.0, 0.0, 360.0], 60.0, 120.0))),
    (1, "move", (68, 0), {}, ("move", (68.0, 0.0))),
    (1, "move", (0, 400), {}, ("move", (0.0, 400.0))),
    (2, "set_targets", (), {"left_mm": 30, "right_mm": 0, "left_deg": -45, "right_deg": 45},
     ("set_targets", {"left_mm": 30.0, "right_mm": 0.0, "left_deg": -45.0, "right_deg": 45.0})),
    (2, "set_targets", (), {"right_deg": 10}, ("set_targets", {"right_deg": 10.0})),
])
def test_command_on_the_limit_passes_unchanged(guarded, index, method, args, kwargs, expected):
    *safe, raw, events = guarded
    getattr(safe[index], method)(*args, **kwargs)
    assert raw[index].calls == [expected]
    assert [e["kind"] for e in events] == ["command"]
    assert events[0]["op"] == method


def test_pose_given_as_plain_list_is_checked_and_forwarded_as_pose(guarded):
    arm, _, _, raw, _ = guarded
    arm.move_linear([-300, -400, 250, 180, 0, 0], 100, 500)
    ((_op, (pose, _, _)),) = raw[0].calls
    assert isinstance(pose, Pose) and pose.z_mm == 250.0
    with pytest.raises(SafetyLimitError) as info:
        arm.move_linear([-300, -400, 250], 100, 500)
    assert info.value.limit == "pose"


def test_stop_and_home_always_pass(guarded):
    arm, gripper, _, raw, events = guarded
    arm.stop()
    gripper.stop()
    gripper.home()
    assert raw[0].calls == [("stop", ())]
    assert raw[1].calls == [("stop", ()), ("home", ())]
    assert [e["op"] for e in events] == ["stop", "stop", "home"]


@pytest.mark.parametrize(("path", "value", "key", "says"), [
    (("limits", "gripper", "max_speed_mm_s"), -3, "limits.gripper.max_speed_mm_s", "> 0, got -3"),
    (("limits", "arm", "workspace_mm", "z"), [10, 5], "limits.arm.workspace_mm.z", "[10, 5]"),
    (("limits", "arm", "workspace_mm", "x"), "wide", "limits.arm.workspace_mm.x", "'wide'"),
    (("limits", "fingers", "angle_deg"), [-45, "a"], "limits.fingers.angle_deg[1]", "'a'"),
    (("limits", "fingers", "stroke_mm_typo"), [0, 30], "limits.fingers.stroke_mm_typo",
     "unknown key"),
    (("limits", "arm", "max_accel_mm_s2"), True, "limits.arm.max_accel_mm_s2", "True"),
])
def test_bad_limit_config_names_the_key(config, path, value, key, says):
    node = config
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    with pytest.raises(ConfigFieldError) as info:
        SafetyLimits.parse(config["limits"], "limits")
    assert info.value.key == key
    assert says in info.value.message


def test_missing_limit_is_reported(config):
    del config["limits"]["gripper"]["width_mm"]
    with pytest.raises(ConfigFieldError) as info:
        SafetyLimits.parse(config["limits"], "limits")
    assert info.value.key == "limits.gripper.width_mm"
    assert "missing" in info.value.message


def test_named_pose_outside_workspace_is_a_config_error(config):
    limits = SafetyLimits.parse(config["limits"], "limits")
    assert limits.pose_problems({"home": INSIDE}) == []
    ((key, message),) = limits.pose_problems({"place_a": _pose(y_mm=-900.0)})
    assert key == "poses.place_a" and "limits.arm.workspace_mm.y" in message


def test_a_named_pose_outside_the_workspace_is_refused_when_the_config_loads():
    from bt_gripper.engine.config import load_config
    from bt_gripper.errors import InputError

    with pytest.raises(InputError) as info:
        load_config(None, ["poses.place_a=[-250, -900, 80, 180, 0, 0]"])
    assert str(info.value) == ("--set poses.place_a=[-250, -900, 80, 180, 0, 0]:1:15: error: "
                               "poses.place_a: y_mm=-900 is outside limits.arm.workspace_mm.y "
                               "[-800, -150]")


def test_default_poses_lie_in_the_workspace():
    from bt_gripper.engine.config import load_config

    settings = load_config().settings
    assert {"home", "above_bin", "above_card", "card_reader", "place_a", "place_b"} <= set(settings.poses)
    assert settings.limits.pose_problems(settings.poses) == []
