"""trees/singulation.yaml tick by tick in the simulated cell (objects buried in rice)."""

from __future__ import annotations

from typing import Any

import pytest
from py_trees import common

from bt_gripper.app import dry_run
from bt_gripper.engine.config import load_config
from bt_gripper.engine.harness import DryRun
from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.registry import builtin_registry

R, S, F, INV = common.Status.RUNNING, common.Status.SUCCESS, common.Status.FAILURE, common.Status.INVALID


def singulation(*sets: str, tree: str = "singulation") -> DryRun:
    config = load_config(None, list(sets)).data
    loaded = TreeLoader(builtin_registry(), config).load(tree)
    return dry_run(loaded, config)


def test_the_mpc_converges_before_the_lift_and_holds_during_it() -> None:
    run = singulation("sim.object=pla_ball_1")
    run.run_until("singulate/lift_holding", R, max_ticks=3000)
    c_desired = run.runner.ctx.config["mpc"]["c_desired_px"]
    assert run.status("singulate/grasp/timeout/mpc_grasp") is S
    assert run.bb["grasp.contact_area"] == pytest.approx(c_desired, rel=0.10)
    assert 10.0 < run.bb["grasp.width_mm"] < 25.0
    while run.status("singulate/lift_holding") is R:
        assert run.status("singulate/lift_holding/hold_grip") is R
        run.tick()
    assert run.status("singulate/lift_holding/lift") is S


def test_the_rub_runs_while_the_grip_is_held_and_the_tree_succeeds() -> None:
    run = singulation("sim.object=pla_ball_1")
    run.run_until("singulate/rub/rub_holding/rub_with_mpc/rub", R, max_ticks=4000)
    while run.status("singulate/rub/rub_holding/rub_with_mpc/rub") is R:
        assert run.status("singulate/rub/rub_holding/rub_with_mpc/hold_grip") is R
        run.tick()
    assert run.bb["rub.cycles_done"] == 3
    result = run.run(max_ticks=4000)
    assert result.outcome == "success"
    assert run.bb["classification.label"] == run.bb["result.label"]


def test_an_empty_bin_fails_at_the_grasp_with_a_clear_reason() -> None:
    run = singulation("sim.object=none")
    result = run.run(max_ticks=4000)
    assert result.outcome == "failure" and result.failure is not None
    assert result.failure.node == "singulate/grasp/timeout/mpc_grasp"
    assert result.failure.reason == "no contact before the gripper closed to 2.0 mm"


def test_a_dropped_object_fails_the_rub() -> None:
    run = singulation("sim.object=pla_ball_1")
    run.run_until("singulate/rub/rub_holding/rub_with_mpc/rub", R, max_ticks=4000)
    run.tick(90)
    world = run.runner.robot.sim_world
    for obj in list(world.objects):
        world.remove_object(obj)
    result = run.run(max_ticks=600)
    assert result.outcome == "failure" and result.failure is not None
    assert result.failure.node == "singulate/rub/rub_holding/rub_with_mpc/rub"
    assert result.failure.reason.startswith("object dropped during rub stroke ")


def test_the_no_hold_variant_keeps_the_grip_fixed_during_the_rub() -> None:
    run = singulation("sim.object=pla_ball_1", tree="singulation_no_hold")
    run.run_until("singulation/rub/rub_fixed_grip/rub", R, max_ticks=4000)
    gripper_moves = []
    run.runner.robot.add_listener(
        lambda e: (
            gripper_moves.append(e) if e.get("device") == "gripper" and e.get("kind") == "command" else None
        )
    )
    while run.status("singulation/rub/rub_fixed_grip/rub") is R:
        run.tick()
        assert run.status("singulation/rub/rub_holding") in (F, INV)
    assert gripper_moves == []


# -- every motion skill stops its motion when halted ---------------------------------------
HALTS: dict[str, tuple[str, str]] = {
    "home": (
        "sequence: [{skill: move_to, with: {pose: place_b, speed_mm_s: 250}},"
        " {skill: home, with: {speed_mm_s: 30}}]",
        "arm",
    ),
    "move_to": ("skill: move_to\nwith: {pose: place_b, speed_mm_s: 50}", "arm"),
    "move_relative": ("skill: move_relative\nwith: {dz_mm: -80, speed_mm_s: 40}", "arm"),
    "lift": ("skill: lift\nwith: {height_mm: 100, speed_mm_s: 20}", "arm"),
    "insert_into_media": ("skill: insert_into_media\nwith: {depth_mm: 10}", "arm"),
    "open_gripper": ("skill: open_gripper\nwith: {width_mm: 5, speed_mm_s: 20}", "gripper"),
    "release": ("skill: release\nwith: {width_mm: 5, speed_mm_s: 20}", "gripper"),
    "set_fingers": ("skill: set_fingers\nwith: {left_mm: 30, right_mm: 30}", "fingers"),
}


def _moving(robot: Any, device: str, last: dict[str, Any]) -> bool:
    if device == "arm":
        return bool(robot.arm.is_moving())
    if device == "fingers":
        return bool(robot.fingers.is_moving())
    width = robot.gripper.state().width_mm
    moved = abs(width - last.get("w", width)) > 1e-3
    last["w"] = width
    return moved


@pytest.mark.parametrize("skill", list(HALTS), ids=list(HALTS))
def test_each_skill_halt_stops_its_motion(skill: str) -> None:
    body, device = HALTS[skill]
    config = load_config(None, ["sim.object=none"]).data
    indented = "\n".join("  " + line for line in body.splitlines())
    tree = TreeLoader(builtin_registry(), config).load_text(f"name: t\nroot:\n{indented}\n", "<test>")
    run = dry_run(tree, config)
    run.run_until(skill, R, max_ticks=2000)
    assert run.tick(20) is R
    robot = run.runner.robot
    run.halt()
    assert run.status(skill) is INV
    last: dict[str, Any] = {}
    for _ in range(90):  # decelerate; the sample-and-hold gripper takes its last goal first
        robot.step(1 / 60)
    _moving(robot, device, last)
    for _ in range(10):
        robot.step(1 / 60)
    assert not _moving(robot, device, last), f"{skill}: {device} still moving after the halt"
