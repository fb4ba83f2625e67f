"""Hostile input to the core commands (run, validate, show, schema, skills) and to the files they
read (trees, configs): each case is one located error line and exit status 2, within 5 s and
1 GiB, with no traceback (tests/hostile.py runs each as its own process)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hostile import cli, refused

GOOD = "name: good\nroot: {wait: {seconds: 0.05}}\n"


def bomb(levels: int = 9) -> str:
    lines = [f"  l0: &l0 [{', '.join(['lol'] * 10)}]"]
    lines += [f"  l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 10)}]" for i in range(1, levels)]
    return "\n".join(lines) + "\n"


@pytest.fixture
def cell(tmp_path: Path) -> Path:
    (tmp_path / "good.yaml").write_text(GOOD, encoding="utf-8")
    (tmp_path / "afile").write_text("x", encoding="utf-8")
    (tmp_path / "afolder").mkdir()
    return tmp_path


# -- options: (argv, place, words of the message) ---------------------------------------------
RUN = ["--tree", "good.yaml", "--no-record"]
OPTION_CASES = {
    "max-seconds nan": ([*RUN, "--max-seconds", "nan"], "main.py", "expected a finite number"),
    "max-seconds inf": ([*RUN, "--max-seconds", "inf"], "main.py", "expected a finite number"),
    "max-seconds -1": ([*RUN, "--max-seconds", "-1"], "main.py", "seconds > 0"),
    "max-seconds 0": ([*RUN, "--max-seconds", "0"], "main.py", "seconds > 0"),
    "max-seconds word": ([*RUN, "--max-seconds", "soon"], "main.py", "expected a number of seconds"),
    "seed nan": ([*RUN, "--seed", "nan"], "main.py", "invalid int value: 'nan'"),
    "seed -1": ([*RUN, "--seed", "-1"], "--seed", "expected an integer >= 0, got -1"),
    "seed word": ([*RUN, "--seed", "abc"], "main.py", "invalid int value"),
    "object unknown": ([*RUN, "--object", "bogus"], "--object", "unknown object 'bogus'"),
    "object empty": ([*RUN, "--object", ""], "--object", "expected a scene object type name"),
    "fault kind": ([*RUN, "--fault", "bogus@1"], "--fault", "unknown fault kind 'bogus'"),
    "fault at nan": ([*RUN, "--fault", "camera_stall@nan"], "--fault", "finite number"),
    "fault at inf": ([*RUN, "--fault", "camera_stall@inf"], "--fault", "finite number"),
    "fault at -1": ([*RUN, "--fault", "camera_stall@-1"], "--fault", ">= 0"),
    "fault rate nan": ([*RUN, "--fault", "camera_stall~nan"], "--fault", "camera_stall~nan"),
    "fault no time": ([*RUN, "--fault", "camera_stall"], "--fault", "camera_stall"),
    "record is a file": (["--tree", "good.yaml", "--record", "afile"], "--record afile", "is a file"),
    "record below a file": (["--tree", "good.yaml", "--record", "afile/run"], "--record afile/run",
                            "is a file, not a folder"),
    "tree missing": (["--tree", "nope.yaml", "--no-record"], "nope.yaml", "tree file not found"),
    "tree is a folder": (["--tree", "afolder", "--no-record"], "afolder", "is a folder"),
    "no tree": (["--no-record"], "main.py", "the following arguments are required: --tree"),
    "unknown option": ([*RUN, "--bogus"], "main.py", "unrecognized arguments: --bogus"),
    "set without =": ([*RUN, "--set", "rate_hz"], "--set", "expected KEY=VALUE"),
    "set empty key": ([*RUN, "--set", "=3"], "--set", "expected KEY=VALUE"),
    "set empty part": ([*RUN, "--set", "a..b=3"], "--set", "expected KEY=VALUE"),
    "set bad yaml": ([*RUN, "--set", "rate_hz=[1,"], "--set", "bad value"),
    "set rate nan": ([*RUN, "--set", "rate_hz=.nan"], "--set rate_hz=.nan", "finite number"),
    "set rate inf": ([*RUN, "--set", "rate_hz=.inf"], "--set rate_hz=.inf", "finite number"),
    "set rate zero": ([*RUN, "--set", "rate_hz=0"], "--set rate_hz=0", "rate_hz"),
    "set rate word": ([*RUN, "--set", "rate_hz=fast"], "--set rate_hz=fast", "expected a number"),
    "set backend": ([*RUN, "--set", "backend=rael"], "--set backend=rael", "did you mean 'real'"),
    "set section": ([*RUN, "--set", "limts.x=1"], "--set limts.x=1", "unknown config section"),
    "set below a value": ([*RUN, "--set", "rate_hz.x=1"], "--set", "'rate_hz' is not a mapping"),
    "set yaml tag": ([*RUN, "--set", "rate_hz=!!python/object:os.system x"], "--set", "bad value"),
    "set cap zero": ([*RUN, "--set", "inputs.rows=0"], "--set inputs.rows=0", "expected an integer > 0"),
    "set cap nan": ([*RUN, "--set", "inputs.file_mib=.nan"], "--set inputs.file_mib=.nan",
                    "expected a number > 0"),
    "set cap unknown": ([*RUN, "--set", "inputs.row=5"], "--set inputs.row=5", "did you mean 'rows'"),
    "set caps not a map": ([*RUN, "--set", "inputs=5"], "--set inputs=5", "expected a mapping of caps"),
    "config missing": ([*RUN, "--config", "none.yaml"], "none.yaml", "config file not found"),
    "config folder": ([*RUN, "--config", "afolder"], "afolder", "is a folder, not a config file"),
    "validate unknown option": (["validate", "good.yaml", "--frobnicate"], "main.py validate",
                                "unrecognized arguments"),
    "show bad format": (["show", "good.yaml", "--format", "jpeg"], "main.py show", "invalid choice"),
    "show out below a file": (["show", "good.yaml", "--format", "dot", "--out", "afile/g.dot"],
                                 "afile/g.dot", "is not a folder"),
    "show out missing folder": (["show", "good.yaml", "--format", "dot", "--out", "no/g.dot"],
                                   "no/g.dot", "does not exist"),
    "show out is a folder": (["show", "good.yaml", "--format", "dot", "--out", "afolder"],
                                "afolder", "it is a folder"),
    "show out full disk": (["show", "good.yaml", "--format", "dot", "--out", "/dev/full"],
                              "/dev/full", "No space left on device"),
    "show missing tree": (["show", "nope"], "nope", "tree file not found"),
    "schema out below a file": (["schema", "--out", "afile/s.json"], "afile/s.json",
                                   "is not a folder"),
    "schema out full disk": (["schema", "--out", "/dev/full"], "/dev/full", "No space left"),
    "schema out folder": (["schema", "--out", "afolder"], "afolder", "it is a folder"),
    "skills bad format": (["skills", "--format", "html"], "main.py skills", "invalid choice"),
    # the tree as a run names it (--tree) beside the positional form of TREE_FORMAT.md section 6
    "validate no tree": (["validate"], "main.py validate", "no tree to check"),
    "validate --tree missing": (["validate", "--tree", "nope.yaml"], "nope.yaml", "tree file not found"),
    "show no tree": (["show"], "main.py show", "one of the arguments TREE --tree is required"),
    "show two trees": (["show", "good.yaml", "--tree", "good.yaml"], "main.py show", "not allowed with"),
    "show --tree missing": (["show", "--tree", "nope"], "nope", "tree file not found"),
    "show --tree folder": (["show", "--tree", "afolder"], "afolder", "is a folder"),
    # run-only options on commands that run no tree: refused, not ignored
    "validate --monitor": (["validate", "good.yaml", "--monitor"], "main.py validate",
                           "unrecognized arguments: --monitor"),
    "validate --record": (["validate", "good.yaml", "--record", "r"], "main.py validate",
                          "unrecognized arguments: --record r"),
    "show --step": (["show", "good.yaml", "--step"], "main.py show", "unrecognized arguments: --step"),
    "skills --fault": (["skills", "--fault", "camera_stall@1"], "main.py skills",
                       "unrecognized arguments: --fault"),
    "schema --no-record": (["schema", "--no-record"], "main.py schema",
                           "unrecognized arguments: --no-record"),
    "tactile --realtime": (["tactile", "--reference", "afile", "--realtime"], "main.py tactile",
                           "unrecognized arguments: --realtime"),
    "plot --max-seconds": (["plot", "afolder", "--max-seconds", "5"], "main.py plot",
                           "unrecognized arguments: --max-seconds 5"),
    "replay --step": (["replay", "afolder", "--step"], "main.py replay", "unrecognized arguments: --step"),
    "import-btcpp --monitor-host": (["import-btcpp", "afile", "--monitor-host", "::1"],
                                    "main.py import-btcpp", "unrecognized arguments: --monitor-host ::1"),
    "check-hardware --record": (["check-hardware", "--record", "r"], "main.py check-hardware",
                                "unrecognized arguments: --record r"),
    "render-dataset --fault": (["render-dataset", "--out", "o", "--fault", "camera_stall@1"],
                               "main.py render-dataset", "unrecognized arguments: --fault"),
    "trials --step": (["trials", "--tree", "good.yaml", "--step"], "main.py trials",
                      "unrecognized arguments: --step"),
    "trials --record DIR": (["trials", "--tree", "good.yaml", "--record", "afolder"], "main.py trials",
                            "expected none, failed or all, got 'afolder' (the report's folder is --out DIR)"),
    "check-hardware sample nan": (["check-hardware", "--sample-s", "nan"], "main.py check-hardware",
                                  "argument --sample-s: expected a finite number"),
    "check-hardware sample 0": (["check-hardware", "--sample-s", "0"], "main.py check-hardware", "> 0"),
}


@pytest.mark.parametrize("case", list(OPTION_CASES), ids=list(OPTION_CASES))
def test_a_bad_option_is_one_located_line(cell: Path, case: str) -> None:
    argv, place, words = OPTION_CASES[case]
    refused(cli(cell, *argv), place=place, contains=words)


# -- tree and config files: (text or bytes, words) ------------------------------------------
FILE_CASES: dict[str, tuple[str | bytes, str]] = {
    "not utf-8": (b"name: t\nroot: {wait: {seconds: 1}}\n# \xff\xfe\n", "not UTF-8"),
    "empty": ("", "file is empty"),
    "huge": ("# " + "x" * (1 << 20) + "\n", "file is larger than 1024 KiB"),
    "deep": ("a: " + "[" * 300 + "]" * 300 + "\n", "nesting deeper than 256 levels"),
    "alias bomb": ("name: t\nparams:\n" + bomb() + "root: {wait: {seconds: 1}}\n", "expands to more than"),
    "python tag": ("name: t\nroot: !!python/object/apply:os.system [ls]\n", "tag"),
    "syntax": ("name: t\nroot: {wait: {seconds: 1}\n", "YAML syntax error"),
    "a list": ("- a\n- b\n", "must be a mapping"),
    "tab indent": ("name: t\nroot:\n\t- wait\n", "YAML syntax error"),
    "nul byte": ("name: t\x00\nroot: {wait: {seconds: 1}}\n", "YAML syntax error"),
}


@pytest.mark.parametrize("case", list(FILE_CASES), ids=list(FILE_CASES))
def test_a_hostile_tree_file_is_one_located_line(cell: Path, case: str) -> None:
    content, words = FILE_CASES[case]
    path = cell / "t.yaml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8"))
    refused(cli(cell, "validate", "t.yaml"), place="t.yaml", contains=words)


CONFIG_ONLY = {"not a mapping": ("- 1\n", "must be a mapping of keys to values"),
               "include missing": ("include: [gone.yaml]\n", "include: file not found"),
               "include not a list": ("include: {a: 1}\n", "include: expected a list of file names"),
               "include itself": ("include: [cfg.yaml]\n", "include cycle")}


@pytest.mark.parametrize("case", list(FILE_CASES) + list(CONFIG_ONLY),
                         ids=list(FILE_CASES) + list(CONFIG_ONLY))
def test_a_hostile_config_file_is_one_located_line(cell: Path, case: str) -> None:
    content, words = {**FILE_CASES, **CONFIG_ONLY}[case]
    path = cell / "cfg.yaml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8"))
    if case == "nul byte":
        path.write_bytes(b"backend: sim\x00\n")
    if case in ("a list", "python tag"):
        words = {"a list": "must be a mapping", "python tag": "tag"}[case]
    refused(cli(cell, "validate", "good.yaml", "--config", "cfg.yaml"), place="cfg.yaml", contains=words)


@pytest.mark.parametrize("option", [["--monitor", "99999"],
                                    ["--monitor", "0", "--monitor-host", "999.1.1.1"]], ids=["port", "host"])
def test_a_monitor_that_cannot_listen_begins_no_record(cell: Path, option: list[str]) -> None:
    refused(cli(cell, "--tree", "good.yaml", "--record", "rec", *option), place=option[-2])
    assert not (cell / "rec").exists()
