"""Hostile input to ``sweep`` (and the counts of ``trials``), through ``tests/hostile.py``.

Every case runs ``main.py`` as its own process (a child of the fork server). A refused case
must end in exit status 2 with one located error line (:func:`hostile.refused`). A damaged
``results.csv`` is not refused: the resumed sweep must set each bad line aside with a warning
naming ``results.csv:LINE``, keep the line byte for byte in ``results.rejected.txt``, run
again exactly the trials whose rows were lost (``summary.json``'s ``ran_now``), and end with
every trial of the plan in ``results.csv`` once.

The sweep is tiny: a tree of engine nodes only (a short wait, then a check of a tree
parameter), 2 cells x 1 object x 2 seeds, built once for the module and copied for each case.
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import os
import re
import shutil
import socket
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from hostile import cli, refused

TREE = """\
name: pause_task
params: {hold: true, pause_s: 0.5}
blackboard:
  task.hold: $params.hold
root:
  sequence:
    children:
      - wait: {seconds: $params.pause_s}
      - check: {key: task.hold, equals: true}
"""
PLANNED = 4  # 2 cells x golf_ball x 2 seeds
MIB = 1 << 20


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished sweep: results.csv holds a header and the 4 trials (lines 2-5)."""
    home = tmp_path_factory.mktemp("sweep-base")
    (home / "pause.yaml").write_text(TREE, encoding="utf-8")
    out = cli(
        home,
        "sweep",
        "--tree",
        str(home / "pause.yaml"),
        "--grid",
        "hold=true,false",
        "--object",
        "golf_ball",
        "--n",
        "2",
        "--jobs",
        "1",
        "--out",
        str(home / "s"),
    )
    assert out.code == 0, out.describe()
    return home / "s"


@pytest.fixture
def sweep(base: Path, tmp_path: Path) -> Path:
    """A copy of the finished sweep, to damage."""
    folder = tmp_path / "s"
    shutil.copytree(base, folder)
    return folder


@pytest.fixture
def tree(base: Path) -> str:
    return str(base.parent / "pause.yaml")


def new_sweep(
    tree: str, *extra: str, grid: tuple[str, ...] = ("hold=true,false",), jobs: bool = True
) -> list[str]:
    """``sweep`` of ``tree`` on golf_ball, one seed (in the command's process unless not ``jobs``)."""
    argv = ["sweep", "--tree", tree, "--object", "golf_ball", "--n", "1", *(["--jobs", "1"] if jobs else [])]
    for g in grid:
        argv += ["--grid", g]
    return [*argv, *extra]


# -- a damaged results.csv: set aside line by line, nothing lost, the lost trials run once ---------
Lines = list[bytes]


def _field(line: bytes, column: int, value: bytes) -> bytes:
    parts = line.split(b",")
    parts[column] = value
    return b",".join(parts)


