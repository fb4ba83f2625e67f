"""The dataflow check at load: every reference and required skill input is written before it is read."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
from doubles import registry

from bt_gripper.cli import main
from bt_gripper.engine.config import load_config
from bt_gripper.engine.loader import LoadedTree, TreeLoader
from bt_gripper.engine.registry import builtin_registry
from bt_gripper.errors import InputError

ROOT = Path(__file__).resolve().parent.parent


def load(text: str, tmp_path: Path | None = None, **files: str) -> LoadedTree:
    base = None
    if tmp_path is not None:
        base = tmp_path
        for name, body in files.items():
            (base / name).write_text(textwrap.dedent(body), encoding="utf-8")
    loader = TreeLoader(
        registry(), {"poses": {"home": [0, 0, 0, 0, 0, 0]}}, search_path=[base] if base else []
    )
    return loader.load_text(textwrap.dedent(text), "t.yaml", base)


def errors(text: str, tmp_path: Path | None = None, **files: str) -> list[str]:
    return [f"{d.line}:{d.col}: {d.message}" for d in load(text, tmp_path, **files).dataflow_errors]


def warnings(text: str) -> list[str]:
    return [f"{d.line}:{d.col}: {d.message}" for d in load(text).warnings]


def test_sequence_earlier_sibling_writes_and_a_typo_gets_a_did_you_mean() -> None:
    ok = """\
        name: t
        root:
          sequence:
            - set: {key: grasp.width_mm, value: 20}
            - set: {key: out, value: "{grasp.width_mm}"}
        """
    assert errors(ok) == [] and warnings(ok) == []
    typo = ok.replace('"{grasp.width_mm}"', '"{grasp.widht_mm}"')
    assert errors(typo) == [
        "5:30: set.value: blackboard key 'grasp.widht_mm' is read here, but no node writes it before "
        "(did you mean 'grasp.width_mm'?)"
    ]


def test_a_read_before_the_write_in_a_sequence_is_an_error() -> None:
    text = """\
        name: t
        root:
          sequence:
            - wait: {seconds: "{plan.wait_s}"}
            - set: {key: plan.wait_s, value: 1}
        """
    (error,) = errors(text)
    assert error.startswith("4:23: wait.seconds: blackboard key 'plan.wait_s' is read here")


def test_the_blackboard_section_and_skill_outputs_are_writers() -> None:
    text = """\
        name: t
        blackboard: {tactile.reference: 0}
        root:
          sequence:
            - skill: typed
              with: {depth_mm: 1}
            - set: {key: a, value: "{classification.label}"}
            - set: {key: b, value: "{typed.depth_mm}"}
        """
    assert errors(text) == [] and warnings(text) == []


def test_a_required_skill_input_must_be_written_first() -> None:
    text = "name: t\nroot:\n  skill: typed\n  with: {depth_mm: 1}\n"
    assert errors(text) == [
        "3:10: typed: input 'reference': blackboard key 'tactile.reference' is read here, "
        "but no node writes it before"
    ]


def test_an_optional_skill_input_is_not_an_error() -> None:
    from bt_gripper.engine.registry import Registry
    from bt_gripper.engine.skill import Skill
    from bt_gripper.engine.spec import Manifest, Port

    class Optional(Skill):
        MANIFEST = Manifest(
            "optional_input", "reads a key if it is there", inputs={"hint": Port("x.hint", "", False)}
        )

    reg = Registry()
    reg.register(Optional)
    tree = TreeLoader(reg, {}, search_path=[]).load_text("name: t\nroot: {skill: optional_input}\n")
    assert tree.dataflow_errors == [] and tree.warnings == []


def test_selector_a_later_child_cannot_rely_on_an_earlier_ones_writes() -> None:
    text = """\
        name: t
        root:
          selector:
            - sequence:
                - set: {key: plan.depth_mm, value: 3}
                - check: {key: plan.ok, exists: true}
            - set: {key: out, value: "{plan.depth_mm}"}
        """
    assert errors(text) == []
    (warning,) = warnings(text)
    assert warning.startswith(
        "7:30: set.value: blackboard key 'plan.depth_mm' is written only in some branches"
    )


def test_after_a_selector_a_key_written_in_one_branch_warns_and_in_every_branch_is_sure() -> None:
    one_branch = """\
        name: t
        root:
          sequence:
            - selector:
                - set: {key: k, value: 1}
                - wait: {seconds: 0}
            - set: {key: out, value: "{k}"}
        """
    assert errors(one_branch) == []
    assert [w.split(": ", 1)[0] for w in warnings(one_branch)] == ["7:30"]
    every_branch = one_branch.replace("- wait: {seconds: 0}", "- set: {key: k, value: 2}")
    assert errors(every_branch) == [] and warnings(every_branch) == []


def test_parallel_siblings_are_not_ordered_but_the_parallel_writes_for_what_follows() -> None:
    text = """\
        name: t
        root:
          sequence:
            - parallel:
                children:
                  - set: {key: left, value: 1}
                  - set: {key: right, value: "{left}"}
            - set: {key: out, value: "{right}"}
        """
    assert errors(text) == []
    assert [w.split(": ", 1)[0] for w in warnings(text)] == ["7:38"]
    one = text.replace("children:", "success: one\n                children:")
    # success: one -> neither child's writes are sure afterwards
    assert [w.split(": ", 1)[0] for w in warnings(one)] == ["8:38", "9:30"]


def test_inverter_and_force_success_make_writes_unsure_but_retry_passes_them() -> None:
    text = """\
        name: t
        root:
          sequence:
            - force_success: {set: {key: a, value: 1}}
            - retry: {attempts: 2, child: {set: {key: b, value: 1}}}
            - set: {key: out, value: ["{a}", "{b}"]}
        """
    assert errors(text) == []
    (warning,) = warnings(text)
    assert "'a' is written only in some branches" in warning


def test_a_check_exists_guard_does_not_write() -> None:
    text = """\
        name: t
        root:
          guard:
            condition: {check: {key: plan.x, exists: true}}
            child: {set: {key: out, value: "{plan.x}"}}
        """
    (error,) = errors(text)
    assert "'plan.x' is read here, but no node writes it before" in error


def test_subtree_remap_maps_reads_to_the_callers_keys(tmp_path: Path) -> None:
    text = """\
        name: t
        subtrees:
          probe:
            root: {set: {key: probe.result, value: "{probe.input}"}}
        root:
          sequence:
            - set: {key: left.input, value: 1}
            - subtree: {use: probe, remap: {probe: left}}
            - set: {key: out, value: "{left.result}"}
            - subtree: {use: probe, remap: {probe: right}}
        """
    (error,) = errors(text)
    assert error.startswith("4:44: set.value: blackboard key 'right.input' is read here, but no node writes")


def test_a_file_subtree_reads_what_the_caller_wrote(tmp_path: Path) -> None:
    text = """\
        name: t
        root:
          sequence:
            - set: {key: task.n, value: 2}
            - subtree: {use: inner.yaml, with: {label: x}}
        """
    inner = "name: inner\nparams: {label: a}\nroot: {set: {key: result.label, value: '{task.n}'}}\n"
    assert errors(text, tmp_path, **{"inner.yaml": inner}) == []


def test_strict_loading_makes_dataflow_errors_load_errors() -> None:
    text = "name: t\nroot:\n  sequence:\n    - wait: {seconds: 0}\n    - set: {key: a, value: '{nope}'}\n"
    assert len(TreeLoader(registry(), {}, search_path=[]).load_text(text, "t.yaml").dataflow_errors) == 1
    with pytest.raises(InputError) as info:
        TreeLoader(registry(), {}, search_path=[], strict_dataflow=True).load_text(text, "t.yaml")
    assert [(d.line, d.col) for d in info.value.diagnostics] == [(5, 28)]


def test_the_shipped_trees_have_no_dataflow_findings() -> None:
    for name in ("singulation", "singulation_no_hold"):
        tree = TreeLoader(builtin_registry(), load_config().data).load(name)
        assert tree.dataflow_errors == [] and tree.warnings == [], name


def test_validate_prints_warnings_and_exits_0_and_errors_exit_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "warn.yaml").write_text(
        "name: warn\nroot:\n  sequence:\n    - selector: [{set: {key: k, value: 1}}, {wait: {seconds: 0}}]\n"
        "    - set: {key: out, value: '{k}'}\n",
        encoding="utf-8",
    )
    (tmp_path / "typo.yaml").write_text(
        "name: typo\nroot:\n  sequence:\n    - set: {key: grasp.width_mm, value: 1}\n"
        "    - wait: {seconds: '{grasp.widht_mm}'}\n",
        encoding="utf-8",
    )
    assert main(["validate", "warn.yaml"]) == 0
    err = capsys.readouterr().err
    assert "warn.yaml:5:30: warning: set.value: blackboard key 'k' is written only in some branches" in err
    assert main(["validate", "typo.yaml"]) == 2
    err = capsys.readouterr().err
    assert "typo.yaml:5:23: error: wait.seconds: blackboard key 'grasp.widht_mm' is read here" in err
    assert "did you mean 'grasp.width_mm'?" in err
