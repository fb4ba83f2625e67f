"""Singulation physics of the simulated cell, driven through the public device API.

Scripted commands (no skills): approach above the bin, open, take a reference, descend into
the rice, close the WSG, lift, rub with the linear actuators, release. Contact is measured in
rendered frames with the perception's contact detector, as the skills will.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _configs import checked

from bt_gripper.engine.config import load_config
from bt_gripper.errors import InputError
from bt_gripper.perception.config import ContactParams
from bt_gripper.perception.contact import ContactDetector
from bt_gripper.perception.reference import Reference
from drivers import make_robot
from drivers.base import ConfigFieldError, Pose
from drivers.sim.objects import geometry as geo
from drivers.sim.objects.grasp_dataset import grasp_images
from drivers.sim.objects.singulation import BuriedObject
from drivers.sim.world import SimWorld

ROOT = Path(__file__).resolve().parents[1]
DT_S = 1 / 60
TABLE_I = ("tree_seed_1", "tree_seed_2", "almond", "peanut", "soft_ball", "pla_ball_1",
           "pla_ball_2", "pla_ball_3", "strawberry", "golf_ball")


def full_config(**overrides: Any) -> dict[str, Any]:
    """The default config with its includes (mpc.yaml, objects.yaml), plus overrides."""
    return load_config(None, (), overrides).data


@pytest.fixture(scope="module")
def base_config() -> dict[str, Any]:
    return full_config()


@pytest.fixture(scope="module")
def base_settings() -> Any:
    """The checked settings of :func:`base_config`."""
    return load_config().settings


class Cell:
    """A simulated cell driven by scripted commands on a virtual 60 Hz clock."""

    def __init__(self, obj: str, seed: int = 0) -> None:
        self.config = full_config(**{"seed": seed, "sim.object": obj})
        self.t_s = 0.0
        self.robot = make_robot(checked(self.config), now=lambda: self.t_s)
        self.robot.connect()
        self.world: SimWorld = self.robot.sim_world
        found = [o for o in self.world.objects if isinstance(o, BuriedObject)]
        self.obj: BuriedObject | None = found[0] if found else None
        self.detector: ContactDetector | None = None
        self.above = self.config["poses"]["above_bin"]
        self.surface_z_mm = float(self.config["media"]["surface_z_mm"])

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.t_s += DT_S
            self.robot.step(DT_S)

    def until(self, done: Any, timeout_s: float = 20.0) -> None:
        t0 = self.t_s
        while not done():
            assert self.t_s - t0 < timeout_s, "timed out"
            self.step()

    def move_to(self, x: float, y: float, z: float, speed_mm_s: float = 100.0) -> None:
        self.robot.arm.move_linear(Pose(x, y, z, *self.above[3:]), speed_mm_s, 600.0)
        self.step()
        self.until(lambda: not self.robot.arm.is_moving())

    def approach_and_reference(self) -> None:
        self.move_to(*self.above[:3], speed_mm_s=200.0)
        self.robot.gripper.move(50.0, 100.0)
        self.step(30)
        frames, last = [], -1
        while len(frames) < 10:
            self.step()
            frame = self.robot.tactile.latest()
            if frame.frame_number != last and frame.image.any():
                frames.append(frame.image)
                last = frame.frame_number
        self.detector = ContactDetector(Reference.from_frames(frames), ContactParams(),
                                        mm_per_px=self.robot.tactile.mm_per_px)

    def insert(self, depth_mm: float = 12.0) -> None:
        self.move_to(self.above[0], self.above[1], self.surface_z_mm - depth_mm, 20.0)

    def area_px(self) -> int:
        assert self.detector is not None
        return self.detector.measure(self.robot.tactile.latest().image).area_px

    def close_on(self, target_px: float = 5500.0, timeout_s: float = 12.0) -> list[tuple]:
        """Closes at 25 Hz steps until the contact area reaches ``target_px``; returns
        (width, area) per frame. Stops at 2 mm without contact."""
        g, trace, last = self.robot.gripper, [], -1
        t0 = self.t_s
        while self.t_s - t0 < timeout_s:
            frame = self.robot.tactile.latest()
            if frame.frame_number != last:
                last = frame.frame_number
                area = self.area_px()
                width = g.state().width_mm
                trace.append((width, area))
                if area >= target_px or (area == 0 and width <= 2.0):
                    break
                g.move(max(0.0, width - (0.6 if area == 0 else 0.15)), 15.0)
            self.step()
        return trace

    def lift(self, height_mm: float = 60.0) -> None:
        p = self.robot.arm.tcp_pose()
        self.move_to(p.x_mm, p.y_mm, p.z_mm + height_mm, 30.0)

    def stroke(self, left_mm: float, right_mm: float) -> None:
        self.robot.fingers.set_targets(left_mm=left_mm, right_mm=right_mm)
        self.step()
        self.until(lambda: not self.robot.fingers.is_moving(), 10.0)

    def rub(self, cycles: int, stroke_mm: float, mid_mm: float = 15.0) -> None:
        for _ in range(cycles):
            self.stroke(mid_mm + stroke_mm / 2, mid_mm - stroke_mm / 2)
            self.stroke(mid_mm - stroke_mm / 2, mid_mm + stroke_mm / 2)

    def grasp_in_rice(self) -> list[tuple]:
        self.approach_and_reference()
        self.insert()
        return self.close_on()


# --------------------------------------------------------------------------- catalogue


def test_catalogue_has_the_ten_objects_of_table_i(base_config):
    objects = checked(base_config).objects
    assert set(objects) == set(TABLE_I)
    golf = objects["golf_ball"]
    assert golf.size_mm == (41.0, 41.0, 41.0) and golf.shape == "sphere"
    for name in ("tree_seed_1", "tree_seed_2"):
        assert 9.0 <= objects[name].size_mm[0] <= 11.0  # "around 10 mm"
    for name in ("almond", "peanut", "strawberry"):
        spec = objects[name]
        assert spec.size_mm[0] > 1.3 * spec.size_mm[2] or spec.irregularity > 0.05


def test_every_catalogue_field_is_commented():
    text = (ROOT / "configs" / "objects.yaml").read_text()
    body = text.split("\nobjects:\n", 1)[1].split("\nsim:\n", 1)[0]
    fields = [line for line in body.splitlines() if re.match(r"^    \w+:", line)]
    assert len(fields) >= 80
    assert all("#" in line for line in fields), [line for line in fields if "#" not in line]


def test_default_object_is_a_sphere_and_media_match_the_bin(base_config):
    assert base_config["sim"]["object"] == "pla_ball_1"
    lines = (ROOT / "configs" / "default.yaml").read_text().splitlines()
    assert "objects.yaml" in next(line for line in lines if line.startswith("include:"))
    world = SimWorld.from_config(checked(base_config))
    (obj,) = world.objects
    assert obj.spec.shape == "sphere"
    assert checked(base_config).media.surface_z_mm == pytest.approx(world.cell.rice_surface_z_mm)


@pytest.mark.parametrize(("sets", "key"), [
    (["media.surface_z_mm=40.0"], "media.surface_z_mm"),
    (["objects.almond.mass_g=-1", "sim.object=almond"], "objects.almond.mass_g"),
    (["objects.peanut.size_mm=[10, 20, 5]", "sim.object=peanut"], "objects.peanut.size_mm"),
    (["objects.golf_ball.colour=white", "sim.object=golf_ball"], "objects.golf_ball.colour"),
    (["objects.soft_ball.texture.kind=velvet", "sim.object=soft_ball"],
     "objects.soft_ball.texture.kind"),
    (["media.grain_relief_mm=5.0"], "media.grain_relief_mm"),
    (["sim.object=teapot"], "sim.object"),
])
def test_bad_catalogue_or_media_value_names_the_key(sets, key):
    with pytest.raises(InputError) as info:  # when the configuration loads, before any robot
        load_config(None, sets)
    (error,) = info.value.diagnostics
    assert error.message.startswith(f"{key}: ") and error.file.startswith("--set")


def test_scene_types_still_resolve_next_to_the_catalogue():
    world = SimWorld.from_config(load_config(None, ["sim.object=sphere"]).settings)
    (ball,) = world.objects
    assert not isinstance(ball, BuriedObject) and ball.grip_width_mm == 16.0


def test_unknown_object_lists_the_catalogue():
    with pytest.raises(InputError) as info:
        full_config(**{"sim.object": "teapot"})
    message = info.value.diagnostics[0].message
    assert "golf_ball" in message and "sphere" in message


# --------------------------------------------------------------------------- burial


def test_object_is_buried_below_above_bin_with_seeded_jitter(base_config):
    positions = []
    for seed in range(6):
        world = SimWorld.from_config(checked({**base_config, "seed": seed}))
        (obj,) = world.objects
        x, y, z = obj.position_mm
        above = base_config["poses"]["above_bin"]
        assert math.hypot(x - above[0], y - above[1]) <= 3.0
        assert z == pytest.approx(32.0 - 12.0, abs=1.0)
        positions.append((x, y, z))
    assert len(set(positions)) == 6
    again = SimWorld.from_config(checked({**base_config, "seed": 3})).objects[0].position_mm
    assert tuple(again) == positions[3]


def test_golf_ball_rests_on_the_bin_floor(base_config):
    golf = {**base_config, "sim": {**base_config["sim"], "object": "golf_ball"}}
    world = SimWorld.from_config(checked(golf))
    assert world.objects[0].position_mm[2] == pytest.approx(2.0 + 20.5)


def test_none_leaves_the_bin_empty(base_config):
    world = SimWorld.from_config(checked({**base_config, "sim": {**base_config["sim"], "object": "none"}}))
    assert world.objects == []


# --------------------------------------------------------------------------- grasp


def test_closing_on_the_buried_object_stops_at_its_width_with_growing_contact():
    cell = Cell("pla_ball_1", seed=1)
    trace = cell.grasp_in_rice()
    assert cell.obj is not None and cell.obj.held
    areas = [a for _, a in trace]
    assert areas[-1] >= 5500
    touching = [a for w, a in trace if a > 0]
    assert len(touching) >= 3 and touching == sorted(touching)  # grows as the WSG closes
    first = next(w for w, a in trace if a > 0)
    assert first == pytest.approx(cell.obj.width_mm, abs=0.8)
    assert cell.robot.gripper.state().width_mm > 18.0  # stopped on the 20 mm ball


def test_force_limited_close_stops_at_the_objects_width():
    cell = Cell("pla_ball_2", seed=2)
    cell.approach_and_reference()
    cell.insert()
    cell.robot.gripper.move(0.0, 20.0)
    cell.step(240)
    state = cell.robot.gripper.state()
    assert cell.obj is not None and cell.obj.held
    # The motor's force limit stops it a few mm into the soft gel and pad, never through.
    assert cell.obj.width_mm - 3.0 < state.width_mm < cell.obj.width_mm
    assert state.force_n == pytest.approx(20.0, rel=0.01)
    assert cell.area_px() > 5500


def test_empty_bin_gives_no_contact_down_to_two_millimetres():
    cell = Cell("none")
    assert cell.obj is None
    trace = cell.grasp_in_rice()
    assert trace[-1][0] <= 2.0
    assert all(area == 0 for _, area in trace)
    assert cell.robot.gripper.state().force_n == 0.0


def test_too_shallow_an_insertion_misses_the_object():
    cell = Cell("tree_seed_2", seed=0)
    cell.approach_and_reference()
    cell.insert(depth_mm=-5.0)  # fingertips above the rice
    trace = cell.close_on()
    assert trace[-1][0] <= 2.0 and all(area == 0 for _, area in trace)
    assert cell.obj is not None and cell.obj.state == "buried"


# --------------------------------------------------------------------------- lift


def test_firm_grip_lifts_the_object_out_of_the_rice():
    cell = Cell("golf_ball", seed=0)
    cell.grasp_in_rice()
    z0 = cell.obj.position_mm[2]
    cell.lift(60.0)
    assert cell.obj.held
    assert cell.obj.position_mm[2] == pytest.approx(z0 + 60.0, abs=0.5)
    assert cell.area_px() > 3000


def test_loose_grip_drops_it_on_the_way_up():
    cell = Cell("golf_ball", seed=0)
    cell.grasp_in_rice()
    # Barely touching: 0.01 mm of squeeze is ~0.1 N, less than the rice's drag and the weight.
    cell.robot.gripper.move(cell.obj.width_mm - 0.01, 5.0)
    cell.step(30)
    cell.lift(60.0)
    assert cell.obj.outcome == "dropped"
    # The rice's drag pulls it out of the fingers: it stays in (or falls back onto) the rice.
    assert cell.obj.state in ("buried", "resting")
    assert cell.obj.position_mm[2] <= cell.surface_z_mm
    assert cell.world.cell.in_bin_footprint(*cell.obj.position_mm[:2])
    assert cell.area_px() == 0


def test_released_object_falls_to_the_table():
    cell = Cell("pla_ball_3", seed=0)
    cell.grasp_in_rice()
    cell.lift(60.0)
    place = cell.config["poses"]["place_a"]
    cell.move_to(*place[:3], speed_mm_s=150.0)
    assert cell.obj.held
    assert cell.obj.position_mm[0] == pytest.approx(place[0], abs=3.5)
    cell.robot.gripper.move(50.0, 100.0)
    cell.step(60)
    assert cell.obj.outcome == "released" and cell.obj.state == "resting"
    assert cell.obj.position_mm[2] == pytest.approx(15.0)  # its radius above the table


# --------------------------------------------------------------------------- rub


def test_rub_strokes_remove_grains_deterministically():
    def run() -> tuple[list[int], bytes]:
        cell = Cell("soft_ball", seed=4)
        cell.grasp_in_rice()
        cell.lift(60.0)
        cell.stroke(15.0, 15.0)
        counts = [len(cell.obj.grains)]
        for _ in range(3):
            cell.rub(1, 6.0)
            counts.append(len(cell.obj.grains))
        assert cell.obj.held
        return counts, cell.robot.tactile.latest().image.tobytes()

    counts, image = run()
    assert counts[0] >= 5
    assert counts == sorted(counts, reverse=True) and counts[-1] < counts[0]
    assert run() == (counts, image)


def test_strokes_count_and_removal_depends_on_stroke_length(base_config):
    def removed(stroke_mm: float) -> float:
        out = []
        for seed in range(8):
            cell = Cell("soft_ball", seed=seed)
            cell.world.step(DT_S)
            obj = cell.obj
            obj.state = "held"
            obj.place_grains(20, np.random.default_rng(seed))
            obj._fingers = (15.0, 15.0, 0.0, 0.0)
            obj._rel_mm = obj._stroke_start = 0.0
            before = len(obj.grains)
            for rel in np.linspace(0.0, 2 * stroke_mm, 20):
                obj._track_stroke(float(rel))
            obj._track_stroke(2 * stroke_mm)
            assert obj.strokes == 1
            out.append(before - len(obj.grains))
        return float(np.mean(out))

    assert removed(2.0) < removed(10.0)


def test_sphere_keeps_its_width_as_it_rolls_an_ellipsoid_does_not():
    widths = {}
    for name, seed in (("pla_ball_1", 1), ("peanut", 0)):
        cell = Cell(name, seed=seed)
        cell.approach_and_reference()
        cell.insert()
        # A firm grip, so the peanut comes up out of the rice (the perception reads a textured
        # shell's whole contact, and 5500 px of it is a light hold).
        cell.close_on(7000.0)
        cell.lift(30.0)
        cell.stroke(15.0, 15.0)
        cell.obj.grains.clear()
        cell.obj._update_grain_contact()
        seen = []
        for left, right in ((17.0, 13.0), (13.0, 17.0)):
            cell.robot.fingers.set_targets(left_mm=left, right_mm=right)
            for _ in range(40):
                cell.step()
                seen.append(cell.obj.width_mm)
        widths[name] = seen
    assert max(widths["pla_ball_1"]) - min(widths["pla_ball_1"]) < 1e-6
    assert max(widths["peanut"]) - min(widths["peanut"]) > 0.3


def test_rolling_moves_the_contact_on_the_gel():
    cell = Cell("pla_ball_1", seed=1)
    cell.grasp_in_rice()
    cell.lift(30.0)
    cell.stroke(15.0, 15.0)
    before = cell.obj._contact_on_gel()
    cell.stroke(18.0, 12.0)
    after = cell.obj._contact_on_gel()
    assert after[1] - before[1] == pytest.approx(-3.0, abs=1e-6)  # (dR - dL) / 2
    assert cell.obj.held


def test_loose_grip_drops_the_object_during_a_rub():
    cell = Cell("golf_ball", seed=0)
    cell.grasp_in_rice()
    cell.lift(60.0)
    cell.stroke(15.0, 15.0)
    assert cell.obj.held
    cell.robot.gripper.move(cell.obj.width_mm - 0.005, 5.0)
    cell.rub(2, 8.0)
    assert cell.obj.outcome == "dropped" and not cell.obj.held


def test_too_tight_a_grip_turns_a_nut_out_of_the_grip():
    outcomes = []
    for seed in range(4):
        cell = Cell("almond", seed=seed)
        cell.grasp_in_rice()
        cell.lift(40.0)
        cell.stroke(15.0, 15.0)
        if not cell.obj.held:
            continue
        cell.robot.gripper.move(0.0, 20.0)  # squeeze with the motor's full force
        cell.rub(3, 6.0)
        outcomes.append(cell.obj.outcome)
    assert "squeezed out" in outcomes


# --------------------------------------------------------------------------- geometry


@pytest.mark.parametrize("angle_rad", [0.3, 0.8, 1.4])
def test_ellipsoid_width_follows_the_roll(angle_rad):
    shape = geo.Shape((14.0, 6.5, 6.0))
    # Long axis along y, short along g: rolling about x turns the long axis toward g.
    r = ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    rolled = geo.matmul(geo.rotation(geo.X, angle_rad), r)
    expect = 2 * math.sqrt((6.0 * math.cos(angle_rad)) ** 2 + (14.0 * math.sin(angle_rad)) ** 2)
    assert shape.width_mm(rolled) == pytest.approx(expect)
    d = 1e-5
    slope = (shape.width_mm(geo.matmul(geo.rotation(geo.X, d), rolled))
             - shape.width_mm(geo.matmul(geo.rotation(geo.X, -d), rolled))) / (2 * d)
    assert shape.width_slope(rolled, geo.X) == pytest.approx(slope, rel=1e-4)
    sphere = geo.Shape((10.0, 10.0, 10.0))
    assert sphere.width_mm(rolled) == pytest.approx(20.0)
    assert sphere.width_slope(rolled, geo.X) == pytest.approx(0.0, abs=1e-9)


def test_settle_turns_toward_the_narrow_side_until_friction_holds():
    shape = geo.Shape((11.5, 6.5, 4.25))
    r = geo.matmul(geo.rotation(geo.Y, 0.9), ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0)))
    settled = shape.settle(r, 0.3)
    assert shape.width_mm(settled) < shape.width_mm(r)
    grad = math.hypot(shape.width_slope(settled, geo.X), shape.width_slope(settled, geo.Y))
    assert grad <= 0.3 * shape.width_mm(settled)


# --------------------------------------------------------------------------- rendering


def test_gel_map_of_the_held_object_has_its_texture_and_stuck_grains():
    cell = Cell("golf_ball", seed=0)
    cell.grasp_in_rice()
    world, obj = cell.world, cell.obj
    obj.grains.clear()
    obj._update_grain_contact()
    smooth = obj._capture(world, 0.3, textured=False).render()
    dimpled = obj._capture(world, 0.3).render()
    assert np.count_nonzero(dimpled > 0) < 0.9 * np.count_nonzero(smooth > 0)  # dimples lift off
    obj.place_grains(3, np.random.default_rng(0))
    grainy = obj._capture(world, 0.3).render()
    # Grains press oval patches (a 6.5 x 2.5 mm grain covers ~3000 px at full press) deeper
    # than the dimpled surface around them.
    assert np.count_nonzero(grainy > dimpled + 0.05) > 800
    assert 41.0 < obj.width_mm <= 41.0 + 0.5  # bearing grains hold it off by up to their relief


def test_world_steps_render_nothing_until_a_frame_is_read():
    cell = Cell("pla_ball_1", seed=1)
    cell.grasp_in_rice()
    tactile = cell.robot.tactile  # the simulated GelSight counts what it renders
    cell.stroke(15.0, 15.0)
    before = tactile.renders
    for _ in range(120):  # the world alone (Robot.step also watches the camera's health)
        cell.robot.sim_world.step(DT_S)
    assert tactile.renders == before
    cell.robot.tactile.latest()
    cell.robot.tactile.latest()
    assert tactile.renders == before + 1


# --------------------------------------------------------------------------- determinism


def test_same_seed_gives_the_same_trial():
    def run(seed: int) -> tuple:
        cell = Cell("strawberry", seed=seed)
        trace = cell.grasp_in_rice()
        cell.lift(60.0)
        cell.stroke(15.0, 15.0)
        cell.rub(2, 8.0)
        frame = cell.robot.tactile.latest().image
        return (tuple(trace), tuple(cell.obj.log), cell.obj.outcome, len(cell.obj.grains),
                frame.tobytes())

    first = run(5)
    assert run(5) == first
    assert run(6) != first


# --------------------------------------------------------------------------- data sets


def test_grasp_images_are_labelled_pairs_near_c_desired(base_settings):
    pairs = grasp_images("pla_ball_1", seed=1, settings=base_settings, target_area_px=5500.0, count=2)
    assert len(pairs) == 2
    for frame, reference in pairs:
        assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
        assert reference.shape == (240, 320, 3) and reference.dtype == np.uint8
        detector = ContactDetector(Reference.from_frames([reference]), ContactParams(),
                                   mm_per_px=0.0634)
        assert detector.measure(frame).area_px == pytest.approx(5500, rel=0.15)
    assert not np.array_equal(pairs[0][0], pairs[1][0])  # another roll and offset
    again = grasp_images("pla_ball_1", seed=1, settings=base_settings, target_area_px=5500.0, count=2)
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(pairs, again, strict=True))


def test_grasp_images_take_their_target_as_an_argument_not_from_the_controller(base_settings):
    """The simulator knows no controller setting: the MPC's section is not read."""
    elsewhere = base_settings.model_copy(update={"mpc": None})
    (frame, _), = grasp_images("pla_ball_1", seed=1, settings=elsewhere, target_area_px=5500.0)
    (same, _), = grasp_images("pla_ball_1", seed=1, settings=base_settings, target_area_px=5500.0)
    (smaller, _), = grasp_images("pla_ball_1", seed=1, settings=base_settings, target_area_px=2500.0)
    assert np.array_equal(frame, same) and not np.array_equal(frame, smaller)
    with pytest.raises(ValueError, match="target_area_px"):
        grasp_images("pla_ball_1", seed=1, settings=base_settings, target_area_px=float("nan"))