# Columns: cell,grid.hold,object,index,seed,outcome,held,counted,reason,node,skill,device,
#          tree_time_s,wall_time_s,ticks,label,confidence,rub_cycles_done,rub_cycles_requested
# Each case: (change the lines, the lines warned about (numbers in the damaged file), trials run again).
DAMAGES: dict[str, tuple[Callable[[Lines], Lines], list[int], int]] = {
    "unterminated-quote": (lambda ls: [*ls[:2], b'c001,"true,golf_ball,5', *ls[2:]], [3], 0),
    "unterminated-quote-first-row": (lambda ls: [ls[0], b'"c001,true', *ls[1:]], [2], 0),
    "garbage-line": (lambda ls: [*ls, b"\x1b[31m;;; rm -rf / ;;;"], [6], 0),
    "garbage-replaces-a-trial": (lambda ls: [*ls[:3], b"c002,false,golf_ball,0,zzz", *ls[4:]], [4], 1),
    "foreign-cell": (lambda ls: [*ls, _field(ls[1], 0, b"c099")], [6], 0),
    "foreign-object": (lambda ls: [*ls, _field(ls[1], 2, b"almond")], [6], 0),
    "foreign-index": (lambda ls: [*ls, _field(ls[1], 3, b"7")], [6], 0),
    "index-not-a-number": (lambda ls: [*ls, _field(ls[1], 3, b"-1")], [6], 0),
    "duplicate-row": (lambda ls: [*ls, ls[2]], [6], 0),
    "too-many-columns": (lambda ls: [ls[0], ls[1] + b",extra", *ls[2:]], [2], 1),
    "too-few-columns": (lambda ls: [ls[0], ls[1].rsplit(b",", 1)[0], *ls[2:]], [2], 1),
    "nul-byte": (lambda ls: [ls[0], ls[1][:8] + b"\0" + ls[1][8:], *ls[2:]], [2], 1),
    "not-utf8": (lambda ls: [ls[0], _field(ls[1], 8, b"\xff\xfe caf\xe9"), *ls[2:]], [2], 1),
    "huge-line": (lambda ls: [*ls[:3], b"x" * 200_000, *ls[3:]], [4], 0),
    "cut-short": (lambda ls: [*ls[:4], ls[4][:25]], [5], 1),
    "seed-of-another-sweep": (lambda ls: [ls[0], _field(ls[1], 4, b"12345"), *ls[2:]], [2], 1),
    "grid-value-of-another-cell": (lambda ls: [ls[0], _field(ls[1], 1, b"false"), *ls[2:]], [2], 1),
    "unknown-outcome": (lambda ls: [ls[0], _field(ls[1], 5, b"exploded"), *ls[2:]], [2], 1),
    "interrupted-row": (
        lambda ls: [ls[0], _field(_field(ls[1], 5, b"interrupted"), 7, b"false"), *ls[2:]],
        [2],
        1,
    ),
    "held-not-a-boolean": (lambda ls: [ls[0], _field(ls[1], 6, b"yes"), *ls[2:]], [2], 1),
    "counted-against-its-outcome": (lambda ls: [ls[0], _field(ls[1], 7, b"false"), *ls[2:]], [2], 1),
    "time-not-a-number": (lambda ls: [ls[0], _field(ls[1], 12, b"nan"), *ls[2:]], [2], 1),
    "header-again": (lambda ls: [*ls, ls[0]], [6], 0),
    "every-row-damaged": (lambda ls: [ls[0], *(b'"' + x for x in ls[1:])], [2, 3, 4, 5], 4),
}


def _lines(path: Path) -> Lines:
    data = path.read_bytes()
    assert data.endswith(b"\n")
    return data[:-1].split(b"\n")


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_damaged_results_file_loses_nothing_and_runs_the_lost_trials_once(sweep: Path, damage: str) -> None:
    change, warned, reruns = DAMAGES[damage]
    results = sweep / "results.csv"
    damaged = change(_lines(results))
    cut = damage == "cut-short"
    results.write_bytes(b"\n".join(damaged) + (b"" if cut else b"\n"))
    out = cli(sweep.parent, "sweep", "--resume", str(sweep))
    assert out.code == 0 and "Traceback" not in out.err, out.describe()
    for number in warned:
        assert f"results.csv:{number}: warning:" in out.err, out.describe()
    assert len(re.findall(r"results\.csv:\d+: warning:", out.err)) == len(warned)
    # Nothing lost: every bad line, byte for byte, with its number and the reason.
    aside = (sweep / "results.rejected.txt").read_bytes()
    for number in warned:
        assert damaged[number - 1] in aside and f"results.csv line {number}: ".encode() in aside
    # Each trial of the plan once; the lost ones ran again, no other.
    rows = list(csv.DictReader(io.StringIO(results.read_text(encoding="utf-8"))))
    keys = {(r["cell"], r["object"], r["index"]) for r in rows}
    assert len(rows) == len(keys) == PLANNED
    assert keys == {(c, "golf_ball", i) for c in ("c001", "c002") for i in ("0", "1")}
    summary = json.loads((sweep / "summary.json").read_text())
    assert (summary["ran_now"], summary["finished"]) == (reruns, PLANNED)
    assert f"finished: {PLANNED} of {PLANNED}" in (sweep / "report.md").read_text()


@pytest.mark.parametrize("layout", ["crlf-line-ends", "blank-lines"])
def test_a_results_file_edited_by_hand_is_read_whole(sweep: Path, layout: str) -> None:
    results = sweep / "results.csv"
    lines = _lines(results)
    text = b"\r\n".join(lines) + b"\r\n" if layout == "crlf-line-ends" else b"\n\n".join(lines) + b"\n\n"
    results.write_bytes(text)
    out = cli(sweep.parent, "sweep", "--resume", str(sweep))
    assert out.code == 0 and "warning" not in out.err, out.describe()
    assert json.loads((sweep / "summary.json").read_text())["ran_now"] == 0


