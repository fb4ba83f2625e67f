"""The card skills and trees/card_insertion.yaml, tick by tick on the virtual clock in the simulated
cell: the scoop's moment, the flip, the exploration's steps, the reader's clearance, the halts."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import pytest
from py_trees import common

from bt_gripper.app import dry_run
from bt_gripper.engine.config import load_config
from bt_gripper.engine.harness import DryRun
from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.registry import builtin_registry
from drivers.sim.card import scoop_forces

R, S, F, INV = common.Status.RUNNING, common.Status.SUCCESS, common.Status.FAILURE, common.Status.INVALID

SCOOP_TREE = """
name: scoop_only
root:
  sequence:
    name: s
    children:
      - skill: move_to
        with: {pose: above_card, speed_mm_s: 150}
      - skill: open_gripper
        with: {width_mm: 64, speed_mm_s: 100}
      - skill: capture_reference
      - skill: move_relative
        with: {dz_mm: 50, speed_mm_s: 80}
      - skill: scoop
        with: {nail_mm: NAIL, angle_deg: ANGLE}
"""

SCOOP_WHILE_FINGER_MOVES = """
name: scoop_finger_moves
root:
  sequence:
    name: s
    children:
      - skill: move_to
        with: {pose: above_card, speed_mm_s: 150}
      - skill: open_gripper
        with: {width_mm: 64, speed_mm_s: 100}
      - skill: capture_reference
      - skill: move_relative
        with: {dz_mm: 50, speed_mm_s: 80}
      - parallel:
          name: p
          children:
            - skill: scoop
            - sequence:
                name: meddle
                children:
                  - wait: {seconds: 3.0}
                  - skill: set_fingers
                    with: {left_mm: 4}
