"""The card task under the real cell's variance (issue 23): what the variance draws, the reader's
one face and one edge, the gel's calibration on the reader's corner, "no card in hand", the
exploration's closed loop, and the scoop's sweep against eqs. 7 to 10 cell by cell."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from py_trees import common

from bt_gripper.app import dry_run
from bt_gripper.cli import main
from bt_gripper.control.card import ExplorationSearch, GelCalibration, gel_calibration
from bt_gripper.engine.config import load_config
from bt_gripper.engine.harness import DryRun
from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.registry import builtin_registry
from bt_gripper.trials import report
from bt_gripper.trials.trial import TrialResult
from drivers.sim.card import scoop_forces
from drivers.sim.card.model import Card
from drivers.sim.config import sim_config
from drivers.sim.world import SimWorld

S, F = common.Status.SUCCESS, common.Status.FAILURE

SCOOP_TREE = """
name: card_scoop
root:
  sequence:
    name: card_scoop
    children:
      - skill: move_to
        with: {pose: above_card, speed_mm_s: 150}
      - skill: open_gripper
        with: {width_mm: 68, speed_mm_s: 100}
      - skill: capture_reference
      - skill: move_relative
        with: {dz_mm: 50, speed_mm_s: 80}
      - skill: scoop
        with: {nail_mm: 0.5, angle_deg: 20}
"""

INSERT_EMPTY = """
name: insert_empty
root:
  sequence:
    name: s
    children:
      - skill: move_to
        with: {pose: card_reader_clear, speed_mm_s: 150}
      - skill: capture_reference
      - skill: insert_card
        with: {pose: card_reader_clear, depth_mm: 36}