# -- a results.csv that cannot be read: refused, left as it is --------------------------------------
def _header(lines: Lines, new: bytes) -> Lines:
    return [new, *lines[1:]]


@pytest.mark.parametrize(
    ("case", "line", "contains"),
    [
        ("header-of-another-grid", 1, "the header is not this sweep's columns"),
        ("header-not-utf8", 1, "not UTF-8"),
        ("header-only-garbage", 1, "the header is not this sweep's columns"),
    ],
)
def test_a_results_header_that_is_not_the_sweeps_is_refused(
    sweep: Path, case: str, line: int, contains: str
) -> None:
    results = sweep / "results.csv"
    lines = _lines(results)
    new = {
        "header-of-another-grid": lines[0].replace(b"grid.hold", b"grid.kp"),
        "header-not-utf8": b"cell,grid.hold,obj\xe9ct",
        "header-only-garbage": b"\0\0\0",
    }[case]
    before = b"\n".join(_header(lines, new)) + b"\n"
    results.write_bytes(before)
    match = refused(
        cli(sweep.parent, "sweep", "--resume", str(sweep)), place="results.csv", contains=contains
    )
    assert match["line"] == str(line)
    assert results.read_bytes() == before  # left as it is


def test_a_results_file_above_the_size_cap_is_refused(sweep: Path) -> None:
    with open(sweep / "results.csv", "r+b") as fh:
        fh.truncate(65 * MIB)  # sparse: nothing is written
    refused(
        cli(sweep.parent, "sweep", "--resume", str(sweep)), place="results.csv", contains="inputs.file_mib"
    )


def test_a_results_file_above_the_rows_cap_is_refused(sweep: Path) -> None:
    out = cli(sweep.parent, "sweep", "--resume", str(sweep), "--set", "inputs.rows=3")
    refused(out, place="results.csv", contains="inputs.rows")


def test_a_results_file_that_is_a_folder_is_refused(sweep: Path) -> None:
    (sweep / "results.csv").unlink()
    (sweep / "results.csv").mkdir()
    refused(cli(sweep.parent, "sweep", "--resume", str(sweep)), place="results.csv", contains="folder")


# -- a bad sweep.json -----------------------------------------------------------------------------
def _edit(path: Path, change: Callable[[dict], object]) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data, indent=2) + "\n")


def _set(key: str, value: object) -> Callable[[dict], object]:
    return lambda d: d.__setitem__(key, value)


def _drop(key: str) -> Callable[[dict], object]:
    return lambda d: d.pop(key)


def _cells_changed(d: dict) -> None:
    d["cells"][0]["settings"]["hold"] = False


