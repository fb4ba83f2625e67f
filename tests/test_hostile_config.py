"""Hostile configuration: a bad value in any section, written in a config file or with --set, is
one error line at the value (FILE:LINE:COL), naming its key and the value, with exit status 2,
before anything runs (tests/hostile.py runs each case as its own process)."""

from __future__ import annotations

from pathlib import Path

import pytest
from _configs import loopback_hardware
from hostile import cli, refused

GOOD = "name: good\nroot: {wait: {seconds: 0.05}}\n"

# config file text, the line of the bad value, words of the message (the key and the gist)
FILE_CASES: dict[str, tuple[str, int, str]] = {
    "rate zero": ("rate_hz: 0\n", 1, "rate_hz: expected a number in (0, 1000], got 0"),
    "rate nan": ("rate_hz: .nan\n", 1, "rate_hz: expected a number in (0, 1000], got nan (not a finite"),
    "rate inf": ("rate_hz: .inf\n", 1, "rate_hz: expected a number in (0, 1000], got inf"),
    "rate quoted": ("rate_hz: '60'\n", 1, "rate_hz: expected a number in (0, 1000], got '60'"),
    "rate bool": ("rate_hz: true\n", 1, "rate_hz: expected a number in (0, 1000], got True"),
    "seed negative": ("seed: -1\n", 1, "seed: expected an integer >= 0, got -1"),
    "seed fraction": ("seed: 1.5\n", 1, "seed: expected an integer >= 0, got 1.5"),
    "backend typo": ("backend: rael\n", 1,
                     "backend: expected one of sim, real, emulated, got 'rael' (did you mean 'real'?)"),
    "backend list": ("backend: [sim]\n", 1, "backend: expected one of sim, real, emulated, got ['sim']"),
    "records dir empty": ("records:\n  dir: ''\n", 2, "records.dir: expected a non-empty string, got ''"),
    "records not a map": ("records: runs\n", 1, "records: expected a mapping, got 'runs'"),
    "trees path empty": ("trees:\n  path: []\n", 2, "trees.path: expected a list, got []"),
    "faults a map": ("faults: {}\n", 1, "faults: expected a list, got an empty mapping"),
    "fault kind": ("faults:\n  - {kind: meteor, at_s: 1}\n", 2,
                   "faults[0].kind: expected one of gripper_link_drop"),
    "fault no start": ("faults:\n  - {kind: camera_stall}\n", 2, "faults[0]: give exactly one of at_s"),
    "fault two starts": ("faults:\n  - {kind: camera_stall, at_s: 1, probability: 2}\n", 2,
                         "faults[0]: give exactly one of at_s"),
    "fault duration": ("faults:\n  - {kind: camera_stall, at_s: 1, duration_s: 0}\n", 2,
                       "faults[0].duration_s: expected a number > 0, got 0"),
    "mpc horizon": ("mpc:\n  horizon: 1\n", 2, "mpc.horizon: expected an integer in [2, 200], got 1"),
    "mpc typo": ("mpc:\n  horizn: 30\n", 2, "mpc.horizn: unknown key (did you mean 'horizon'?)"),
    "mpc width order": ("mpc:\n  limits:\n    width_mm: [60, 10]\n", 3,
                        "mpc.limits.width_mm: expected [low, high] with low < high, got [60, 10]"),
    "mpc lookahead": ("mpc:\n  goal_lookahead_s: 5\n", 2,
                      "mpc.goal_lookahead_s: expected a value <= the horizon"),
    "mpc polishing": ("mpc:\n  solver:\n    polishing: 'yes'\n", 3,
                      "mpc.solver.polishing: expected true or false"),
    "mpc set-point": ("mpc:\n  c_desired_px: -1\n", 2, "mpc.c_desired_px: expected a number > 0, got -1"),
    "mpc not a map": ("mpc: 5\n", 1, "mpc: expected a mapping, got 5"),
    "contact method": ("tactile:\n  contact:\n    method: deep\n", 3,
                       "tactile.contact.method: expected one of difference, depth, got 'deep' "
                       "(did you mean 'depth'?)"),
    "depth without table": ("tactile:\n  contact:\n    method: depth\n", 3,
                            "tactile.contact.calibration: method: depth needs a calibration"),
    "depth table missing": ("tactile:\n  contact: {method: depth, calibration: /nowhere/cal.npz}\n", 2,
                            "tactile.contact.calibration: /nowhere/cal.npz: no such calibration file"),
    "depth table of the real sensor": ("tactile:\n  contact: {method: depth, calibration: default}\n", 2,
                                       "use calibration: sim"),
    "even window": ("tactile:\n  contact:\n    local_max_px: 24\n", 3,
                    "tactile.contact.local_max_px: expected an odd integer, got 24"),
    "canny order": ("tactile:\n  card:\n    canny_low: 50\n", 3,
                    "tactile.card.canny_low: expected a value <= canny_high"),
    "rub servo": ("rub:\n  small_object_servo_deg: 90\n", 2,
                  "rub.small_object_servo_deg: expected a number in [0, 45], got 90"),
    "rub word": ("rub:\n  kp: steep\n", 2, "rub.kp: expected a number, got 'steep'"),
    "arm speed": ("limits:\n  arm:\n    max_speed_mm_s: 0\n", 3,
                  "limits.arm.max_speed_mm_s: expected a number > 0, got 0"),
    "workspace order": ("limits:\n  arm:\n    workspace_mm:\n      x: [100, -650]\n", 4,
                        "limits.arm.workspace_mm.x: expected [low, high] with low <= high, got [100, -650]"),
    "width one number": ("limits:\n  gripper:\n    width_mm: [0]\n", 3,
                         "limits.gripper.width_mm: expected [low, high], low <= high, got [0]"),
    "angle item": ("limits:\n  fingers:\n    angle_deg: [-45, a]\n", 3,
                   "limits.fingers.angle_deg[1]: expected a number, got 'a'"),
    "limits typo": ("limits:\n  fingerz: {}\n", 2, "limits.fingerz: unknown key (did you mean 'fingers'?)"),
    "pose five numbers": ("poses:\n  home: [-300, -400, 300, 180, 0]\n", 2,
                          "poses.home: expected [x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg], got "
                          "[-300, -400, 300, 180, 0]"),
    "pose outside": ("poses:\n  place_a: [-250, -680, 900, 180, 0, 0]\n", 2,
                     "poses.place_a: z_mm=900 is outside limits.arm.workspace_mm.z [0.5, 600]"),
    "sim start width": ("sim:\n  gripper:\n    start_width_mm: 90\n", 3,
                        "sim.gripper.start_width_mm: expected a number in [0, 68], got 90"),
    "sim resolution": ("sim:\n  tactile:\n    resolution_px: [320, 4]\n", 3,
                       "sim.tactile.resolution_px[1]: expected an integer >= 8, got 4"),
    "sim rice depth": ("sim:\n  cell:\n    bin:\n      rice_depth_mm: 99\n", 4,
                       "sim.cell.bin.rice_depth_mm: expected a number in [0, 55], got 99"),
    "sim slot": ("sim:\n  cell:\n    card_reader:\n      slot_mm: [100, 1.5]\n", 4,
                 "sim.cell.card_reader.slot_mm: the slot [100.0, 1.5] must fit inside the body"),
    "scene type": ("sim:\n  scene:\n    - {type: teapot}\n", 3,
                   "sim.scene[0].type: unknown scene object type 'teapot'"),
    "scene value": ("sim:\n  scene:\n    - {type: sphere, radius_mm: -1}\n", 3,
                    "sim.scene[0].radius_mm: expected a number > 0, got -1"),
    "scene key": ("sim:\n  scene:\n    - {type: box, colour: red}\n", 3, "sim.scene[0].colour: unknown key"),
    "scene buried": ("sim:\n  scene:\n    - {type: buried_object}\n", 3,
                     "sim.scene[0].type: buried_object is created from the objects: catalogue"),
    "scene not a list": ("sim:\n  scene: sphere\n", 2, "sim.scene: expected a list, got 'sphere'"),
    "start pose": ("sim:\n  arm:\n    start_pose: nowhere\n", 3,
                   "sim.arm.start_pose: unknown pose 'nowhere'"),
    "sim object": ("sim:\n  object: teapot\n", 2, "sim.object: unknown object 'teapot'"),
    "sim typo": ("sim:\n  gripper:\n    lag: 0.05\n", 3,
                 "sim.gripper.lag: unknown key (did you mean 'lag_s'?)"),
    "card gaps": ("sim:\n  card:\n    stand_gap_mm: 0.2\n", 3,
                  "sim.card.stand_gap_mm: must exceed pin_gap_mm (0.5 mm)"),
    "card slip": ("sim:\n  card:\n    push_slip: [0, 1.5]\n", 3,
                  "sim.card.push_slip: expected shares in [0, 1)"),
    "rice surface": ("media:\n  surface_z_mm: 50\n", 2,
                     "media.surface_z_mm: 50 mm does not match the simulated bin"),
    "grain order": ("media:\n  grain_size_mm: [2, 6.5, 2.5]\n", 2,
                    "media.grain_size_mm: expected the sizes longest first"),
    "object mass": ("objects:\n  almond:\n    mass_g: 0\n", 3,
                    "objects.almond.mass_g: expected a number in (0, 500], got 0"),
    "object sizes": ("objects:\n  almond:\n    size_mm: [10, 20, 5]\n", 3,
                     "objects.almond.size_mm: expected the sizes longest first"),
    "object texture": ("objects:\n  almond:\n    texture: {kind: velvet}\n", 3,
                       "objects.almond.texture.kind: expected one of smooth"),
    "skill setting": ("skills:\n  home:\n    width_mm: 99\n", 3,
                      "skills.home.width_mm: expected a number in [0, 68] mm, got 99"),
    "shared setting": ("skills:\n  frame_wait_s: 0\n", 2,
                       "skills.frame_wait_s: expected a number in (0, 60] s, got 0"),
    "skill typo": ("skills:\n  homee: {}\n", 2, "skills.homee: unknown setting (did you mean 'home'?)"),
    "cap zero": ("inputs:\n  rows: 0\n", 2, "inputs.rows: expected an integer > 0, got 0"),
    "cap typo": ("inputs:\n  rowz: 5\n", 2, "inputs.rowz: unknown cap (did you mean 'rows'?)"),
    "caps not a map": ("inputs: 5\n", 1, "inputs: expected a mapping of caps, got 5"),
    "section typo": ("limitz: {arm: {}}\n", 1, "limitz: unknown config section (did you mean 'limits'?)"),
    "real without its section": ("backend: real\n", 1, "real: backend: real needs the real: section"),
}


