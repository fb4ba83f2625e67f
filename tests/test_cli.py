"""The command line: run, validate, show, skills, schema; exit statuses and run records."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from doubles import FakeRobot

import bt_gripper.app
from bt_gripper.cli import main

ROOT = Path(__file__).resolve().parent.parent
CONFIG = "backend: sim\nrate_hz: 60\nposes: {home: [-300, -400, 300, 180, 0, 0]}\n"

GOOD = """\
name: good
root:
  sequence:
    children:
      - wait: {seconds: 0.2}
      - set: {key: result.label, value: almond}
"""
FAILING = """\
name: failing
root:
  sequence:
    children:
      - wait: {seconds: 0.1}
      - check: {key: result.label, equals: golf_ball}
"""
THREE_ERRORS = """\
name: three
root:
  sequence:
    children:
      - wiat: {seconds: 1}
      - retry: {attempts: 0, child: {wait: {seconds: 1}}}
      - timeout: {seconds: fast, child: {wait: {seconds: 1}}}
"""


@pytest.fixture
def cell(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    (tmp_path / "cfg.yaml").write_text(CONFIG + f"records: {{dir: {tmp_path / 'runs'}}}\n", encoding="utf-8")
    for name, text in (("good", GOOD), ("failing", FAILING), ("three", THREE_ERRORS)):
        (tmp_path / f"{name}.yaml").write_text(text, encoding="utf-8")
    robot = FakeRobot()
    monkeypatch.setattr(bt_gripper.app, "make_robot", lambda cfg, now: robot)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_run_success_prints_result_and_writes_a_complete_record(
    cell: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["--tree", "good.yaml", "--config", "cfg.yaml"]) == 0
    out = capsys.readouterr().out
    assert "running 'good'" in out and "SUCCESS" in out and "result.label = almond" in out
    (run_dir,) = (cell / "runs").iterdir()
    assert run_dir.name.endswith("-good")
    # ticks.csv (per-tick readings) and tactile/ (decimated frames, when a skill read any): issue 13
    names = {p.name for p in run_dir.iterdir()} - {"tactile"}
    assert names == {"events.jsonl", "summary.json", "tree.yaml", "config.yaml", "ticks.csv"}
    summary = json.loads((run_dir / "summary.json").read_text())
    assert (
        summary["outcome"] == "success"
        and summary["ticks"] == 13
        and summary["tree_time_s"] == pytest.approx(0.2)
    )
    assert set(summary["tick_compute_ms"]) == {"median", "p99", "max"}
    events = [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]
    assert events[0]["kind"] == "start" and events[-1]["kind"] == "end"


def test_run_failure_exits_1_with_the_node_and_reason_in_one_line(
    cell: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["--tree", "failing.yaml", "--config", "cfg.yaml", "--no-record"]) == 1
    captured = capsys.readouterr()
    assert "FAILURE" in captured.out
    assert "sequence/check: 'result.label' is not set" in captured.err
    assert not (cell / "runs").exists()


def test_record_dir_that_holds_a_record_is_refused(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--tree", "good.yaml", "--config", "cfg.yaml", "--record", "r1"]) == 0
    assert (cell / "r1" / "events.jsonl").exists()
    assert main(["--tree", "good.yaml", "--config", "cfg.yaml", "--record", "r1"]) == 2
    assert "already holds a run record" in capsys.readouterr().err


def test_step_mode_ticks_on_enter_and_halts_on_q(
    cell: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    answers = iter(["", "", "q"])
    monkeypatch.setattr("builtins.input", lambda prompt="": next(answers))
    assert main(["--tree", "good.yaml", "--config", "cfg.yaml", "--no-record", "--step"]) == 130
    out = capsys.readouterr().out
    assert "tick 2" in out and "tick 3" not in out and "INTERRUPTED" in out


def _stepped(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], *answers: str
) -> tuple[int, str]:
    replies = iter(answers)
    monkeypatch.setattr("builtins.input", lambda prompt="": next(replies))
    code = main(["--tree", "good.yaml", "--config", "cfg.yaml", "--no-record", "--step"])
    return code, capsys.readouterr().out


def _prompts(out: str) -> list[str]:
    return [line.split()[1] for line in out.splitlines() if line.startswith("tick ")]


def test_step_n_runs_n_ticks_before_the_next_prompt(
    cell: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out = _stepped(monkeypatch, capsys, "n 5", "q")
    assert code == 130 and _prompts(out) == ["0", "5"]


def test_step_until_runs_until_that_node_changes_and_prints_only_the_changes(
    cell: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out = _stepped(monkeypatch, capsys, "until set", "c")
    assert code == 0 and _prompts(out) == ["0", "12"]  # the wait ends at 0.2 s, tick 12
    assert "  sequence/set: INVALID -> SUCCESS" in out and "  sequence/wait: RUNNING -> SUCCESS" in out


def test_step_unknown_answer_gets_a_one_line_help_and_asks_again(
    cell: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out = _stepped(monkeypatch, capsys, "x", "n zero", "q")
    assert code == 130 and _prompts(out) == ["0"]
    assert "not understood: 'x'; Enter: one tick; n N: N ticks; until PATH" in out
    assert "not understood: 'n zero'" in out


def test_max_seconds(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--tree", "good.yaml", "--config", "cfg.yaml", "--no-record", "--max-seconds", "0.1"]) == 1
    assert "stopped after --max-seconds 0.1" in capsys.readouterr().out


def test_validate_reports_three_located_errors_and_exits_2(
    cell: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["validate", "three.yaml", "good.yaml", "--config", "cfg.yaml"]) == 2
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if ": error: " in line]
    assert lines == [
        "three.yaml:5:9: error: unknown node kind 'wiat' (did you mean 'wait'?)",
        "three.yaml:6:27: error: retry.attempts: expected an integer >= 1, got 0",
        "three.yaml:7:28: error: timeout.seconds: expected a number > 0, got 'fast'",
    ]
    assert "ok: good.yaml" in captured.out


def test_validate_as_a_process(cell: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "main.py"), "validate", "three.yaml", "--config", "cfg.yaml"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.count(": error: ") == 3


def test_bad_config_value_exits_2(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--tree", "good.yaml", "--config", "cfg.yaml", "--set", "rate_hz=0"]) == 2
    assert "--set rate_hz=0:1:9: error: rate_hz" in capsys.readouterr().err


def test_unknown_tree_exits_2_with_did_you_mean(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (cell / "trees").mkdir()
    assert main(["--tree", "goood", "--config", "cfg.yaml", "--set", f"trees.path=[{cell / 'trees'}]"]) == 2
    assert "tree file not found" in capsys.readouterr().err


def test_show_text_and_dot(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["show", "good.yaml", "--config", "cfg.yaml", "--format", "ascii"]) == 0
    out = capsys.readouterr().out
    assert "{-} sequence" in out and "--> wait" in out
    assert main(["show", "good.yaml", "--config", "cfg.yaml", "--format", "dot"]) == 0
    assert "digraph" in capsys.readouterr().out


def test_show_png_names_graphviz_when_it_is_missing(
    cell: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert main(["show", "good.yaml", "--config", "cfg.yaml", "--format", "png"]) == 2
    assert "apt-get install graphviz" in capsys.readouterr().err


def test_schema_is_valid_json_schema_and_accepts_the_example_tree(
    cell: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    import yaml

    assert main(["schema", "--config", "cfg.yaml"]) == 0
    schema = json.loads(capsys.readouterr().out)
    jsonschema.Draft7Validator.check_schema(schema)
    validator = jsonschema.Draft7Validator(schema)
    assert not list(validator.iter_errors(yaml.safe_load(GOOD)))
    assert list(validator.iter_errors(yaml.safe_load(THREE_ERRORS)))


def test_schema_from_manifests_checks_skill_parameters() -> None:
    jsonschema = pytest.importorskip("jsonschema")
    import yaml
    from doubles import registry

    from bt_gripper.engine.schema import tree_schema

    validator = jsonschema.Draft7Validator(tree_schema(registry()))
    ok = yaml.safe_load(
        "name: t\nroot: {skill: typed, with: {depth_mm: 3, axis: y, hold: '{go}'}, out: {label: a.b}}\n"
    )
    assert not list(validator.iter_errors(ok))
    for bad in (
        "{skill: typed, with: {depth_mm: 45}}",
        "{skill: typed, with: {depth_mm: 3, axis: z}}",
        "{skill: typed}",
        "{skill: typed, with: {depth_mm: 3, cycels: 1}}",
        "{skill: rubb}",
        "{skill: typed, with: {depth_mm: 3}, out: {lable: x}}",
    ):
        assert list(validator.iter_errors(yaml.safe_load(f"name: t\nroot: {bad}\n"))), bad


def test_replay_prints_the_timeline_and_the_state_at_a_moment(
    cell: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["--tree", "good.yaml", "--config", "cfg.yaml", "--record", "rec"]) == 0
    capsys.readouterr()
    assert main(["replay", "rec"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("good: success after 0.2 s tree time, 13 ticks")
    assert "sequence/wait: INVALID -> RUNNING" in out and "sequence/set: INVALID -> SUCCESS" in out
    assert main(["replay", "rec", "--at", "0.1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1:] == [
        "state at 0.1 s:",
        "sequence [RUNNING]",
        "    wait [RUNNING] -- 0.20 s left",
        "    set [INVALID]",
    ]
    assert main(["replay", "nowhere"]) == 2


@pytest.mark.parametrize(
    "command", [["skills"], ["skills", "--format", "markdown"], ["schema"], ["show", "singulation"]]
)
def test_piping_into_head_prints_no_traceback(command: list[str]) -> None:
    main_py = str(ROOT / "main.py")
    proc = subprocess.run(
        f"{sys.executable} {main_py} {' '.join(command)} | head -n 1",
        shell=True,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert proc.stderr == "" and len(proc.stdout.splitlines()) == 1


def test_show_prints_a_legend_and_dot_names_the_graph_after_the_tree(
    cell: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["show", "good.yaml", "--config", "cfg.yaml", "--format", "ascii"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[-1].startswith("legend: {-} sequence, (-) reactive sequence, {o} selector")
    assert "[o] success, [x] failure, [*] running, [-] not run yet" in out
    assert main(["show", "good.yaml", "--config", "cfg.yaml", "--format", "dot", "--output", "g.dot"]) == 0
    assert (cell / "g.dot").read_text(encoding="utf-8").startswith("digraph good {")


def test_skill_settings_in_the_config_are_checked_like_any_section(
    cell: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for setting, expected in (
        ("skills.home.width_mm=banana", "skills.home.width_mm: expected a number in [0, 68], got 'banana'"),
        ("skills.home.width_mm=90", "skills.home.width_mm: expected a number in [0, 68] mm, got 90"),
        ("skills.home.widht_mm=3", "skills.home.widht_mm: unknown setting (did you mean 'width_mm'?)"),
        (
            "skills.arm_accel_mm_s2=.nan",
            "skills.arm_accel_mm_s2: expected a finite number in (0, 5000], got nan",
        ),
        ("mpc.horizon=banana", "mpc.horizon: expected an integer"),
    ):
        assert main(["validate", "good.yaml", "--config", "cfg.yaml", "--set", setting]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"--set {setting}:1:") and expected in err, err
    assert main(["validate", "good.yaml", "--config", "cfg.yaml", "--set", "skills.home.width_mm=40"]) == 0


def test_skills_json_and_markdown_come_from_the_spec(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["skills", "--format", "json"]) == 0
    skills = {s["name"]: s for s in json.loads(capsys.readouterr().out)}
    width = skills["open_gripper"]["params"]["width_mm"]
    assert width["unit"] == "mm" and width["maximum"] == 68 and width["references"] is True
    assert skills["mpc_grasp"]["inputs"]["reference"] == {
        "key": "tactile.reference",
        "description": skills["mpc_grasp"]["inputs"]["reference"]["description"],
        "required": True,
    }
    assert main(["skills", "--format", "markdown"]) == 0
    md = capsys.readouterr().out
    assert "#### `retry`" in md and "| `attempts` | integer | - | >= 1 | required | no |" in md


@pytest.mark.parametrize("fmt", ["ascii", "unicode"])
def test_each_symbol_of_the_text_legend_has_one_meaning(
    cell: Path, capsys: pytest.CaptureFixture[str], fmt: str
) -> None:
    assert main(["show", "singulation", "--format", fmt]) == 0
    legend = capsys.readouterr().out.splitlines()[-1]
    kinds, states = legend.removeprefix("legend: ").split("; status: ")
    symbols = re.findall(r"(?:^|, )([^\w\s]\S*) [a-z]", kinds) + re.findall(r"(?:^|, )(\[\S\]) ", states)
    assert len(symbols) == 11 and len(set(symbols)) == len(symbols), legend


def test_the_dot_rendering_uses_a_common_font_and_plain_labels(
    cell: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("pydot", reason="pip install pydot (the test extra has it)")
    assert main(["show", "singulation", "--format", "dot"]) == 0
    dot = capsys.readouterr().out
    assert 'fontname="sans-serif"' in dot and "times-roman" not in dot
    assert dot.isascii(), "a label Graphviz's fonts may lack: " + repr([c for c in dot if not c.isascii()])
    assert 'label="singulate\\n(with memory)"' in dot


def test_the_summary_names_the_simulated_object_beside_the_label(
    cell: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["--tree", "good.yaml", "--no-record", "--object", "golf_ball"]) == 0
    assert "result.label = almond  (the simulated cell's object: golf_ball)" in capsys.readouterr().out


# -- the option layer: groups, renames, help ---------------------------------------------------------
#: What each command needs to get past argparse's check of its required arguments (nothing is read).
REQUIRED = {
    "run": ["--tree", "t.yaml"],
    "validate": ["t.yaml"],
    "show": ["t.yaml"],
    "skills": [],
    "schema": [],
    "trials": ["--tree", "t.yaml"],
    "sweep": [],
    "tactile": ["--reference", "r.png"],
    "train-classifier": ["--data", "d", "--out", "m.json"],
    "evaluate-classifier": ["--data", "d", "--model", "m.json"],
    "calibrate-tactile": ["--diameter-mm", "6", "--out", "c.npz"],
    "render-dataset": ["--out", "d"],
    "plot": ["r"],
    "replay": ["r"],
    "import-btcpp": ["x.xml"],
    "check-hardware": [],
}
RUN_ONLY = {
    "--monitor": ["--monitor", "0"],
    "--monitor-host": ["--monitor-host", "127.0.0.1"],
    "--record": ["--record", "all"],  # a run's folder, trials' mode
    "--no-record": ["--no-record"],
    "--fault": ["--fault", "camera_stall@1"],
    "--realtime": ["--realtime"],
    "--step": ["--step"],
    "--max-seconds": ["--max-seconds", "5"],
}
#: The run-only options each command acts on; every other command refuses them.
TAKES = {
    "run": set(RUN_ONLY),
    "trials": {"--fault", "--realtime", "--max-seconds", "--record", "--no-record"},
    "sweep": {"--max-seconds"},
    "replay": {"--monitor", "--monitor-host"},
}


def test_every_command_is_covered_by_the_option_tests() -> None:
    from bt_gripper.cli import command_modules

    assert set(REQUIRED) == {"run", *command_modules()}


@pytest.mark.parametrize("command", list(REQUIRED))
def test_run_only_options_exist_only_on_the_commands_they_act_on(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from bt_gripper.cli import build_parser

    for option, words in RUN_ONLY.items():
        parser, _ = build_parser(command)
        if option in TAKES.get(command, set()):
            parser.parse_args([*REQUIRED[command], *words])
            continue
        with pytest.raises(SystemExit) as exit_:
            parser.parse_args([*REQUIRED[command], *words])
        err = capsys.readouterr().err
        assert exit_.value.code == 2, (command, option)
        assert err.count("\n") == 1 and f"error: unrecognized arguments: {option}" in err, err


#: (command, the other arguments, old name, new name, value, dest, parsed value)
RENAMES = [
    ("show", ["t.yaml"], "--output", "--out", "g.dot", "out", "g.dot"),
    ("schema", [], "--output", "--out", "s.json", "out", "s.json"),
    ("evaluate-classifier", REQUIRED["evaluate-classifier"], "--out-dir", "--out", "e", "out_dir", "e"),
    ("trials", REQUIRED["trials"], "--records", "--record", "failed", "record", "failed"),
    ("calibrate-tactile", REQUIRED["calibrate-tactile"], "--presses", "--n", "12", "presses", 12),
    *[
        (command, REQUIRED[command], old, new, value, dest, parsed)
        for command in ("render-dataset", "train-classifier", "evaluate-classifier")
        for old, new, value, dest, parsed in (
            ("--objects", "--object", "nut,almond", "objects", "nut,almond"),
            ("--count", "--frames-per-grasp", "3", "count", 3),
            ("--trials", "--n", "4", "trials", 4),
            ("--trial-seed", "--seed", "99", "trial_seed", 99),
        )
    ],
]


@pytest.mark.parametrize(
    ("command", "rest", "old", "new", "value", "dest", "parsed"),
    RENAMES,
    ids=[f"{r[0]} {r[2]}" for r in RENAMES],
)
def test_a_renamed_option_works_under_its_old_name_with_one_warning(
    capsys: pytest.CaptureFixture[str], command: str, rest: list[str], old: str, new: str, value: str,
    dest: str, parsed: object,
) -> None:
    from bt_gripper.cli import build_parser

    args = build_parser(command)[0].parse_args([*rest, old, value])
    assert getattr(args, dest) == parsed
    assert capsys.readouterr().err == f"main.py {command}: warning: {old} is deprecated; use {new}\n"
    args = build_parser(command)[0].parse_args([*rest, new, value])
    assert getattr(args, dest) == parsed and capsys.readouterr().err == ""
    help_text = build_parser(command)[0].format_help()
    assert f"{new} " in help_text and f"{old} " not in help_text  # the old name is not offered


def test_a_renamed_option_works_end_to_end(cell: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["show", "good.yaml", "--config", "cfg.yaml", "--format", "dot", "--output", "old.dot"]) == 0
    assert capsys.readouterr().err == "main.py show: warning: --output is deprecated; use --out\n"
    assert (cell / "old.dot").read_text(encoding="utf-8").startswith("digraph good {")


@pytest.mark.parametrize("command", list(REQUIRED))
def test_help_is_plain_text_with_whole_sentences_and_the_exit_codes(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    text = capsys.readouterr().out
    assert exit_.value.code == 0
    assert "``" not in text and ":mod:" not in text
    description = " ".join(text.split("\n\n")[1].split())
    assert description[0].isupper() and description.endswith("."), description
    (codes,) = re.findall(r"Exit status: (.*?\.)(?:\n\n|\n?$)", text, re.S)
    listed = [int(c) for c in re.findall(r"(?:^|; )(\d+) ", " ".join(codes.split()))]
    expected = [0, 1, 2, 3, 130, 143] if command == "run" else None
    assert {0, 2, 130, 143} <= set(listed) and listed == sorted(listed), codes
    assert expected is None or listed == expected


def test_show_and_validate_take_the_tree_as_a_run_names_it(
    cell: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["show", "--tree", "good.yaml", "--config", "cfg.yaml", "--format", "ascii"]) == 0
    assert "--> wait" in capsys.readouterr().out
    assert main(["validate", "--tree", "good.yaml", "three.yaml", "--config", "cfg.yaml"]) == 2
    captured = capsys.readouterr()
    assert "ok: good.yaml" in captured.out and "3 error(s)" in captured.err
    with pytest.raises(SystemExit):
        main(["show", "good.yaml", "--tree", "good.yaml"])
    assert "argument --tree: not allowed with argument TREE" in capsys.readouterr().err


def test_only_the_entry_points_import_the_command_line() -> None:
    """cli sits on top: app, trials, sweep and the commands reach the shared parts through the
    composition root (bt_gripper/compose.py), never through cli."""
    import ast

    importers = []
    for path in [*(ROOT / "bt_gripper").rglob("*.py"), *(ROOT / "skills").rglob("*.py"),
                 *(ROOT / "drivers").rglob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.ImportFrom):
                base = "." * node.level + (node.module or "")
                names = [base] + [f"{base}.{a.name}".replace("..", ".") for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            if any(n == "bt_gripper.cli" or n.endswith((".cli", ".cli.main")) for n in names):
                importers.append(path.relative_to(ROOT).as_posix())
    assert importers == ["bt_gripper/__main__.py"]