# (how, where the error is: a key of sweep.json (its line), the whole file (None), what it says)
PLANS: dict[str, tuple[Callable[[dict], object], str | None, str]] = {
    "missing-n": (_drop("n"), None, "missing key 'n'"),
    "missing-grid": (_drop("grid"), None, "missing key 'grid'"),
    "missing-objects": (_drop("objects"), None, "missing key 'objects'"),
    "missing-tree-file": (_drop("tree_file"), None, "missing key 'tree_file'"),
    "missing-cells": (_drop("cells"), None, "missing key 'cells'"),
    "n-as-text": (_set("n", "2"), "n", "n: expected an integer >= 1"),
    "n-zero": (_set("n", 0), "n", "n: expected an integer >= 1"),
    "n-a-float": (_set("n", 2.5), "n", "n: expected an integer >= 1"),
    "n-a-boolean": (_set("n", True), "n", "n: expected an integer >= 1"),
    "n-a-billion": (_set("n", 10**9), "n", "inputs.trials"),
    "grid-not-a-list": (_set("grid", "hold=true,false"), "grid", "grid: expected a non-empty list"),
    "grid-empty": (_set("grid", []), "grid", "grid: expected a non-empty list"),
    "grid-of-numbers": (_set("grid", [1, 2]), "grid", "grid: expected a non-empty list"),
    "grid-a-million-cells": (
        _set(
            "grid",
            ["hold=true,false", "pause_s=" + ",".join(map(str, range(1, 1001))), "x=" + "1," * 499 + "1"],
        ),
        "grid",
        "inputs.grid_cells",
    ),
    "objects-empty": (_set("objects", []), "objects", "objects: expected a non-empty list"),
    "objects-unknown": (_set("objects", ["unobtainium"]), "objects", "unknown object 'unobtainium'"),
    "seed-negative": (_set("seed", -1), "seed", "seed: expected an integer >= 0"),
    "seed-as-text": (_set("seed", "3"), "seed", "seed: expected an integer >= 0"),
    "max-seconds-zero": (_set("max_seconds", 0), "max_seconds", "max_seconds: expected a number of seconds"),
    "max-seconds-negative": (_set("max_seconds", -5), "max_seconds", "max_seconds: expected a number"),
    "max-seconds-nan": (_set("max_seconds", float("nan")), "max_seconds", "max_seconds: expected a number"),
    "max-seconds-infinite": (_set("max_seconds", float("inf")), "max_seconds", "expected a number"),
    "cells-not-a-list": (_set("cells", {"c001": {}}), "cells", "cells: expected a non-empty list"),
    "cells-changed": (_cells_changed, "cells", "the tree or the config changed since the sweep began"),
    "config-paths-not-a-list": (_set("config_paths", "a.yaml"), "config_paths", "expected a list"),
    "sets-with-a-number": (_set("sets", [3]), "sets", "sets: expected a list of KEY=VALUE"),
    "version-from-the-future": (_set("version", 2), "version", "version: expected 1"),
    "tree-as-a-number": (_set("tree", 7), "tree", "tree: expected the tree as given"),
}


def _line_of(path: Path, key: str) -> str:
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if line.startswith(f'  "{key}":'):
            return str(number)
    raise AssertionError(key)


@pytest.mark.parametrize("case", list(PLANS))
def test_a_bad_sweep_plan_is_refused_at_its_key(sweep: Path, case: str) -> None:
    change, key, contains = PLANS[case]
    manifest = sweep / "sweep.json"
    _edit(manifest, change)
    before = (sweep / "results.csv").read_bytes()
    match = refused(cli(sweep.parent, "sweep", "--resume", str(sweep)), place="sweep.json", contains=contains)
    if key is not None:
        assert (match["line"], match["col"]) == (_line_of(manifest, key), "3")
    assert (sweep / "results.csv").read_bytes() == before and not (sweep / "results.rejected.txt").exists()


@pytest.mark.parametrize(
    ("case", "contains"),
    [
        ("not-json", "not valid JSON"),
        ("not-utf8", "not UTF-8"),
        ("deep-nesting", "inputs.nesting"),
        ("a-json-list", "not an object"),
        ("above-the-size-cap", "inputs.file_mib"),
        ("empty", "not valid JSON"),
    ],
)
def test_a_sweep_plan_that_cannot_be_read_is_refused(sweep: Path, case: str, contains: str) -> None:
    manifest = sweep / "sweep.json"
    text = manifest.read_bytes()
    if case == "not-json":
        manifest.write_bytes(text.replace(b'"n":', b'"n" =', 1))
    elif case == "not-utf8":
        manifest.write_bytes(text.replace(b"golf_ball", b"golf_b\xe4ll", 1))
    elif case == "deep-nesting":
        manifest.write_bytes(text.replace(b'"n":', b'"deep": ' + b"[" * 500 + b"]" * 500 + b',\n  "n":', 1))
    elif case == "a-json-list":
        manifest.write_bytes(b"[" + text + b"]")
    elif case == "above-the-size-cap":
        with open(manifest, "r+b") as fh:
            fh.truncate(65 * MIB)
    else:
        manifest.write_bytes(b"")
    refused(cli(sweep.parent, "sweep", "--resume", str(sweep)), place="sweep.json", contains=contains)


def test_a_tree_file_gone_since_the_sweep_began_is_refused(sweep: Path, tmp_path: Path) -> None:
    _edit(sweep / "sweep.json", _set("tree_file", str(tmp_path / "gone.yaml")))
    refused(
        cli(sweep.parent, "sweep", "--resume", str(sweep)), place="gone.yaml", contains="tree file not found"
    )