@pytest.fixture
def cell(tmp_path: Path) -> Path:
    (tmp_path / "good.yaml").write_text(GOOD, encoding="utf-8")
    return tmp_path


@pytest.mark.parametrize("case", list(FILE_CASES), ids=list(FILE_CASES))
def test_a_bad_config_value_is_one_line_at_the_value(cell: Path, case: str) -> None:
    text, line, words = FILE_CASES[case]
    (cell / "cfg.yaml").write_text(text, encoding="utf-8")
    outcome = cli(cell, "validate", "good.yaml", "--config", "cfg.yaml")
    match = refused(outcome, place="cfg.yaml", contains=words)
    assert int(match["line"]) == line


# --set KEY=VALUE: the place is the --set itself
SET_CASES: dict[str, tuple[str, str]] = {
    "nested value": ("sim.gripper.lag_s=-1", "sim.gripper.lag_s: expected a number >= 0, got -1"),
    "list item": ("faults=[{kind: camera_stall, at_s: .nan}]",
                  "faults[0].at_s: expected a number >= 0, got nan (not a finite number)"),
    "a section replaced": ("mpc=[1, 2]", "mpc: expected a mapping, got [1, 2]"),
    "real not a map": ("real=5", "real: expected a mapping, got 5"),
    "scene of a word": ("sim.scene=[sphere]", "sim.scene[0]: expected a mapping with a 'type', got 'sphere'"),
}


@pytest.mark.parametrize("case", list(SET_CASES), ids=list(SET_CASES))
def test_a_bad_set_value_is_one_line_at_the_set(cell: Path, case: str) -> None:
    text, words = SET_CASES[case]
    outcome = cli(cell, "--tree", "good.yaml", "--no-record", "--set", text)
    refused(outcome, place=f"--set {text}", contains=words)


def test_a_bad_value_in_the_real_cell_is_located_in_its_file(cell: Path) -> None:
    hardware = loopback_hardware(cell)  # addresses at 127.0.0.1: nothing connects
    text = hardware.read_text(encoding="utf-8").replace("    port: 1000 ", "    port: 0    ")
    hardware.write_text(text, encoding="utf-8")
    line = next(n for n, row in enumerate(text.splitlines(), 1) if row.startswith("    port: 0"))
    match = refused(cli(cell, "validate", "good.yaml", "--config", hardware.name), place=hardware.name,
                    contains="real.gripper.port: expected an integer in [1, 65535], got 0")
    assert int(match["line"]) == line
