"""Every validation error of a tree file, with its line and column, all errors in one pass."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
from doubles import registry

from bt_gripper.engine.loader import TreeLoader
from bt_gripper.errors import InputError

CONFIG = {
    "poses": {"home": [0, 0, 300, 180, 0, 0], "above_bin": [400, 0, 200, 180, 0, 0]},
    "mpc": {"c_desired": 5500},
}


def errors_of(tmp_path: Path, text: str, name: str = "tree.yaml", **files: str) -> list[str]:
    trees = tmp_path / "trees"
    trees.mkdir(exist_ok=True)
    for fname, body in files.items():
        (trees / fname).write_text(textwrap.dedent(body), encoding="utf-8")
    path = trees / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    loader = TreeLoader(registry(), CONFIG, search_path=[trees])
    with pytest.raises(InputError) as info:
        loader.load(str(path))
    return [f"{d.line}:{d.col}: {d.message}" for d in info.value.diagnostics]


def one_error(tmp_path: Path, text: str, **files: str) -> str:
    errors = errors_of(tmp_path, text, **files)
    assert len(errors) == 1, errors
    return errors[0]


CASES = {
    "yaml syntax": ("name: t\nroot: {sequence: [\n", "3:1: YAML syntax error"),
    "yaml tag": (
        "name: t\nroot: !!python/object:os.system {}\n",
        "2:7: YAML tags are not allowed: '!!python/object:os.system'",
    ),
    "custom tag": (
        "name: t\nroot:\n  wait: {seconds: !secs 3}\n",
        "3:19: YAML tags are not allowed: '!secs'",
    ),
    "empty": ("", "1:1: file is empty"),
    "document not a mapping": ("- a\n- b\n", "1:1: a tree file must be a mapping"),
    "root not a mapping": ("name: t\nroot: [a]\n", "2:7: a node must be a mapping with one kind key"),
    "missing name": ("root: {wait: {seconds: 1}}\n", "1:1: missing 'name'"),
    "bad name": ("name: My Tree\nroot: {wait: {seconds: 1}}\n", "1:7: name: expected [a-z0-9_]+"),
    "missing root": ("name: t\n", "1:1: missing 'root'"),
    "unknown top key": (
        "name: t\nrot: {}\nroot: {wait: {seconds: 1}}\n",
        "2:1: unknown top-level key 'rot' (did you mean 'root'?)",
    ),
    "unknown kind": (
        "name: t\nroot:\n  sequense: {children: [{wait: {seconds: 1}}]}\n",
        "3:3: unknown node kind 'sequense' (did you mean 'sequence'?)",
    ),
    "two kind keys": (
        "name: t\nroot:\n  wait: {seconds: 1}\n  set: {key: a, value: 1}\n",
        "4:3: node has two kind keys: 'wait' and 'set'",
    ),
    "retry attempts type": (
        "name: t\nroot:\n  retry: {attempts: two, child: {wait: {seconds: 1}}}\n",
        "3:21: retry.attempts: expected an integer >= 1, got 'two'",
    ),
    "retry attempts range": (
        "name: t\nroot:\n  retry: {attempts: 0, child: {wait: {seconds: 1}}}\n",
        "3:21: retry.attempts: expected an integer >= 1, got 0",
    ),
    "timeout range": (
        "name: t\nroot:\n  timeout: {seconds: 0, child: {wait: {seconds: 1}}}\n",
        "3:22: timeout.seconds: expected a number > 0 s, got 0",
    ),
    "repeat times": (
        "name: t\nroot:\n  repeat: {times: always, child: {wait: {seconds: 1}}}\n",
        "3:19: repeat.times: expected an integer >= 1 or forever, got 'always'",
    ),
    "unknown skill": (
        "name: t\nroot:\n  skill: scriptd\n",
        "3:10: unknown skill 'scriptd' (did you mean 'scripted'?)",
    ),
    "skill param type": (
        "name: t\nroot:\n  skill: typed\n  with: {depth_mm: 5, c_desired: high}\n",
        "4:34: typed.c_desired: expected a number > 0, got 'high'",
    ),
    "skill param range": (
        "name: t\nroot:\n  skill: typed\n  with: {depth_mm: 45}\n",
        "4:20: typed.depth_mm: expected a number in [0, 30] mm, got 45",
    ),
    "skill param choice": (
        "name: t\nroot:\n  skill: typed\n  with: {depth_mm: 5, axis: z}\n",
        "4:29: typed.axis: expected one of x, y, got 'z'",
    ),
    "skill param unknown": (
        "name: t\nroot:\n  skill: typed\n  with: {depth_mm: 5, cycels: 2}\n",
        "4:23: typed: unknown parameter 'cycels' (did you mean 'cycles'?)",
    ),
    "skill param missing": (
        "name: t\nroot:\n  skill: typed\n",
        "3:10: typed: missing required parameter 'depth_mm'",
    ),
    "unknown pose": (
        "name: t\nroot:\n  skill: typed\n  with: {depth_mm: 5, pose: above_bn}\n",
        "4:29: typed.pose: unknown pose 'above_bn' (did you mean 'above_bin'?)",
    ),
    "skill out unknown": (
        "name: t\nroot:\n  skill: typed\n  with: {depth_mm: 5}\n  out: {lable: x}\n",
        "5:9: typed: no output 'lable' (did you mean 'label'?)",
    ),
    "unresolved params": (
        "name: t\nparams: {depth: 3}\nroot:\n  wait: {seconds: $params.dept}\n",
        "4:19: wait.seconds: unresolved '$params.dept' (did you mean 'depth'?)",
    ),
    "unresolved config": (
        "name: t\nroot:\n  wait: {seconds: $config.mpc.c_desird}\n",
        "3:19: wait.seconds: unresolved '$config.mpc.c_desird': no key 'c_desird' under mpc",
    ),
    "duplicate siblings": (
        "name: t\nroot:\n  sequence:\n    children:\n      - {wait: {seconds: 1}, name: w}\n"
        "      - {wait: {seconds: 1}, name: w}\n",
        "6:36: duplicate name 'w' among the children",
    ),
    "subtree not found": ("name: t\nroot:\n  subtree: grasp\n", "3:12: subtree 'grasp' not found"),
    "composite children": (
        "name: t\nroot:\n  sequence: {children: []}\n",
        "3:24: sequence.children: expected a non-empty list of nodes",
    ),
    "unknown key in composite": (
        "name: t\nroot:\n  sequence: {chidren: [{wait: {seconds: 1}}]}\n",
        "3:14: sequence: unknown key 'chidren' (did you mean 'children'?)",
    ),
    "check two ops": (
        "name: t\nroot:\n  check: {key: a, equals: 1, less: 2}\n",
        "3:30: check: expected exactly one of",
    ),
    "duplicate yaml key": ("name: t\nname: u\nroot: {wait: {seconds: 1}}\n", "2:1: duplicate key 'name'"),
}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_each_error_is_located(tmp_path: Path, case: str) -> None:
    text, expected = CASES[case]
    error = one_error(tmp_path, text)
    assert error.startswith(expected.split(": ", 1)[0] + ": "), error
    assert expected.split(": ", 1)[1] in error


def test_all_errors_of_a_file_in_one_pass(tmp_path: Path) -> None:
    errors = errors_of(
        tmp_path,
        """\
        name: t
        root:
          sequence:
            children:
              - skill: rubb
              - wait: {seconds: -1}
              - retry: {attempts: 0, child: {skill: typed, with: {depth_mm: high}}}
        """,
    )
    assert [e.split(": error")[0].split(": ")[0] for e in errors] == ["5:16", "6:25", "7:27", "7:69"]


def test_include_cycle_between_files(tmp_path: Path) -> None:
    error = one_error(
        tmp_path,
        "name: t\nroot:\n  subtree: a\n",
        **{"a.yaml": "name: a\nroot:\n  subtree: b\n", "b.yaml": "name: b\nroot:\n  subtree: a\n"},
    )
    assert "subtree include cycle" in error and "a.yaml -> b.yaml -> a.yaml" in error


def test_local_subtree_recursion_is_a_cycle(tmp_path: Path) -> None:
    error = one_error(
        tmp_path,
        """\
        name: t
        subtrees:
          loop:
            root: {subtree: loop}
        root: {subtree: loop}
        """,
    )
    assert error.startswith("4:21:") and "subtree include cycle" in error


def test_subtree_file_outside_the_search_path(tmp_path: Path) -> None:
    (tmp_path / "evil.yaml").write_text("name: evil\nroot: {wait: {seconds: 1}}\n", encoding="utf-8")
    error = one_error(tmp_path, "name: t\nroot:\n  subtree: ../evil.yaml\n")
    assert error.startswith("3:12:") and "outside the trees search path" in error


def test_errors_inside_an_included_file_name_that_file(tmp_path: Path) -> None:
    trees = tmp_path / "trees"
    trees.mkdir()
    (trees / "inner.yaml").write_text("name: inner\nroot:\n  wiat: {seconds: 1}\n", encoding="utf-8")
    (trees / "outer.yaml").write_text("name: outer\nroot: {subtree: inner}\n", encoding="utf-8")
    with pytest.raises(InputError) as info:
        TreeLoader(registry(), CONFIG, search_path=[trees]).load(str(trees / "outer.yaml"))
    (d,) = info.value.diagnostics
    assert d.file.endswith("inner.yaml") and (d.line, d.col) == (3, 3)


def test_file_over_one_mebibyte_is_refused(tmp_path: Path) -> None:
    big = "name: t\nroot: {wait: {seconds: 1}}\n" + "# padding\n" * 110_000
    assert one_error(tmp_path, big).startswith("1:1: file is larger than 1024 KiB")


def test_nesting_deeper_than_64_nodes_is_refused(tmp_path: Path) -> None:
    node = "{wait: {seconds: 1}}"
    for _ in range(70):
        node = "{inverter: {child: " + node + "}}"
    error = one_error(tmp_path, f"name: t\nroot: {node}\n")
    assert "nested deeper than 64 levels" in error


def test_deep_yaml_is_refused_before_the_composer(tmp_path: Path) -> None:
    error = one_error(tmp_path, "name: t\nroot: " + "[" * 5000 + "\n")
    # our depth check, or the pure-Python scanner's own limit where libyaml is absent
    assert "nesting deeper than" in error or "exceeded maximum nesting depth" in error


def test_subtree_with_unknown_parameter(tmp_path: Path) -> None:
    error = one_error(
        tmp_path,
        """\
        name: t
        subtrees:
          grasp:
            params: {c_desired: 5000}
            root: {wait: {seconds: 1}}
        root:
          subtree: {use: grasp, with: {c_desire: 1}}
        """,
    )
    assert error.startswith("7:32:") and "unknown parameter 'c_desire' (did you mean 'c_desired'?)" in error
