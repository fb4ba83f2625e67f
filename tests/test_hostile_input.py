"""Hostile input: every case ends in a located error and exit 2, quickly, with no traceback."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from bt_gripper.cli import main
from bt_gripper.engine import yamlsrc

ROOT = Path(__file__).resolve().parent.parent


def bomb(levels: int = 9, indent: str = "  ") -> str:
    """A "billion laughs": each level aliases the previous one ten times (10**levels values)."""
    lines = [f"{indent}l0: &l0 [{', '.join(['lol'] * 10)}]"]
    for i in range(1, levels):
        lines.append(f"{indent}l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 10)}]")
    return "\n".join(lines) + "\n"


TREE_BOMBS = {
    "params": "name: t\nparams:\n" + bomb() + "root: {wait: {seconds: 1}}\n",
    "with": "name: t\nsubtrees:\n  s:\n    params: {x: 1}\n    root: {wait: {seconds: 1}}\n"
    "root:\n  subtree:\n    use: s\n    with:\n      x:\n" + bomb(indent="        "),
    "blackboard": "name: t\nblackboard:\n" + bomb() + "root: {wait: {seconds: 1}}\n",
}


@pytest.fixture
def cell(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "good.yaml").write_text("name: good\nroot: {wait: {seconds: 0.1}}\n", encoding="utf-8")
    return tmp_path


def validate(cell: Path, text: str, capsys: pytest.CaptureFixture[str], *extra: str) -> str:
    (cell / "t.yaml").write_text(text, encoding="utf-8")
    start = time.perf_counter()
    assert main(["validate", "t.yaml", *extra]) == 2
    assert time.perf_counter() - start < 2.0
    return capsys.readouterr().err


@pytest.mark.parametrize("where", list(TREE_BOMBS))
def test_an_alias_bomb_in_a_tree_is_refused_within_two_seconds(
    cell: Path, capsys: pytest.CaptureFixture[str], where: str
) -> None:
    err = validate(cell, TREE_BOMBS[where], capsys)
    assert "t.yaml:" in err and "expands to more than 200000 values through YAML aliases" in err


def test_an_alias_bomb_in_a_config_file_is_refused(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (cell / "cfg.yaml").write_text("backend: sim\nsim:\n" + bomb(), encoding="utf-8")
    start = time.perf_counter()
    assert main(["validate", "good.yaml", "--config", "cfg.yaml"]) == 2
    assert time.perf_counter() - start < 2.0
    assert "cfg.yaml:" in capsys.readouterr().err


def test_a_run_with_an_alias_bomb_ends_in_two_seconds_as_a_process(cell: Path) -> None:
    (cell / "t.yaml").write_text(TREE_BOMBS["params"], encoding="utf-8")
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(ROOT / "main.py"), "--tree", "t.yaml", "--no-record"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert time.perf_counter() - start < 5.0  # interpreter start and imports included


def test_shared_aliases_below_the_bound_still_load(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = "name: t\nparams:\n" + bomb(levels=3) + "root: {wait: {seconds: 1}}\n"
    (cell / "t.yaml").write_text(text, encoding="utf-8")
    assert main(["validate", "t.yaml"]) == 0


def test_an_alias_that_contains_itself_is_refused(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = validate(cell, "name: t\nparams:\n  a: &a [1, *a]\nroot: {wait: {seconds: 1}}\n", capsys)
    assert "t.yaml:3:6: error: a YAML alias refers to a value that contains it" in err


NON_FINITE = {
    "wait nan": (
        "root: {wait: {seconds: .nan}}",
        "t.yaml:2:24: error: wait.seconds: expected a finite number >= 0, got nan",
    ),
    "wait inf": ("root: {wait: {seconds: .inf}}", "wait.seconds: expected a finite number >= 0, got inf"),
    "delay inf": (
        "root: {delay: {seconds: .inf, child: {wait: {seconds: 0}}}}",
        "delay.seconds: expected a finite number >= 0, got inf",
    ),
    "timeout -inf": (
        "root: {timeout: {seconds: -.inf, child: {wait: {seconds: 0}}}}",
        "timeout.seconds: expected a finite number > 0, got -inf",
    ),
    "skill param": (
        "root: {skill: open_gripper, with: {width_mm: .nan}}",
        "open_gripper.width_mm: expected a finite number in [0, 68], got nan",
    ),
    "pose list": (
        "root: {skill: move_to, with: {pose: [0, 0, .inf, 0, 0, 0]}}",
        "move_to.pose: expected a pose name or [x_mm",
    ),
    "rate": (
        "rate_hz: .nan\nroot: {wait: {seconds: 0}}",
        "rate_hz: expected a number in (0, 1000] Hz, got nan",
    ),
}


@pytest.mark.parametrize("case", list(NON_FINITE))
def test_non_finite_numbers_are_refused_where_a_number_is_meant(
    cell: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    body, expected = NON_FINITE[case]
    err = validate(cell, f"name: t\n{body}\n", capsys)
    assert expected in err and "t.yaml:" in err


def test_the_field_check_is_shared_for_values_read_at_node_start() -> None:
    from bt_gripper.engine.nodes import Wait

    Wait.MANIFEST.check_at_start("seconds", 2.5)
    for bad in (float("nan"), float("inf"), -1, "soon"):
        with pytest.raises(ValueError, match=r"^wait\.seconds: expected a"):
            Wait.MANIFEST.check_at_start("seconds", bad)


def test_a_5000_digit_integer_is_a_located_error(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = validate(
        cell, "name: t\nroot: {retry: {attempts: " + "9" * 5000 + ", child: {wait: {seconds: 0}}}}\n", capsys
    )
    assert "t.yaml:2:26: error: number too long: 5000 digits" in err


def test_a_4000_digit_integer_is_out_of_range_not_a_crash(
    cell: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = validate(
        cell, "name: t\nroot: {retry: {attempts: " + "9" * 4000 + ", child: {wait: {seconds: 0}}}}\n", capsys
    )
    assert "retry.attempts: expected an integer >= 1, got a 4000-digit number" in err


def test_a_300_character_tree_name_is_refused(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = validate(cell, "name: " + "a" * 300 + "\nroot: {wait: {seconds: 0}}\n", capsys)
    assert "t.yaml:1:7: error: name: at most 64 characters" in err


@pytest.mark.parametrize(
    ("name", "shown"),
    [("a\\0b", "U+0000"), ("a\\u202eb", "U+202E"), ("a\\u2066b", "U+2066"), ("a\\tb", "U+0009")],
)
def test_node_names_are_printable_text(
    cell: Path, capsys: pytest.CaptureFixture[str], name: str, shown: str
) -> None:
    err = validate(cell, f'name: t\nroot: {{wait: {{seconds: 0}}, name: "{name}"}}\n', capsys)
    assert f"name: a name is printable text, got the character {shown}" in err


def test_a_very_long_node_name_is_refused(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = validate(cell, "name: t\nroot: {wait: {seconds: 0}, name: " + "n" * 500 + "}\n", capsys)
    assert "a name has at most 200 characters, got 500" in err


def test_a_folder_given_as_tree_says_so(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (cell / "folder").mkdir()
    assert main(["--tree", "folder", "--no-record"]) == 2
    assert "folder:1:1: error: 'folder' is a folder, not a tree file" in capsys.readouterr().err
    assert main(["validate", "folder"]) == 2
    assert "is a folder, not a tree file" in capsys.readouterr().err


@pytest.mark.parametrize("command", [["schema"], ["show", "good.yaml", "--format", "dot"]])
def test_output_to_an_unwritable_place_is_a_located_error(
    cell: Path, capsys: pytest.CaptureFixture[str], command: list[str]
) -> None:
    (cell / "file").write_text("", encoding="utf-8")
    target = str(cell / "file" / "out.json")  # below a file: never writable, even as root
    assert main([*command, "--out", target]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{target}: error: cannot write") and "Traceback" not in err


@pytest.mark.parametrize("value", ["nan", "inf", "0", "-1", "soon"])
def test_max_seconds_must_be_finite_and_positive(
    cell: Path, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--tree", "good.yaml", "--no-record", "--max-seconds", value])
    assert info.value.code == 2
    assert "--max-seconds" in capsys.readouterr().err


def test_the_expansion_bound_is_far_above_real_documents() -> None:
    text = (ROOT / "trees" / "singulation.yaml").read_text(encoding="utf-8")
    value, errors = yamlsrc.parse_text(text, "singulation.yaml")
    assert not errors and value["name"] == "singulation"
    assert 100 * len(text.splitlines()) <= yamlsrc.MAX_EXPANDED_VALUES


def test_record_pointing_at_a_file_or_an_impossible_place_is_a_located_error(
    cell: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (cell / "afile").write_text("", encoding="utf-8")
    assert main(["--tree", "good.yaml", "--record", "afile"]) == 2
    assert "--record afile: error: 'afile' is a file, not a folder" in capsys.readouterr().err
    assert main(["--tree", "good.yaml", "--record", "afile/below"]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert not list(cell.glob(".bt-gripper-probe-*"))