def test_grasp_images_with_grains_and_a_measured_area(base_settings):
    def measured(frame: np.ndarray, reference: np.ndarray) -> float:
        detector = ContactDetector(Reference.from_frames([reference]), ContactParams(),
                                   mm_per_px=0.0634)
        return float(detector.measure(frame).area_px)

    (clean, ref), = grasp_images("peanut", seed=2, settings=base_settings, target_area_px=5500.0)
    (grainy, _), = grasp_images("peanut", seed=2, settings=base_settings, target_area_px=5500.0, grains=4,
                                measure_area=measured)
    assert not np.array_equal(clean, grainy)
    assert measured(grainy, ref) == pytest.approx(5500, rel=0.1)
    with pytest.raises(ConfigFieldError):
        grasp_images("teapot", seed=0, settings=base_settings, target_area_px=5500.0)


def test_closed_fingers_arriving_at_the_object_do_not_grip_it():
    cell = Cell("pla_ball_2", seed=0)
    cell.move_to(*cell.above[:3], speed_mm_s=200.0)
    cell.robot.gripper.move(10.0, 100.0)  # narrower than the 25 mm ball
    cell.step(30)
    cell.insert()
    assert cell.robot.gripper.state().width_mm == pytest.approx(10.0)
    assert cell.robot.gripper.state().force_n == 0.0 and cell.obj.state == "buried"


@pytest.mark.parametrize("irregularity", [0.0, 0.12])
def test_width_slope_matches_the_width_it_differentiates(irregularity):
    shape = geo.Shape((17.5, 15.0, 13.5), irregularity=irregularity, name="strawberry")
    r = geo.orthonormalise(geo.matmul(geo.rotation(geo.Y, 0.7),
                                      geo.matmul(geo.rotation(geo.X, -0.4),
                                                 geo.rotation(geo.G, 1.1))))
    d = 1e-6
    for axis in (geo.X, geo.Y):
        numeric = (shape.width_mm(geo.matmul(geo.rotation(axis, d), r))
                   - shape.width_mm(geo.matmul(geo.rotation(axis, -d), r))) / (2 * d)
        assert shape.width_slope(r, axis) == pytest.approx(numeric, rel=1e-5, abs=1e-7)
    assert shape.width_slope(r, geo.G) == 0.0