"""


def cell(*sets: str) -> dict[str, Any]:
    # The nominal world (no variance): these tests check the mechanics at known values.
    return load_config(None, ["sim.object=none", "sim.card.variance=off", *sets]).data


def dry(text_or_name: str, *sets: str) -> DryRun:
    config = cell(*sets)
    loader = TreeLoader(builtin_registry(), config)
    tree = (
        loader.load_text(text_or_name, "<test>", None) if "\n" in text_or_name else loader.load(text_or_name)
    )
    return dry_run(tree, config)


def card_of(run: DryRun) -> Any:
    return run.runner.robot.sim_world.card


def scoop_tree(nail_mm: float, angle_deg: float = 20.0) -> str:
    return SCOOP_TREE.replace("NAIL", str(nail_mm)).replace("ANGLE", str(angle_deg))


def moment(config: dict[str, Any], nail_mm: float, angle_deg: float = 20.0) -> float:
    c = config["sim"]["card"]
    return scoop_forces(
        20.0,
        theta_deg=angle_deg,
        d_mm=nail_mm,
        length_mm=54.0,
        thickness_mm=c["thickness_mm"],
        mu_nail=c["mu_nail"],
        mu_table=c["mu_table"],
        mass_g=c["mass_g"],
    ).moment_n_mm


# --------------------------------------------------------------------------- the scoop


@pytest.mark.parametrize(
    ("mu_nail", "nail_mm", "angle_deg", "positive"),
    [
        (0.3, 0.5, 20.0, True),  # the PLA nail of the config
        (0.05, 0.2, 0.0, True),  # a little friction at the nail is enough, low on the edge
        (0.0, 0.75, 45.0, True),  # a frictionless nail: only high on the edge with a steep finger
        (0.0, 0.75, 20.0, False),
        (0.0, 0.4, 45.0, False),
    ],
)
def test_the_scoop_succeeds_only_where_the_moment_is_positive(
    mu_nail: float, nail_mm: float, angle_deg: float, positive: bool
) -> None:
    sets = (f"sim.card.mu_nail={mu_nail}",)
    assert (moment(cell(*sets), nail_mm, angle_deg) > 0) is positive
    run = dry(scoop_tree(nail_mm, angle_deg), *sets)
    run.run_until("s/scoop", R, max_ticks=3000)
    while run.status("s/scoop") is R:
        run.tick()
    card = card_of(run)
    assert card.moment_n_mm == pytest.approx(moment(cell(*sets), nail_mm, angle_deg), rel=1e-6)
    if positive:
        assert run.status("s/scoop") is S
        assert run.bb["card.grasped"] is True and card.mode == "hand"
    else:
        assert run.status("s/scoop") is F
        assert card.mode == "clamped" and run.bb["card.grasped"] is False
        assert "did not turn up" in run.feedback("s/scoop")
        assert run.runner.robot.sim_world.gripper.width_mm > 45.0


def test_a_frictionless_nail_needs_a_high_contact_and_a_steep_finger() -> None:
    """Eq. 10 with mu_1 = 0: K1 = (2d - h)/2 less the table's friction terms, which a steeper
    theta shrinks; below half the thickness nothing turns the card."""
    config = cell("sim.card.mu_nail=0.0")
    assert all(moment(config, 0.39, a) < 0 for a in (0.0, 20.0, 45.0))
    assert moment(config, 0.75, 20.0) < 0 < moment(config, 0.75, 45.0)
    assert moment(cell(), 0.2) > 0  # with the PLA nail's friction it turns even low on the edge


@pytest.mark.parametrize(
    "sets",
    [("sim.card.present=false",), ("sim.card.start_center_mm=[-150,-580]",)],
    ids=["no_card", "card_not_under_the_fingers"],
)
def test_the_scoop_fails_without_a_card_under_the_nail(sets: tuple[str, ...]) -> None:
    run = dry(scoop_tree(0.5), *sets)
    result = run.run(max_ticks=3000)
    assert result.outcome == "failure" and result.failure is not None
    assert result.failure.node == "s/scoop"
    assert result.failure.reason.startswith("no card under the nail: the jaws closed to 0.0 mm")


def test_a_nail_above_the_card_misses_its_edge() -> None:
    run = dry(scoop_tree(1.0))  # the card is 0.8 mm thick
    result = run.run(max_ticks=3000)
    assert result.failure is not None and result.failure.reason.startswith("no card under the nail")
    assert card_of(run).mode == "flat"


def test_the_scoop_fails_when_the_gelsight_finger_moves() -> None:
    run = dry(SCOOP_WHILE_FINGER_MOVES)
    run.run_until("s/p/scoop", R, max_ticks=3000)
    while run.status("s/p/scoop") is R:
        run.tick()
    assert run.status("s/p/scoop") is F
    assert run.feedback("s/p/scoop").startswith("the GelSight finger moved during the scoop")
    card = card_of(run)
    assert card.slid and card.mode == "flat"
    assert any("slid out" in what for _, what in card.log)


# --------------------------------------------------------------------------- the side and the flip


@pytest.mark.parametrize(("digits_up", "flips"), [(1.0, False), (0.0, True)], ids=["digits_up", "back_up"])
def test_the_flip_happens_only_for_the_back(digits_up: float, flips: bool) -> None:
    run = dry("card_insertion", f"sim.card.digits_up_probability={digits_up}")
    run.run_until("card_insertion/detect_card_side", S, max_ticks=4000)
    assert run.bb["card.side"] == ("back" if flips else "digits")
    flip = run.node("card_insertion/digits_to_sensor/turn_over/wrist_flip")
    run.run_until("card_insertion/digits_to_sensor", S, max_ticks=4000)
    assert run.status("card_insertion/digits_to_sensor/turn_over/wrist_flip") is (S if flips else INV)
    assert hasattr(flip, "phase") is flips
    assert run.bb["card.side"] == "digits"
    world = run.runner.robot.sim_world
    assert world.card.image_pose(world)[2] == 1  # the digit face at the gel


# --------------------------------------------------------------------------- exploration


def test_explore_push_picks_8_then_4_then_2_mm_as_the_edge_nears_the_target() -> None:
    # The grasp 13 mm short of the target along the long edge (the last digit still out of view:
    # the reading at the image border gives over 8 mm), a fixed 5 % slip per push.
    run = dry(
        "card_insertion",
        "sim.card.digits_up_probability=1.0",
        "sim.card.start_center_mm=[-170,-520]",
        "sim.card.start_range_mm=[0,0]",
        "sim.card.push_slip=[0.05,0.05]",
    )
    path = "card_insertion/grasp_pose/by_touch/find_grasp/explore_x"
    run.run_until(path, R, max_ticks=4000)
    node = run.node(path)
    world = run.runner.robot.sim_world
    xs = [world.arm.pose[0]]
    edges: list[int] = []
    while run.status(path) is R:
        run.tick()
        assert run.status(path) in (R, S)
        if run.bb.get("card.edge_px") is not None and (not edges or edges[-1] != run.bb["card.edge_px"]):
            edges.append(run.bb["card.edge_px"])
        if node.phase == "grasp" and abs(world.arm.pose[0] - xs[-1]) > 0.5 and not world.arm.moving:
            xs.append(world.arm.pose[0])
    assert node.steps_mm == [8.0, 4.0, 2.0]
    assert [round(b - a, 1) for a, b in itertools.pairwise(xs)] == [8.0, 4.0, 2.0]
    assert edges == sorted(edges, reverse=True) and abs(edges[-1] - 195) <= 16
    assert run.status(path) is S


# --------------------------------------------------------------------------- the reader


def test_the_whole_task_inserts_the_card() -> None:
    run = dry("card_insertion")
    result = run.run(max_ticks=6000)
    assert result.outcome == "success", run.failure_line()
    card = card_of(run)
    assert card.mode == "inserted" and not card.jammed


def test_an_insertion_off_by_more_than_the_clearance_jams() -> None:
    # Without the exploration, scooped 32 mm right of its centre (about where the exploration puts
    # the grasp along x) but some 3 mm off its centre line: beyond the slot's clearance even after
    # insert_card's correction of at most 1 mm.
    run = dry(
        "card_insertion_no_explore",
        "sim.card.start_center_mm=[-182,-520]",
        "sim.card.start_range_mm=[0,0]",
        "sim.card.digits_up_probability=1.0",
    )
    result = run.run(max_ticks=6000)
    assert result.outcome == "failure" and result.failure is not None
    assert result.failure.skill == "insert_card"
    assert result.failure.reason.startswith("the card jammed on the slot's edge")
    assert "mm off the slot's centre" in result.failure.reason
    assert "after the arm's correction (clearance +-1.0 mm)" in result.failure.reason
    card = card_of(run)
    assert card.jammed and card.mode != "inserted" and card.miss_mm is not None and card.miss_mm > 1.0
    assert any(what.startswith("jammed on the slot's edge") for _, what in card.log)


# --------------------------------------------------------------------------- halts


def _halt_in(run: DryRun, path: str, phase: str) -> Any:
    node = run.node(path)
    run.run_until(path, R, max_ticks=6000)
    for _ in range(6000):
        if getattr(node, "phase", None) == phase:
            break
        run.tick()
    run.tick(3)
    assert node.status is R and node.phase == phase
    node.stop(INV)
    return run.runner.robot.sim_world


@pytest.mark.parametrize(
    ("path", "phase"),
    [
        ("card_insertion/pick_up/scoop", "descend"),
        ("card_insertion/pick_up/scoop", "close"),
        ("card_insertion/grasp_pose/by_touch/find_grasp/explore_x", "push"),
        ("card_insertion/grasp_pose/by_touch/find_grasp/explore_x", "release"),
        ("card_insertion/grasp_pose/by_touch/find_grasp/rotate_card", "lift"),
        ("card_insertion/grasp_pose/by_touch/find_grasp/rotate_card", "lower"),
        ("card_insertion/insert/insert_card", "insert"),
    ],
)
def test_each_skills_halt_stops_its_motion(path: str, phase: str) -> None:
    run = dry(
        "card_insertion",
        "sim.card.digits_up_probability=1.0",
        "sim.card.start_center_mm=[-160,-520]",
        "sim.card.start_range_mm=[0,0]",
    )
    world = _halt_in(run, path, phase)
    assert world.arm.goal is None  # braking, no target left
    assert world.gripper.pending_goal is None and world.gripper.held_goal_mm == pytest.approx(
        world.gripper.width_mm
    )


def test_the_flips_halt_stops_the_wrist() -> None:
    run = dry("card_insertion", "sim.card.digits_up_probability=0.0")
    world = _halt_in(run, "card_insertion/digits_to_sensor/turn_over/wrist_flip", "turn")
    assert world.arm.goal is None and world.gripper.pending_goal is None


def test_a_gripper_falling_silent_during_the_scoop_is_a_device_fault_not_a_flat_card(
    tmp_path: Path,
) -> None:
    """Found by the fault sweep: the card skills judged 'the jaws stopped' on tree time, so a
    silent WSG read as a card that stayed flat. Stillness is judged on fresh readings only."""
    from bt_gripper.cli import main

    record = tmp_path / "record"
    code = main(["--tree", "card_insertion.yaml", "--record", str(record), "--fault", "gripper_silent@5.07"])
    summary = json.loads((record / "summary.json").read_text())
    assert code == 3, summary["reason"]
    assert summary["failure"]["device"] == "gripper"
    assert summary["failure"]["exception"] == "StaleSensorError"
    assert "did not turn up" not in summary["reason"]