@pytest.mark.parametrize("case", ["no-plan", "a-file", "missing"])
def test_resume_needs_the_folder_of_a_sweep(sweep: Path, tmp_path: Path, case: str) -> None:
    if case == "no-plan":
        (sweep / "sweep.json").unlink()
        target, place, contains = sweep, "sweep.json", "no sweep plan here"
    elif case == "a-file":
        target, place, contains = sweep / "results.csv", "results.csv", "not a folder"
    else:
        target, place, contains = tmp_path / "nowhere", "nowhere", "does not exist"
    refused(cli(tmp_path, "sweep", "--resume", str(target)), place=place, contains=contains)


# -- the lock -------------------------------------------------------------------------------------
@pytest.fixture
def held(sweep: Path) -> Iterator[int]:
    """This process holds the sweep's lock, as a running sweep would."""
    fd = os.open(sweep / "sweep.lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    info = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started_utc": "2026-01-02T03:04:05Z",
        "command": "main.py sweep --resume s",
    }
    os.write(fd, json.dumps(info).encode())
    yield os.getpid()
    os.close(fd)


def test_a_second_process_on_a_locked_sweep_is_refused_and_told_who_holds_it(sweep: Path, held: int) -> None:
    before = (sweep / "results.csv").read_bytes()
    match = refused(cli(sweep.parent, "sweep", "--resume", str(sweep)), place="sweep.lock")
    assert f"pid {held} on host {socket.gethostname()}, since 2026-01-02T03:04:05Z" in match["message"]
    assert (sweep / "results.csv").read_bytes() == before


