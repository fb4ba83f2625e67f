"""The singulation skills tick by tick against the simulated cell."""

from __future__ import annotations

import textwrap
from typing import Any

import pytest
from py_trees import common

from bt_gripper.app import dry_run
from bt_gripper.engine.config import load_config
from bt_gripper.engine.harness import DryRun
from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.registry import builtin_registry

R, S, F = common.Status.RUNNING, common.Status.SUCCESS, common.Status.FAILURE


def cell(*sets: str, **overrides: Any) -> dict[str, Any]:
    return load_config(None, list(sets), overrides).data


def dry(root: str, config: dict[str, Any]) -> DryRun:
    text = "name: t\nroot:\n" + textwrap.indent(textwrap.dedent(root).strip("\n"), "  ") + "\n"
    tree = TreeLoader(builtin_registry(), config).load_text(text, "<test>")
    return dry_run(tree, config)


BALL = "sim.scene=[{type: sphere, radius_mm: 8}]"
EMPTY = ["sim.object=null", "sim.scene=[]"]


def test_move_to_halting_stops_the_arm_short_of_its_target() -> None:
    config = cell(*EMPTY)
    run = dry("skill: move_to\nwith: {pose: above_bin, speed_mm_s: 50}", config)
    arm = run.runner.robot.arm
    assert run.tick(30) is R and arm.is_moving()
    run.halt()
    assert run.status("move_to") is common.Status.INVALID
    for _ in range(60):  # the arm decelerates to rest
        run.runner.robot.step(1 / 60)
    assert not arm.is_moving()
    target = config["poses"]["above_bin"]
    assert max(abs(a - b) for a, b in zip(arm.tcp_pose().as_list()[:3], target[:3], strict=True)) > 20


def test_move_to_reaches_the_named_pose() -> None:
    config = cell(*EMPTY)
    run = dry("skill: move_to\nwith: {pose: above_bin, speed_mm_s: 200}", config)
    assert run.run_until(status=S, max_ticks=2000) > 1
    pose = run.runner.robot.arm.tcp_pose()
    assert pose.as_list()[:3] == pytest.approx(config["poses"]["above_bin"][:3], abs=1.0)


def test_move_outside_the_workspace_is_a_safety_stop() -> None:
    """A pose read from the blackboard is checked by the safety layer (a literal one at load)."""
    run = dry(
        "sequence:\n  - set: {key: target, value: [0, 0, 900, 180, 0, 0]}\n"
        "  - skill: move_to\n    with: {pose: '{target}'}",
        cell(*EMPTY),
    )
    result = run.run(max_ticks=10)
    assert result.outcome == "device_fault" and result.exit_code == 3
    assert result.failure is not None and "limits.arm.workspace_mm" in result.failure.reason


def test_capture_reference_skips_dark_frames_and_averages() -> None:
    run = dry("skill: capture_reference\nwith: {frames: 5}", cell(*EMPTY))
    ticks = run.run_until(status=S, max_ticks=200)
    reference = run.bb["tactile.reference"]
    assert reference.shape == (240, 320, 3) and reference.dtype.name == "float32"
    assert reference.mean() > 30  # no dark start-up frame went into it
    assert ticks >= (10 + 5) * 60 / 25 - 3  # 10 dark frames, then 5 frames at 25 Hz


GRASP = """\
sequence:
  children:
    - skill: open_gripper
      with: {width_mm: 30}
    - skill: capture_reference
    - skill: mpc_grasp
"""


def test_mpc_grasp_converges_on_a_ball() -> None:
    config = cell(BALL)
    run = dry(GRASP, config)
    run.run_until("mpc_grasp", S, max_ticks=1500)
    c_desired = config["mpc"]["c_desired_px"]
    assert run.bb["grasp.contact_area"] == pytest.approx(c_desired, rel=0.05)
    assert run.bb["grasp.width_mm"] < 16.0  # squeezing the 16 mm ball


def test_mpc_grasp_on_an_empty_bin_fails_with_a_reason() -> None:
    run = dry(GRASP, cell(*EMPTY))
    result = run.run(max_ticks=3000)
    assert result.outcome == "failure"
    assert result.failure is not None
    assert result.failure.reason == "no contact before the gripper closed to 2.0 mm"
    assert result.failure.node.endswith("mpc_grasp")


def test_mpc_grasp_without_reference_fails() -> None:
    run = dry("skill: mpc_grasp", cell(BALL))
    assert run.tick() is F
    assert "run capture_reference first" in run.feedback("mpc_grasp")


def test_mpc_grasp_halt_stops_the_gripper() -> None:
    run = dry(GRASP, cell(*EMPTY))
    run.run_until("mpc_grasp", R, max_ticks=500)
    run.tick(30)
    gripper = run.runner.robot.gripper
    run.halt()
    width = gripper.state().width_mm
    for _ in range(30):
        run.runner.robot.step(1 / 60)
    assert gripper.state().width_mm == pytest.approx(width, abs=0.3)


RUB = (
    GRASP
    + """\
    - parallel:
        success: one
        children:
          - skill: mpc_grasp
            with: {hold: true}
          - skill: rub
            with: {cycles: 2}
"""
)


def test_rub_runs_while_the_grip_is_held() -> None:
    run = dry(RUB, cell(BALL))
    run.run_until("parallel/rub", R, max_ticks=2000)
    assert run.status("parallel/mpc_grasp") is R
    fingers = run.runner.robot.fingers
    seen_left, seen_right = set(), set()
    while run.status("parallel/rub") is R:
        run.tick()
        state = fingers.state()
        seen_left.add(round(state.left_mm))
        seen_right.add(round(state.right_mm))
        assert run.status("parallel/mpc_grasp") in (R, common.Status.INVALID)
        assert run.ticks < 5000
    assert run.status("parallel/rub") is S and run.bb["rub.cycles_done"] == 2
    assert max(seen_left) - min(seen_left) >= 4 and max(seen_right) - min(seen_right) >= 4
    assert run.bb["grasp.contact_area"] == pytest.approx(5500, rel=0.2)


def test_rub_halt_holds_the_fingers() -> None:
    run = dry(RUB, cell(BALL))
    run.run_until("parallel/rub", R, max_ticks=2000)
    run.tick(40)
    fingers = run.runner.robot.fingers
    run.halt()
    before = fingers.state()
    for _ in range(60):
        run.runner.robot.step(1 / 60)
    after = fingers.state()
    assert (after.left_mm, after.right_mm) == pytest.approx((before.left_mm, before.right_mm), abs=0.3)


def test_rub_fails_when_the_object_is_gone() -> None:
    run = dry(RUB, cell(BALL))
    run.run_until("parallel/rub", R, max_ticks=2000)
    run.tick(60)
    world = run.runner.robot.sim_world
    for obj in list(world.objects):
        world.remove_object(obj)
    result = run.run(max_ticks=600)
    assert result.outcome == "failure" and result.failure is not None
    assert "object dropped during rub stroke" in result.failure.reason
