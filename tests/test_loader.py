"""Loading trees: names, values, references, subtrees with ``with:`` and ``remap:``, outputs."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
from doubles import registry
from py_trees import common

from bt_gripper.engine.harness import DryRun
from bt_gripper.engine.loader import TreeLoader

S, F = common.Status.SUCCESS, common.Status.FAILURE
CONFIG = {"poses": {"home": [0, 0, 300, 180, 0, 0]}, "mpc": {"c_desired": 5500}, "rate_hz": 50}


def load(text: str, tmp_path: Path | None = None, **files: str) -> DryRun:
    base = None
    if tmp_path is not None:
        base = tmp_path / "trees"
        base.mkdir(exist_ok=True)
        for name, body in files.items():
            (base / name).write_text(textwrap.dedent(body), encoding="utf-8")
    loader = TreeLoader(registry(), CONFIG, search_path=[base] if base else [])
    tree = loader.load_text(textwrap.dedent(text), "<test>", base)
    return DryRun(tree, config=CONFIG)


def test_default_names_are_deterministic_and_unique_among_siblings() -> None:
    text = """\
        name: t
        root:
          sequence:
            children:
              - skill: scripted
              - skill: scripted
              - skill: typed
                with: {depth_mm: 1}
              - wait: {seconds: 0}
              - {set: {key: a, value: 1}, name: mine}
              - retry: {attempts: 2, child: {skill: scripted}}
        """
    paths = load(text).tree.paths()
    assert paths == [
        "sequence",
        "sequence/scripted_1",
        "sequence/scripted_2",
        "sequence/typed",
        "sequence/wait",
        "sequence/mine",
        "sequence/retry",
        "sequence/retry/scripted",
    ]
    assert load(text).tree.paths() == paths  # the same on every load


def test_rate_defaults_to_the_config_and_tree_overrides_it() -> None:
    assert load("name: t\nroot: {wait: {seconds: 0}}\n").tree.rate_hz == 50
    assert load("name: t\nrate_hz: 25\nroot: {wait: {seconds: 0}}\n").tree.rate_hz == 25


def test_params_config_and_defaults_reach_the_skill() -> None:
    run = load("""\
        name: t
        params: {depth_mm: 12}
        root:
          skill: typed
          with: {depth_mm: $params.depth_mm, c_desired: $config.mpc.c_desired}
        """)
    node = run.node("typed")
    assert node._raw_params["depth_mm"] == 12 and node._raw_params["c_desired"] == 5500
    assert node._raw_params["cycles"] == 3  # manifest default
    assert run.tick() is S
    assert run.bb["typed.depth_mm"] == 12


def test_out_renames_by_port_or_by_default_key_and_inputs_read_their_key() -> None:
    run = load("""\
        name: t
        blackboard: {tactile.reference: ref0}
        root:
          skill: typed
          with: {depth_mm: 1}
          out: {label: result.label, typed.depth_mm: result.depth}
        """)
    assert run.tick() is S
    assert run.bb["result.label"] == "seen-ref0" and run.bb["result.depth"] == 1
    assert "classification.label" not in run.bb


def test_blackboard_reference_in_a_skill_is_read_and_checked_at_start() -> None:
    run = load("""\
        name: t
        root:
          sequence:
            children:
              - skill: typed
                with: {depth_mm: "{plan.depth_mm}"}
        """)
    run.bb.set("plan.depth_mm", 99)
    assert run.tick() is F
    expected = "typed.depth_mm: expected a number in [0, 30] mm, got 99 (read from {plan.depth_mm})"
    assert expected in run.feedback("typed")


def test_local_subtree_params_and_remap() -> None:
    run = load("""\
        name: t
        params: {outer_depth: 7}
        subtrees:
          probe:
            params: {depth_mm: 1, label_key: x}
            root:
              sequence:
                children:
                  - skill: typed
                    with: {depth_mm: $params.depth_mm}
                  - set: {key: probe.done, value: true}
        root:
          sequence:
            children:
              - subtree:
                  use: probe
                  with: {depth_mm: $params.outer_depth}
                  remap: {probe: left, typed: left.typed}
              - subtree: probe
                name: second
                remap: {probe.done: right_done}
        """)
    assert run.run().outcome == "success"
    assert run.bb["left.done"] is True and run.bb["right_done"] is True
    assert run.bb["left.typed.depth_mm"] == 7
    assert run.bb["typed.depth_mm"] == 1  # the second instance is not remapped for typed.*
    assert run.tree.paths()[:3] == ["sequence", "sequence/probe", "sequence/probe/typed"]


def test_nested_subtree_remaps_compose() -> None:
    run = load("""\
        name: t
        subtrees:
          inner:
            root: {set: {key: k, value: 1}}
          middle:
            root: {subtree: {use: inner, remap: {k: mid.k}}}
        root:
          subtree: {use: middle, remap: {mid: outer}}
        """)
    run.run()
    assert run.bb.snapshot() == {"outer.k": 1}


def test_file_subtree_from_subfolder(tmp_path: Path) -> None:
    trees = tmp_path / "trees"
    (trees / "parts").mkdir(parents=True)
    (trees / "parts" / "lift.yaml").write_text(
        "name: lift\nparams: {height_mm: 10}\nroot: {set: {key: lift.height_mm, value: $params.height_mm}}\n",
        encoding="utf-8",
    )
    (trees / "common.yaml").write_text(
        "name: common\nblackboard: {common.init: 5}\nroot: {set: {key: common.ran, value: true}}\n",
        encoding="utf-8",
    )
    (trees / "main.yaml").write_text(
        textwrap.dedent("""\
        name: main
        root:
          sequence:
            children:
              - subtree: {use: parts/lift.yaml, with: {height_mm: 42}}
              - subtree: common
        """),
        encoding="utf-8",
    )
    tree = TreeLoader(registry(), CONFIG, search_path=[trees]).load("main")
    run = DryRun(tree, config=CONFIG)
    assert run.run().outcome == "success"
    assert run.bb["lift.height_mm"] == 42 and run.bb["common.ran"] is True and run.bb["common.init"] == 5
    assert sorted(Path(f).name for f in tree.files) == ["common.yaml", "lift.yaml", "main.yaml"]


def test_unquoted_flow_reference_is_read_from_the_blackboard() -> None:
    run = load("name: t\nroot: {set: {key: b, value: {a.x}}}\n")
    run.bb.set("a.x", 3)
    run.tick()
    assert run.bb["b"] == 3


def test_resolved_text_shows_every_resolved_value() -> None:
    run = load("""\
        name: t
        params: {d: 4}
        root:
          timeout:
            seconds: 2
            child: {skill: typed, with: {depth_mm: $params.d, hold: "{go}"}}
        """)
    text = run.tree.resolved_text()
    assert "depth_mm: 4" in text and "hold: '{go}'" in text and "seconds: 2" in text
    assert "$params" not in text


def test_find_by_path_suffix_or_name() -> None:
    run = load("name: t\nroot: {sequence: {children: [{retry: {attempts: 1, child: {skill: scripted}}}]}}\n")
    assert run.node("retry/scripted") is run.node("sequence/retry/scripted") is run.node("scripted")
    with pytest.raises(KeyError, match="no node 'scriptd'"):
        run.node("scriptd")