def test_a_fresh_sweep_into_a_locked_folder_is_refused(tmp_path: Path, tree: str) -> None:
    folder = tmp_path / "new"
    folder.mkdir()
    fd = os.open(folder / "sweep.lock", os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        refused(
            cli(tmp_path, *new_sweep(tree, "--out", str(folder))),
            place="sweep.lock",
            contains="another process is working on this sweep",
        )
        assert not (folder / "sweep.json").exists()
    finally:
        os.close(fd)


# -- options --------------------------------------------------------------------------------------
ARGPARSE = "main.py sweep"


@pytest.mark.parametrize(
    ("extra", "place", "contains"),
    [
        (["--n", "0"], ARGPARSE, "argument --n: expected a number >= 1"),
        (["--n", "-3"], ARGPARSE, "argument --n: expected a number >= 1"),
        (["--n", "nan"], ARGPARSE, "argument --n: expected an integer"),
        (["--n", "inf"], ARGPARSE, "argument --n: expected an integer"),
        (["--n", "1.5"], ARGPARSE, "argument --n: expected an integer"),
        (["--n", "1e9"], ARGPARSE, "argument --n: expected an integer"),
        (["--n", "100000000"], "--n", "inputs.trials"),
        (["--n", "60000"], "--n", "trials (cells x 1 object(s) x n=60000): 120000 is above the cap"),
        (["--n", "2", "--set", "inputs.trials=3"], "--n", "inputs.trials"),
        (["--jobs", "0"], ARGPARSE, "argument --jobs: expected a number >= 1"),
        (["--jobs", "nan"], ARGPARSE, "argument --jobs: expected an integer"),
        (["--jobs", "100000"], ARGPARSE, "argument --jobs: expected a number <= 256"),
        (["--cluster-timeout", "nan"], ARGPARSE, "argument --cluster-timeout: expected a finite number"),
        (["--cluster-timeout", "inf"], ARGPARSE, "argument --cluster-timeout: expected a finite number"),
        (["--cluster-timeout", "0"], ARGPARSE, "argument --cluster-timeout: expected a number > 0"),
        (["--cluster-timeout", "-1"], ARGPARSE, "argument --cluster-timeout: expected a number > 0"),
        (["--cluster-timeout", "1e6"], ARGPARSE, "argument --cluster-timeout: expected a number <= 600"),
        (["--max-seconds", "nan"], ARGPARSE, "argument --max-seconds"),
        (["--cluster", "local:0"], ARGPARSE, "argument --cluster: expected local:N with 1 <= N <= 256"),
        (["--cluster", "local:-1"], ARGPARSE, "argument --cluster: expected local:N"),
        (["--cluster", "local:abc"], ARGPARSE, "argument --cluster: expected local:N"),
        (["--cluster", "local"], ARGPARSE, "argument --cluster: expected local:N"),
        (["--cluster", "local:257"], ARGPARSE, "argument --cluster: expected local:N"),
        (["--cluster", "http://x"], ARGPARSE, "argument --cluster: 'http://' is no Dask scheduler address"),
        (["--cluster", "ftp://10.0.0.5:21"], ARGPARSE, "'ftp://' is no Dask scheduler address"),
        # Non-loopback addresses that never reach the network: refused while parsing.
        (["--cluster", "tcp://10.0.0.5:99999"], ARGPARSE, "the port must be in 1..65535"),
        (["--cluster", "tcp://10.0.0.5:0"], ARGPARSE, "the port must be in 1..65535"),
        (["--cluster", "tcp://10.0.0.5"], ARGPARSE, "expected local:N or a Dask scheduler address"),
        (["--cluster", "tcp://bad_host!:8786"], ARGPARSE, "expected local:N or a Dask scheduler address"),
        (["--cluster", "local:1", "--jobs", "2"], "--jobs", "with --cluster the cluster's workers run"),
        # Run-only options a sweep does not act on: it has none of them.
        (["--step"], ARGPARSE, "unrecognized arguments: --step"),
        (["--realtime"], ARGPARSE, "unrecognized arguments: --realtime"),
        (["--fault", "camera_stall@1"], ARGPARSE, "unrecognized arguments: --fault camera_stall@1"),
        (["--monitor", "0"], ARGPARSE, "unrecognized arguments: --monitor 0"),
        (["--record", "r"], ARGPARSE, "unrecognized arguments: --record r"),
        (["--object", "unobtainium"], "--object", "unknown object 'unobtainium'"),
        (["--set", "inputs.grid_cells=1"], "--grid", "inputs.grid_cells"),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_a_bad_option_is_refused(
    tmp_path: Path, tree: str, extra: list[str], place: str, contains: str
) -> None:
    argv = new_sweep(tree)
    for option in ("--n", "--jobs"):  # the case's own value replaces the default one
        if option in extra and option in argv:
            i = argv.index(option)
            del argv[i : i + 2]
    refused(cli(tmp_path, *argv, *extra, "--out", str(tmp_path / "o")), place=place, contains=contains)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "grid",
    [
        ("hold=true,false", "pause_s=" + ",".join(map(str, range(1, 1001))), "x=" + "1," * 499 + "1"),
        ("pause_s=" + ",".join(map(str, range(1, 20_002))),),
    ],
    ids=["a-million-cells", "one-axis-of-20001-values"],
)
def test_a_grid_above_the_cells_cap_is_refused_before_it_is_parsed(
    tmp_path: Path, tree: str, grid: tuple
) -> None:
    refused(
        cli(tmp_path, *new_sweep(tree, grid=grid)), place="--grid", contains="inputs.grid_cells", max_s=2.0
    )


def test_no_tree_is_refused(tmp_path: Path) -> None:
    refused(cli(tmp_path, "sweep", "--grid", "kp=0.1"), place="--tree", contains="a sweep needs --tree")


def test_resume_refuses_a_new_plan(sweep: Path) -> None:
    out = cli(sweep.parent, "sweep", "--resume", str(sweep), "--grid", "hold=true")
    refused(out, place="--resume", contains="drop --tree, --grid and --out")


@pytest.mark.parametrize("case", ["a-file", "below-a-file", "holds-a-sweep"])
def test_an_out_folder_that_cannot_be_the_sweeps_is_refused(
    tmp_path: Path, sweep: Path, tree: str, case: str
) -> None:
    (tmp_path / "f").write_text("a file\n")
    target = {"a-file": tmp_path / "f", "below-a-file": tmp_path / "f" / "sub", "holds-a-sweep": sweep}[case]
    contains = {
        "a-file": "it is a file",
        "below-a-file": "is a file, not a folder",
        "holds-a-sweep": "--resume",
    }
    before = sorted(p.name for p in sweep.iterdir())
    refused(cli(tmp_path, *new_sweep(tree, "--out", str(target))), place=target.name, contains=contains[case])
    assert (tmp_path / "f").read_text() == "a file\n" and sorted(p.name for p in sweep.iterdir()) == before


def test_an_out_folder_whose_parents_are_missing_is_made(tmp_path: Path, tree: str) -> None:
    target = tmp_path / "a" / "b" / "c"
    out = cli(tmp_path, *new_sweep(tree, "--out", str(target)))
    assert out.code == 0, out.describe()
    assert len((target / "results.csv").read_text().splitlines()) == 1 + 2


# -- a cluster that is not there --------------------------------------------------------------------
@pytest.fixture
def silent_port() -> Iterator[int]:
    """A loopback port that accepts connections and says nothing (no Dask scheduler)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(8)
        yield s.getsockname()[1]


def test_a_refused_scheduler_port_is_one_line_at_once(tmp_path: Path, tree: str) -> None:
    out = cli(
        tmp_path, *new_sweep(tree, "--cluster", "tcp://127.0.0.1:1", "--out", str(tmp_path / "o"), jobs=False)
    )
    refused(out, place="--cluster", contains="cannot reach a Dask scheduler at tcp://127.0.0.1:1", max_s=3.0)
    assert not (tmp_path / "o").exists()  # nothing left behind


def test_a_silent_scheduler_port_is_one_line_after_the_timeout(
    tmp_path: Path, tree: str, silent_port: int
) -> None:
    address = f"tcp://127.0.0.1:{silent_port}"
    argv = new_sweep(
        tree, "--cluster", address, "--cluster-timeout", "0.5", "--out", str(tmp_path / "o"), jobs=False
    )
    out = cli(tmp_path, *argv)
    refused(
        out, place="--cluster", contains=f"no Dask scheduler answered at {address} within 0.5 s", max_s=3.0
    )
    assert not (tmp_path / "o").exists()


# -- trials: the same counts and options -------------------------------------------------------------
@pytest.mark.parametrize(
    ("extra", "place", "contains"),
    [
        (["--n", "0"], "main.py trials", "argument --n: expected a number >= 1"),
        (["--n", "nan"], "main.py trials", "argument --n: expected an integer"),
        (["--n", "1000000000"], "--n", "inputs.trials"),
        (["--jobs", "-2"], "main.py trials", "argument --jobs: expected a number >= 1"),
        (["--cluster", "local:0"], "main.py trials", "argument --cluster: expected local:N"),
        (["--cluster-timeout", "nan"], "main.py trials", "argument --cluster-timeout"),
        (["--cluster", "tcp://127.0.0.1:1"], "--cluster", "cannot reach a Dask scheduler"),
        (["--record", "some"], "main.py trials", "argument --record: expected none, failed or all"),
        (["--step"], "main.py trials", "unrecognized arguments: --step"),
        (["--monitor", "0"], "main.py trials", "unrecognized arguments: --monitor 0"),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_trials_refuses_bad_counts_and_cluster_options(
    tmp_path: Path, tree: str, extra: list[str], place: str, contains: str
) -> None:
    argv = ["trials", "--tree", tree, "--object", "golf_ball", "--out", str(tmp_path / "o"), *extra]
    refused(cli(tmp_path, *argv), place=place, contains=contains)
    assert not (tmp_path / "o").exists()


# -- files that are not files ----------------------------------------------------------------------
@pytest.mark.parametrize("name", ["results.csv", "sweep.json", "sweep.lock"])
def test_a_fifo_in_place_of_a_sweep_file_is_refused_not_waited_on(sweep: Path, name: str) -> None:
    (sweep / name).unlink()
    os.mkfifo(sweep / name)  # a read of it would wait for a writer forever
    refused(cli(sweep.parent, "sweep", "--resume", str(sweep)), place=name, contains="not a regular file")


def test_a_lock_file_that_is_a_symbolic_link_is_refused(sweep: Path, tmp_path: Path) -> None:
    (tmp_path / "elsewhere").write_text("")
    (sweep / "sweep.lock").unlink()
    (sweep / "sweep.lock").symlink_to(tmp_path / "elsewhere")
    refused(cli(sweep.parent, "sweep", "--resume", str(sweep)), place="sweep.lock", contains="lock file")
    assert (tmp_path / "elsewhere").read_text() == ""


def test_the_input_caps_cannot_be_swept(tmp_path: Path, tree: str) -> None:
    out = cli(tmp_path, *new_sweep(tree, grid=("inputs.rows=5,6",)))
    refused(out, place="--grid inputs.rows=5,6", contains="'inputs.rows' cannot be swept")
