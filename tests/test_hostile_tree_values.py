"""Tree values beyond the configured safety limits, and names given twice, are refused by
``validate`` before a device moves: one located error at the value (exit status 2), naming the
limit's key (tests/hostile.py runs each case as its own process).

Values that pass: within the limits, at a limit, a ``{key}`` (checked when the node starts and by
the safety layer), a limit widened by ``--set``, and ``name:`` inside a leaf's mapping.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import pytest
from hostile import cli, refused

from bt_gripper.engine.config import load_config
from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.registry import builtin_registry
from bt_gripper.errors import InputError

HOME = "[-300, -400, 300, 180, 0, 0]"


class Case(NamedTuple):
    id: str
    node: str  # the root node, in flow style
    gist: str  # words of the message
    at: tuple[int, int]  # line and column of the error in t.yaml
    sets: tuple[str, ...] = ()


def skill(name: str, with_: str) -> str:
    return f"{{skill: {name}, with: {{{with_}}}}}"


# Each tree is `name: t` then `root: NODE` on line 2; a value's column is counted in NODE.
def case(id_: str, node: str, gist: str, value: str, *sets: str) -> Case:
    return Case(id_, node, gist, (2, len("root: ") + node.index(value) + 1), sets)


ARM_SPEED = "(limits.arm.max_speed_mm_s), got"
GRIPPER_SPEED = "(limits.gripper.max_speed_mm_s), got"
CASES = [
    case(
        "move_to speed 500",
        skill("move_to", f"pose: {HOME}, speed_mm_s: 500"),
        f"move_to.speed_mm_s: expected at most 250 mm/s {ARM_SPEED} 500",
        "500",
    ),
    case("move_relative speed", skill("move_relative", "dz_mm: 5, speed_mm_s: 251"), ARM_SPEED, "251"),
    case("lift speed", skill("lift", "speed_mm_s: 999"), "lift.speed_mm_s: expected at most 250", "999"),
    case("home speed", skill("home", "speed_mm_s: 300"), ARM_SPEED, "300"),
    case("media speed", skill("insert_into_media", "approach_speed_mm_s: 400"), ARM_SPEED, "400"),
    case(
        "scoop descent",
        skill("scoop", "descend_speed_mm_s: 199"),
        "descend_speed_mm_s",
        "199",
        "limits.arm.max_speed_mm_s=150",
    ),
    case(
        "flip turn speed",
        skill("flip", "turn_speed_deg_s: 200"),
        ARM_SPEED,
        "200",
        "limits.arm.max_speed_mm_s=100",
    ),
    case(
        "explore push speed",
        skill("explore_push", "axis: x, target_px: 100, push_speed_mm_s: 240"),
        ARM_SPEED,
        "240",
        "limits.arm.max_speed_mm_s=100",
    ),
    case(
        "rotate_card lower speed",
        skill("rotate_card", "lower_speed_mm_s: 90"),
        ARM_SPEED,
        "90",
        "limits.arm.max_speed_mm_s=50",
    ),
    case(
        "insert_card approach",
        skill("insert_card", "pose: home, approach_speed_mm_s: 240"),
        ARM_SPEED,
        "240",
        "limits.arm.max_speed_mm_s=200",
    ),
    case(
        "open_gripper speed",
        skill("open_gripper", "speed_mm_s: 399"),
        GRIPPER_SPEED,
        "399",
        "limits.gripper.max_speed_mm_s=100",
    ),
    case(
        "release speed",
        skill("release", "speed_mm_s: 150"),
        GRIPPER_SPEED,
        "150",
        "limits.gripper.max_speed_mm_s=100",
    ),
    case(
        "mpc approach speed",
        skill("mpc_grasp", "approach_speed_mm_s: 90"),
        GRIPPER_SPEED,
        "90",
        "limits.gripper.max_speed_mm_s=50",
    ),
    case(
        "scoop closing speed",
        skill("scoop", "speed_mm_s: 90"),
        GRIPPER_SPEED,
        "90",
        "limits.gripper.max_speed_mm_s=50",
    ),
    case(
        "open_gripper width",
        skill("open_gripper", "width_mm: 60"),
        "open_gripper.width_mm: expected a number in [0, 50] mm (limits.gripper.width_mm), got 60",
        "60",
        "limits.gripper.width_mm=[0, 50]",
    ),
    case(
        "release width below",
        skill("release", "width_mm: 2"),
        "(limits.gripper.width_mm), got 2",
        "2",
        "limits.gripper.width_mm=[5, 68]",
    ),
    case(
        "flip opening",
        skill("flip", "open_mm: 30"),
        "(limits.gripper.width_mm)",
        "30",
        "limits.gripper.width_mm=[0, 20]",
    ),
    case(
        "mpc min width",
        skill("mpc_grasp", "min_width_mm: 1"),
        "(limits.gripper.width_mm)",
        "1",
        "limits.gripper.width_mm=[3, 68]",
    ),
    case(
        "fingers stroke",
        skill("set_fingers", "left_mm: 25"),
        "set_fingers.left_mm: expected a number in [0, 20] mm (limits.fingers.stroke_mm), got 25",
        "25",
        "limits.fingers.stroke_mm=[0, 20]",
    ),
    case(
        "fingers angle",
        skill("set_fingers", "right_deg: -40"),
        "(limits.fingers.angle_deg), got -40",
        "-40",
        "limits.fingers.angle_deg=[-30, 30]",
    ),
    case(
        "scoop servo angle",
        skill("scoop", "angle_deg: 40"),
        "(limits.fingers.angle_deg)",
        "40",
        "limits.fingers.angle_deg=[-30, 30]",
    ),
    case(
        "rub centre",
        skill("rub", "centre_mm: 25"),
        "(limits.fingers.stroke_mm)",
        "25",
        "limits.fingers.stroke_mm=[0, 20]",
    ),
    case(
        "pose x outside",
        skill("move_to", "pose: [-700, -400, 300, 180, 0, 0]"),
        "move_to.pose: expected x_mm in [-650, 100] (limits.arm.workspace_mm.x), got -700",
        "[-700",
    ),
    case(
        "pose y outside",
        skill("move_to", "pose: [-300, 0, 300, 180, 0, 0]"),
        "(limits.arm.workspace_mm.y), got 0",
        "[-300, 0",
    ),
    case(
        "pose z below the table",
        skill("move_to", "pose: [-300, -400, 0, 180, 0, 0]"),
        "(limits.arm.workspace_mm.z), got 0",
        "[-300, -400, 0",
    ),
    case(
        "insert_card pose",
        skill("insert_card", "pose: [-300, -400, 700, 180, 0, 0]"),
        "insert_card.pose: expected z_mm in [0.5, 600]",
        "[-300",
    ),
    case(
        "a default beyond the limit",
        "{skill: lift}",
        "lift.speed_mm_s: the default: expected at most 20 mm/s (limits.arm.max_speed_mm_s), got 30.0",
        "lift",
        "limits.arm.max_speed_mm_s=20",
    ),
    case(
        "a $params value",
        "{skill: lift, with: {speed_mm_s: $params.s}}",
        "lift.speed_mm_s: expected at most 250 mm/s",
        "$params.s",
    ),
    case(
        "a subtree's $params value",
        "{subtree: {use: up, with: {s: 260}}}",
        "lift.speed_mm_s: expected at most 250",
        "260",
    ),
    case("a decimal beyond", skill("move_to", f"pose: {HOME}, speed_mm_s: 250.001"), ARM_SPEED, "250.001"),
]
#: extra top-level keys of each tree (params and subtrees for the $params cases)
EXTRA = {
    "a $params value": "params: {s: 300}\n",
    "a subtree's $params value": (
        "subtrees:\n  up: {params: {s: 1}, root: {skill: lift, with: {speed_mm_s: $params.s}}}\n"
    ),
}
NAMES = [
    Case(
        "a wait named twice",
        "{name: a, wait: {seconds: 1, name: b}}",
        "wait: name given twice, here inside the mapping and beside 'wait' at line 2, column 8",
        (2, 36),
    ),
    Case(
        "a set named twice", "{name: a, set: {key: k, value: 1, name: b}}", "set: name given twice", (2, 41)
    ),
    Case(
        "a check named twice",
        "{check: {key: k, exists: true, name: b}, name: a}",
        "beside 'check' at line 2, column 48",
        (2, 38),
    ),
    Case(
        "a subtree named twice",
        "{subtree: {use: s, name: b}, name: a}",
        "subtree: name given twice, here inside the mapping and beside 'subtree' at line 2, column 36",
        (2, 26),
    ),
    Case(
        "a retry named twice",
        "{name: a, retry: {attempts: 1, name: b, child: {wait: {seconds: 0}}}}",
        "retry: name given twice",
        (2, 38),
    ),
    Case(
        "names inside that clash",
        "{sequence: [{wait: {seconds: 0, name: w}}, {set: {key: k, value: 1, name: w}}]}",
        "duplicate name 'w' among the children",
        (2, 81),
    ),
    Case(
        "a bad name inside",
        "{wait: {seconds: 0, name: a/b}}",
        "name: expected a non-empty name without '/'",
        (2, 33),
    ),
]


def tree_text(c: Case) -> str:
    extra = EXTRA.get(c.id, "")
    if c.id.startswith("a subtree named"):
        extra = "subtrees:\n  s: {root: {wait: {seconds: 0}}}\n"
    return f"name: t\nroot: {c.node}\n{extra}"


@pytest.mark.parametrize("c", CASES + NAMES, ids=[c.id for c in CASES + NAMES])
def test_validate_refuses_the_value_at_its_place(c: Case, tmp_path: Path) -> None:
    (tmp_path / "t.yaml").write_text(tree_text(c), encoding="utf-8")
    sets = [a for s in c.sets for a in ("--set", s)]
    match = refused(cli(tmp_path, "validate", "t.yaml", *sets), place="t.yaml", contains=c.gist)
    at = (int(match["line"]), int(match["col"]))
    if c.id == "a subtree's $params value":
        assert at == (4, 63), match.string  # where the parameter is used, in the subtree
    else:
        assert at == c.at, match.string


def test_enough_cases() -> None:
    assert len(CASES) + len(NAMES) >= 35


ALLOWED = {
    "at the limit": skill("move_to", f"pose: {HOME}, speed_mm_s: 250"),
    "a reference, checked at start": "{sequence: [{set: {key: v, value: 500}}, "
    + skill("lift", "speed_mm_s: '{v}'")
    + "]}",
    "a named pose": skill("move_to", "pose: above_bin"),
    "the box's corner": skill("move_to", "pose: [100, -150, 600, 0, 0, 0]"),
    "names inside leaves": "{sequence: [{wait: {seconds: 0, name: w}}, {set: {key: k, value: 1, name: x}}, "
    "{check: {key: k, equals: 1, name: y}}, {subtree: {use: s, name: z}}]}",
}


@pytest.mark.parametrize("node", list(ALLOWED.values()), ids=list(ALLOWED))
def test_values_within_the_limits_and_names_inside_pass(node: str, tmp_path: Path) -> None:
    (tmp_path / "t.yaml").write_text(
        f"name: t\nroot: {node}\nsubtrees:\n  s: {{root: {{wait: {{seconds: 0}}}}}}\n", encoding="utf-8"
    )
    outcome = cli(tmp_path, "validate", "t.yaml")
    assert outcome.code == 0, outcome.describe()


def test_a_limit_widened_by_set_lets_the_value_pass(tmp_path: Path) -> None:
    (tmp_path / "t.yaml").write_text(f"name: t\nroot: {skill('lift', 'speed_mm_s: 300')}\n", encoding="utf-8")
    assert cli(tmp_path, "validate", "t.yaml").code == 2
    outcome = cli(tmp_path, "validate", "t.yaml", "--set", "limits.arm.max_speed_mm_s=400")
    assert outcome.code == 0, outcome.describe()


def test_a_name_inside_a_leaf_is_the_node_name_in_the_loaded_tree() -> None:
    text = (
        "name: t\nsubtrees:\n  s: {root: {wait: {seconds: 0}}}\nroot:\n  sequence:\n"
        "    - wait: {seconds: 0, name: settle}\n    - set: {key: k, value: 1, name: note}\n"
        "    - check: {key: k, equals: 1, name: noted}\n    - subtree: {use: s, name: inner}\n"
    )
    tree = TreeLoader(builtin_registry(), {}, search_path=[]).load_text(text)
    assert tree.paths() == [
        "sequence",
        "sequence/settle",
        "sequence/note",
        "sequence/noted",
        "sequence/inner",
    ]
    assert tree.resolved()["root"]["sequence"]["children"][0] == {"wait": {"name": "settle", "seconds": 0}}


def test_a_limit_refusal_in_the_loader_names_every_value() -> None:
    """All values beyond the limits of one file are reported at once, each at its place."""
    lift, home = skill("lift", "speed_mm_s: 300"), skill("home", "speed_mm_s: 260")
    text = f"name: t\nroot:\n  sequence:\n    - {lift}\n    - {home}\n"
    with pytest.raises(InputError) as info:
        TreeLoader(builtin_registry(), load_config().data, search_path=[]).load_text(text, "t.yaml")
    assert [(d.line, d.col) for d in info.value.diagnostics] == [(4, 40), (5, 40)]