"""


def settings(*sets: str) -> Any:
    return load_config(None, ["sim.object=none", *sets]).settings


def world(*sets: str) -> SimWorld:
    return SimWorld(sim_config(settings(*sets)))


def dry(text_or_name: str, *sets: str) -> DryRun:
    config = load_config(None, ["sim.object=none", *sets]).data
    loader = TreeLoader(builtin_registry(), config)
    text = "\n" in text_or_name
    tree = loader.load_text(text_or_name, "<test>", None) if text else loader.load(text_or_name)
    return dry_run(tree, config)


# --------------------------------------------------------------------------- what it draws


def test_the_variance_is_on_by_default_drawn_per_seed_and_off_gives_the_nominal_card() -> None:
    nominal = world("sim.card.variance=off").card
    assert isinstance(nominal, Card)
    c = nominal.config
    assert (nominal.h_mm, nominal.t_mm, nominal.mu_nail, nominal.mu_table) == (
        c.thickness_mm, c.emboss_thickness_mm, c.mu_nail, c.mu_table)
    assert nominal.gel_offset_mm == (0.0, 0.0) and nominal.scale == 1.0 and nominal.yaw_deg == 0.0
    draws = [world(f"seed={s}").card.variance_summary() for s in range(6)]
    assert world("seed=3").card.variance_summary() == draws[3]  # seeded: the same trial again
    assert len({d["mu_nail"] for d in draws}) == 6 and len({d["gel_offset_x_mm"] for d in draws}) == 6
    v = c.spread
    eps = 1e-3  # the summary is rounded
    for d in draws:
        assert v.thickness_mm[0] <= d["thickness_mm"] <= v.thickness_mm[1]
        relief = d["emboss_mm"] - d["thickness_mm"]
        assert v.emboss_relief_mm[0] - eps <= relief <= v.emboss_relief_mm[1] + eps
        assert c.mu_nail * v.mu_nail_factor[0] - eps <= d["mu_nail"] <= c.mu_nail * v.mu_nail_factor[1] + eps
        assert abs(d["gel_offset_x_mm"]) <= v.gel_offset_mm[0]
        assert abs(d["gel_offset_z_mm"]) <= v.gel_offset_mm[1]
        assert abs(d["scale"] - 1.0) <= v.mm_per_px_error + 1e-4
        assert abs(d["yaw_deg"]) <= v.yaw_deg
        assert max(abs(d["tcp_error_x_mm"]), abs(d["tcp_error_y_mm"])) <= v.tcp_error_mm


def test_the_tcp_error_cancels_in_the_taught_orientation_and_shows_when_the_wrist_turns() -> None:
    w = world("seed=4")
    card = w.card
    assert isinstance(card, Card)
    e = card.tcp_error_mm
    assert np.linalg.norm(e) > 0.1
    tcp, _ = card.tool(w)
    assert np.allclose(tcp, w.arm.pose[:3], atol=1e-9)  # the start pose points down, unturned
    w.arm.pose = [*w.arm.pose[:3], 0.0, 180.0, 0.0]  # the wrist turned by 180 deg about the tool's z
    tcp, _ = card.tool(w)
    assert np.linalg.norm(np.asarray(tcp) - np.asarray(w.arm.pose[:3])) == pytest.approx(
        2 * np.linalg.norm(e), abs=1e-6)


@pytest.mark.parametrize(("ex", "ey", "why"), [
    ((0, 0, 1), (1, 0, 0), None),  # as the tree inserts it: the left edge down, digits toward -y
    ((0, 0, 1), (-1, 0, 0), "the digit face looks +y"),  # turned over: the other face
    ((0, 0, -1), (-1, 0, 0), "the right edge leads"),
    ((1, 0, 0), (0, 0, -1), "the bottom edge leads"),
    ((-1, 0, 0), (0, 0, 1), "the top edge leads"),
], ids=["right-way", "wrong-face", "right-edge", "bottom-edge", "top-edge"])
def test_the_slot_takes_one_face_and_one_edge(
    ex: tuple[int, ...], ey: tuple[int, ...], why: str | None
) -> None:
    w = world("sim.card.variance=off")
    card = w.card
    assert isinstance(card, Card)
    card.ex, card.ey = np.array(ex, float), np.array(ey, float)
    wrong = card._wrong_way(w.cell)
    if why is None:
        assert wrong is None
    else:
        assert wrong is not None and why in wrong


# --------------------------------------------------------------------------- the gel's calibration


def test_gel_calibration_recovers_a_known_offset_and_scale() -> None:
    shape, nominal, true_scale, ox, oz = (240, 320), 0.0634, 0.0610, 1.2, -0.8
    corner, step = (-7.0, -25.0), (-6.0, 6.0)

    def seen(c: tuple[float, float]) -> tuple[float, float]:  # a gel offset by (ox, oz) at true_scale
        x = (c[0] - ox) / true_scale + (shape[1] - 1) / 2
        return x, (c[1] + 22.0 - oz) / true_scale + (shape[0] - 1) / 2

    first = seen(corner)
    second = seen((corner[0] - step[0], corner[1] + step[1]))
    cal = gel_calibration(first, second, shape_px=shape, corner_mm=corner, step_mm=step,
                          gel_above_tcp_mm=22.0, nominal_mm_per_px=nominal)
    assert cal.offset_mm == pytest.approx((ox, oz), abs=1e-9) and cal.mm_per_px == pytest.approx(true_scale)
    # A target set for the gel as drawn lands on the same place of the tool through this gel.
    target = 195.0
    on_tool = (target - (shape[1] - 1) / 2) * nominal
    moved = cal.target_px(target, "left", shape)
    assert (moved - (shape[1] - 1) / 2) * true_scale + ox == pytest.approx(on_tool)
    assert GelCalibration.from_dict(cal.as_dict()) == cal
    with pytest.raises(ValueError, match="moved"):
        gel_calibration(first, first, shape_px=shape, corner_mm=corner, step_mm=step,
                        gel_above_tcp_mm=22.0, nominal_mm_per_px=nominal)


@pytest.mark.parametrize("seed", [0, 5])
def test_calibrate_card_measures_the_hidden_mounting_offset_and_scale(seed: int) -> None:
    run = dry("calibrate_card.yaml", f"seed={seed}")
    assert run.run(max_ticks=3000).outcome == "success"
    card = run.runner.robot.sim_world.card
    cal = GelCalibration.from_dict(run.bb["card.calibration"])
    assert cal.offset_mm[0] == pytest.approx(card.gel_offset_mm[0], abs=0.35)
    assert cal.offset_mm[1] == pytest.approx(card.gel_offset_mm[1], abs=0.45)
    assert cal.mm_per_px == pytest.approx(cal.nominal_mm_per_px * card.scale, rel=0.02)


def test_insert_card_with_no_card_in_hand_says_so() -> None:
    run = dry(INSERT_EMPTY, "sim.card.variance=off")
    result = run.run(max_ticks=3000)
    assert result.outcome == "failure" and result.failure is not None
    assert "no card in hand" in result.failure.reason


# --------------------------------------------------------------------------- the exploration


def test_the_search_takes_the_largest_step_beyond_the_view_and_halves_after_an_overshoot() -> None:
    search = ExplorationSearch(tolerance_mm=1.0)
    assert search.step_mm(6.0, beyond_view=True) == 8.0  # the edge lies beyond the border
    assert search.step_mm(6.5) == 4.0  # the paper's rule: no more than the tolerance past
    assert search.step_mm(-3.5) == -2.0  # crossed the target: at most half the last push
    assert search.step_mm(0.5) == 0.0


def test_the_search_converges_where_pushes_slip_and_the_scale_is_wrong() -> None:
    """A closed loop over a plant that moves the edge by 70-110 % of each push."""
    rng = np.random.default_rng(0)
    for start in np.linspace(-40.0, 40.0, 17):
        search, remaining = ExplorationSearch(tolerance_mm=1.0), float(start)
        for _ in range(14):
            step = search.step_mm(remaining, beyond_view=abs(remaining) > 9.0)
            if step == 0.0:
                break
            remaining -= step * float(rng.uniform(0.7, 1.1))
        assert abs(remaining) <= 1.0, start


# --------------------------------------------------------------------------- the scoop's sweep


def test_the_sweep_over_nail_friction_and_grip_force_fails_where_eq_7_says_the_card_does_not_turn(
    tmp_path: Path,
) -> None:
    tree = tmp_path / "card_scoop.yaml"
    tree.write_text(SCOOP_TREE, encoding="utf-8")
    out = tmp_path / "sweep"
    mus, forces = (0.005, 0.008, 0.01, 0.02), (5, 10, 20)
    args = ["sweep", "--tree", str(tree), "--grid", "sim.card.mu_nail=" + ",".join(map(str, mus)),
            "--grid", "sim.gripper.grasp_force_n=" + ",".join(map(str, forces)), "--n", "1", "--jobs", "1",
            "--set", "sim.card.variance=off", "--out", str(out)]
    assert main(args) == 0
    with open(out / "results.csv", encoding="utf-8") as fh:
        rows = [r for r in csv.DictReader(fh) if r["cell"] != "defaults"]
    assert len(rows) == len(mus) * len(forces)
    c = settings().sim.card
    verdicts = set()
    for r in rows:
        mu, force = float(r["grid.sim.card.mu_nail"]), float(r["grid.sim.gripper.grasp_force_n"])
        turns = scoop_forces(force, theta_deg=20.0, d_mm=0.5, length_mm=c.size_mm[1],
                             thickness_mm=c.thickness_mm, mu_nail=mu, mu_table=c.mu_table,
                             mass_g=c.mass_g).turns
        assert (r["outcome"] == "success") is turns, (mu, force, r["reason"])
        if not turns:
            assert "did not turn up" in r["reason"]
        verdicts.add((mu, turns))
    # The grid crosses the boundary: at 0.008 the grip force decides.
    assert {(0.005, False), (0.008, False), (0.008, True), (0.01, True)} <= verdicts


# --------------------------------------------------------------------------- the report


@pytest.mark.parametrize(("skill", "cause", "phase"), [
    ("scoop", "the card did not turn up: the jaws stopped", "scoop did not turn"),
    ("scoop", "no card under the nail", "scoop missed the card"),
    ("flip", "lost the card in the flip", "flip failed"),
    ("explore_push", "the x edge is at 263 px after 14 pushes", "exploration did not converge"),
    ("explore_push", "lost the card: the gripper closed", "card dropped"),
    ("explore_push", "no digits under the sensor: no contact edge", "no digits at the sensor"),
    ("insert_card", "the card jammed on the slot's edge", "jam"),
    ("insert_card", "no card in hand: the gel feels no card", "card dropped"),
    ("rotate_card", "lost the card while it swung", "card dropped"),
    (None, None, "other (max_seconds)"),
])
def test_each_card_failure_is_counted_in_its_phase(skill: str | None, cause: str | None, phase: str) -> None:
    outcome = "failure" if skill else "max_seconds"
    failed = TrialResult("t", "card", 0, 0, outcome, False, cause=cause, skill=skill)
    assert report.card_failure_phase(failed) == phase
    ok = TrialResult("t", "card", 1, 1, "success", True)
    assert report.card_failure_counts([failed, failed, ok], "t") == {phase: 2}
    assert f"| {phase} | 2 |" in report.card_markdown([failed, failed, ok], ["t"])


UNCALIBRATED = """
name: card_insertion_uncalibrated
root:
  subtree:
    use: card_insertion.yaml
    with: {calibrate: false}
"""


def test_the_skills_use_the_calibration_a_gel_mounted_2_mm_off_jams_without_it() -> None:
    """Seed 0 draws the gel 1.9 mm off along the tool's x: the exploration's image targets, set
    for the gel as drawn, put the card that far off the slot's centre unless calibrated."""
    calibrated = dry("card_insertion.yaml", "seed=0")
    assert abs(calibrated.runner.robot.sim_world.card.gel_offset_mm[0]) > 1.5
    assert calibrated.run(max_ticks=6000).outcome == "success"
    plain = dry(UNCALIBRATED, "seed=0")
    result = plain.run(max_ticks=6000)
    assert result.outcome == "failure" and result.failure is not None
    assert "jammed" in result.failure.reason
