"""The rub law: L = kp * p_stable + b, clamped; inward servo angle for small objects."""

from __future__ import annotations

import pytest

from bt_gripper.app import dry_run
from bt_gripper.control.rub import RubConfig, rub_plan
from bt_gripper.errors import ConfigFieldError


@pytest.fixture
def config() -> RubConfig:
    return RubConfig(kp=0.5, b_mm=1.0, stroke_max_mm=30.0, small_object_width_mm=15.0,
                     small_object_servo_deg=12.0)


@pytest.mark.parametrize(("width_mm", "stroke_mm"), [(10.0, 6.0), (20.0, 11.0), (40.0, 21.0)])
def test_stroke_is_linear_in_the_stable_width(config, width_mm, stroke_mm):
    plan = rub_plan(width_mm, config)
    assert plan.stroke_mm == pytest.approx(stroke_mm)
    assert not plan.clamped


def test_stroke_is_clamped_to_the_actuator(config):
    plan = rub_plan(68.0, config)
    assert plan.stroke_mm == 30.0 and plan.clamped and plan.raw_stroke_mm == pytest.approx(35.0)
    assert rub_plan(68.0, config, stroke_limit_mm=12.0).stroke_mm == 12.0
    assert rub_plan(10.0, config, stroke_limit_mm=40.0).stroke_mm == pytest.approx(6.0)


def test_negative_stroke_is_clamped_to_zero():
    plan = rub_plan(5.0, RubConfig(kp=0.2, b_mm=-3.0))
    assert plan.stroke_mm == 0.0 and plan.clamped


@pytest.mark.parametrize(("width_mm", "angle_deg"), [(14.9, 12.0), (8.0, 12.0), (15.0, 0.0),
                                                     (30.0, 0.0)])
def test_small_objects_turn_the_servos_inward(config, width_mm, angle_deg):
    plan = rub_plan(width_mm, config)
    assert plan.servo_inward_deg == angle_deg
    assert plan.small_object == (angle_deg > 0)


@pytest.mark.parametrize("width_mm", [-1.0, float("nan"), float("inf")])
def test_bad_width_is_refused(config, width_mm):
    with pytest.raises(ValueError, match="p_stable_mm"):
        rub_plan(width_mm, config)


def test_bad_stroke_limit_is_refused(config):
    with pytest.raises(ValueError, match="stroke_limit_mm"):
        rub_plan(10.0, config, stroke_limit_mm=0.0)


def test_config_defaults_and_parse():
    assert RubConfig.parse(None, "rub") == RubConfig()
    parsed = RubConfig.parse({"kp": 0.3, "b_mm": 1.5}, "rub")
    assert (parsed.kp, parsed.b_mm) == (0.3, 1.5)


@pytest.mark.parametrize(("section", "key"), [
    ({"kp": "steep"}, "rub.kp"),
    ({"small_object_servo_deg": 60}, "rub.small_object_servo_deg"),
    ({"stroke_max_mm": 0}, "rub.stroke_max_mm"),
    ({"bmm": 1}, "rub.bmm"),
])
def test_bad_config_names_the_key(section, key):
    with pytest.raises(ConfigFieldError) as info:
        RubConfig.parse(section, "rub")
    assert info.value.key == key


# --------------------------------------------------------------------------- the rub skill


def _rub_run(params: str):
    import textwrap

    import numpy as np

    from bt_gripper.engine.config import load_config
    from bt_gripper.engine.loader import TreeLoader
    from bt_gripper.engine.registry import builtin_registry

    config = load_config(None, ["sim.object=null", "sim.scene=[]"]).data
    text = f"name: t\nroot:\n  skill: rub\n  with: {{{params}}}\n"
    tree = TreeLoader(builtin_registry(), config).load_text(textwrap.dedent(text), "<test>")
    run = dry_run(tree, config)
    run.runner.setup()
    run.bb.set("grasp.width_mm", 20.0)
    run.bb.set("tactile.reference", np.zeros((240, 320, 3), np.float32))
    return run


@pytest.mark.parametrize(("params", "says"), [
    ("kp: 5, b_mm: 30, centre_mm: 30", "limits.fingers.stroke_mm"),  # L = 130 mm
    ("kp: 0, b_mm: -3", "outside [0, 30] mm"),  # a negative stroke
    ("kp: 0.2, b_mm: 2, centre_mm: 29", "centre_mm 29"),  # 6 mm strokes reach 32 mm
])
def test_rub_refuses_a_stroke_outside_the_actuators_at_start(params, says):
    run = _rub_run(params)
    result = run.run(max_ticks=5)
    assert result.outcome == "failure"
    assert says in result.failure.reason and "refused" in result.failure.reason
    assert not any(e["kind"] == "command" and e["device"] == "fingers" and not e.get("safe_stop")
                   for e in run.events)
