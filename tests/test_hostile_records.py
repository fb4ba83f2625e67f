"""Hostile run records: a crashed, cut, garbled or oversized record, and bad options of
``replay`` and ``plot``, through the hostile-input harness (tests/hostile.py).

A record exists for the run that crashed, so damage that a crash or a disk can do (a line cut
short, garbage, a missing or broken summary, tree or config) must still read: exit 0, one
warning line naming the file and what was skipped, and the output. What cannot be read (no
record, a file above its cap, a bad option, an output place that cannot be written) is refused:
exit 2 and one located error line.
"""

from __future__ import annotations

import shutil
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from _records import make_records
from hostile import Outcome, cli, refused

PLOT = ("plot", "r", "--format", "svg", "--out", "fig")
REPLAY = ("replay", "r")


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return make_records(tmp_path_factory.mktemp("hostile-records"))


# -- damage ---------------------------------------------------------------------------------------
def _lines(path: Path) -> list[bytes]:
    return path.read_bytes().rstrip(b"\n").split(b"\n")


def _write_lines(path: Path, lines: list[bytes], end: bytes = b"\n") -> None:
    path.write_bytes(b"\n".join(lines) + end)


def insert(name: str, *new: bytes, at: int = 10) -> Callable[[Path], None]:
    """Lines ``new`` put into ``name`` before its line ``at``."""

    def damage(r: Path) -> None:
        lines = _lines(r / name)
        _write_lines(r / name, [*lines[: at - 1], *new, *lines[at - 1 :]])

    return damage


def cut_last_line(name: str) -> Callable[[Path], None]:
    """The last line of ``name`` cut in the middle, as a crash leaves it (no newline)."""

    def damage(r: Path) -> None:
        lines = _lines(r / name)
        _write_lines(r / name, [*lines[:-1], lines[-1][: len(lines[-1]) // 2]], end=b"")

    return damage


def cut_file(name: str) -> Callable[[Path], None]:
    def damage(r: Path) -> None:
        data = (r / name).read_bytes()
        (r / name).write_bytes(data[: len(data) // 2])

    return damage


def write(name: str, data: bytes | str) -> Callable[[Path], None]:
    def damage(r: Path) -> None:
        (r / name).write_bytes(data.encode() if isinstance(data, str) else data)

    return damage


def remove(name: str) -> Callable[[Path], None]:
    def damage(r: Path) -> None:
        path = r / name
        shutil.rmtree(path) if path.is_dir() else path.unlink()

    return damage


def folder_instead(name: str) -> Callable[[Path], None]:
    def damage(r: Path) -> None:
        (r / name).unlink()
        (r / name).mkdir()

    return damage


def crlf(name: str) -> Callable[[Path], None]:
    def damage(r: Path) -> None:
        (r / name).write_bytes((r / name).read_bytes().replace(b"\n", b"\r\n"))

    return damage


def sparse(name: str, size: int) -> Callable[[Path], None]:
    """``name`` as a file of ``size`` bytes that takes no disk (a hole)."""

    def damage(r: Path) -> None:
        with open(r / name, "r+b") as fh:
            fh.truncate(size)

    return damage


def ticks_edit(edit: Callable[[list[list[bytes]]], list[list[bytes]]]) -> Callable[[Path], None]:
    """ticks.csv with its cells (header first) rewritten by ``edit``."""

    def damage(r: Path) -> None:
        rows = [line.split(b",") for line in _lines(r / "ticks.csv")]
        _write_lines(r / "ticks.csv", [b",".join(row) for row in edit(rows)])

    return damage


def drop_columns(*names: bytes) -> Callable[[Path], None]:
    def edit(rows: list[list[bytes]]) -> list[list[bytes]]:
        keep = [i for i, name in enumerate(rows[0]) if name not in names]
        return [[row[i] for i in keep] for row in rows]

    return ticks_edit(edit)


def nan_cells(rows: list[list[bytes]]) -> list[list[bytes]]:
    for i, row in enumerate(rows[1:], 1):
        row[4 + i % 5] = (b"nan", b"inf", b"", b"-inf", b"NaN")[i % 5]
    return rows


def more_ticks(factor: int) -> Callable[[Path], None]:
    """ticks.csv with its rows repeated ``factor`` times (tick numbers going on)."""

    def edit(rows: list[list[bytes]]) -> list[list[bytes]]:
        body = rows[1:]
        out = [rows[0]]
        for k in range(factor):
            out += [[str(int(row[0]) + k * len(body)).encode(), *row[1:]] for row in body]
        return out

    return ticks_edit(edit)


def frames(edit: Callable[[Path, list[bytes]], list[bytes]]) -> Callable[[Path], None]:
    """tactile/ changed by ``edit(folder, index lines)``, which returns the new index lines."""

    def damage(r: Path) -> None:
        index = r / "tactile" / "index.csv"
        _write_lines(index, edit(r / "tactile", _lines(index)))

    return damage


def delete_frames(folder: Path, lines: list[bytes]) -> list[bytes]:
    for name in ("00003.jpg", "00010.jpg", "00020.jpg"):
        (folder / name).unlink()
    return lines


def garble_frames(folder: Path, lines: list[bytes]) -> list[bytes]:
    (folder / "00004.jpg").write_text("not a JPEG", encoding="utf-8")
    (folder / "00040_mask.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)
    return lines


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def huge_frame(folder: Path, lines: list[bytes]) -> list[bytes]:
    """A PNG whose header says 6000 x 6000 px (no pixels behind it)."""
    header = _chunk(b"IHDR", struct.pack(">IIBBBBB", 6000, 6000, 8, 2, 0, 0, 0))
    (folder / "00006.jpg").write_bytes(
        b"\x89PNG\r\n\x1a\n" + header + _chunk(b"IDAT", b"") + _chunk(b"IEND", b"")
    )
    return lines


def escaping_frame(folder: Path, lines: list[bytes]) -> list[bytes]:
    lines[3] = lines[3].replace(b"00002.jpg", b"../events.jsonl")
    return lines


def garbage_index_rows(folder: Path, lines: list[bytes]) -> list[bytes]:
    return [*lines[:5], b"x,y,z", b"1,abc,0.5,1,,00001.jpg,", *lines[5:]]


def deep(levels: int) -> str:
    return "[" * levels + "]" * levels


def yaml_bomb() -> str:
    lines = ["a0: &a0 [" + ", ".join(["x"] * 10) + "]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 9)]
    return "\n".join(lines) + "\nroot: {sequence: {name: r}}\n"


def tree_edit(old: str, new: str, count: int = -1) -> Callable[[Path], None]:
    """tree.yaml with ``old`` replaced by ``new`` (``count`` times; -1: everywhere)."""

    def damage(r: Path) -> None:
        text = (r / "tree.yaml").read_text(encoding="utf-8")
        assert old in text
        (r / "tree.yaml").write_text(text.replace(old, new, count), encoding="utf-8")

    return damage


def config_edit(old: str, new: str) -> Callable[[Path], None]:
    def damage(r: Path) -> None:
        text = (r / "config.yaml").read_text(encoding="utf-8")
        assert old in text
        (r / "config.yaml").write_text(text.replace(old, new, 1), encoding="utf-8")

    return damage


def nothing(r: Path) -> None:
    pass


# -- records that must still be read ---------------------------------------------------------------
@dataclass(frozen=True)
class Read:
    """``argv`` on the damaged record ``r``: exit 0, the warning line (at ``place``, holding
    ``says``) or none, and ``out`` on standard output (for plot: in the SVG)."""

    id: str
    damage: Callable[[Path], None]
    argv: tuple[str, ...]
    place: str | None
    says: str
    out: str
    kind: str = "singulation"


EV = "events.jsonl"
READ = [
    # events.jsonl: what a crash, a disk or a hand leaves in it
    Read(
        "events-cut-mid-line", cut_last_line(EV), REPLAY, EV, "skipped 1 unreadable line(s)", "success after"
    ),
    Read(
        "events-cut-mid-line-plot",
        cut_last_line(EV),
        PLOT,
        EV,
        "skipped 1 unreadable line(s)",
        "contact area",
    ),
    Read(
        "events-garbage-line",
        insert(EV, b"}{ garbage ]"),
        REPLAY,
        EV,
        "skipped 1 unreadable line(s): line 10",
        "singulate/home",
    ),
    Read("events-garbage-line-plot", insert(EV, b"}{ garbage ]"), PLOT, EV, "skipped 1 unreadable", "rub"),
    Read(
        "events-nul-bytes",
        insert(EV, b"\x00" * 64, b'{"tick": 1, "t": 0.1, "kind": "b\x00b"}'),
        REPLAY,
        EV,
        "skipped 2 unreadable line(s)",
        "singulate/home",
    ),
    Read(
        "events-not-utf8",
        insert(EV, b'{"tick": 1, "t": 0.1, "kind": "bb", "key": "\xff\xfe"}'),
        REPLAY,
        EV,
        "line 10 (not UTF-8)",
        "singulate/home",
    ),
    Read(
        "events-nested-1e5",
        insert(EV, deep(100_000).encode()),
        REPLAY,
        EV,
        "nests deeper than 100 levels",
        "singulate/home",
    ),
    Read(
        "events-10mb-garbage-line",
        insert(EV, b"x" * 10_000_000),
        REPLAY,
        EV,
        "skipped 1 unreadable",
        "success",
    ),
    Read(
        "events-10mb-value",
        insert(EV, b'{"tick":5,"t":0.08,"kind":"bb","key":"big","value":"' + b"a" * 10_000_000 + b'"}'),
        ("replay", "r", "--kind", "bb"),
        None,
        "",
        'big = "aaaa',
    ),
    Read(
        "events-not-objects",
        insert(EV, b"[1, 2]", b"42", b'"text"', b"null"),
        REPLAY,
        EV,
        "skipped 4 unreadable line(s): line 10 (a list, not an object)",
        "singulate/home",
    ),
    Read(
        "events-no-tick",
        insert(EV, b'{"t": 0.1, "kind": "bb", "key": "k"}'),
        REPLAY,
        EV,
        "line 10 (no tick number",
        "singulate/home",
    ),
    Read(
        "events-tick-text",
        insert(EV, b'{"tick": "7", "t": 0.1, "kind": "bb"}'),
        REPLAY,
        EV,
        "no tick number",
        "singulate/home",
    ),
    Read(
        "events-tick-huge",
        insert(EV, b'{"tick": 1000000000000000, "t": 0.1, "kind": "bb"}'),
        ("replay", "r", "--at", "1"),
        EV,
        "no tick number from 0 to",
        "state at 1 s:",
    ),
    Read(
        "events-t-nan",
        insert(EV, b'{"tick": 1, "t": NaN, "kind": "bb"}', b'{"tick": 1, "t": 1e999, "kind": "x"}'),
        ("replay", "r", "--at", "3"),
        EV,
        "skipped 2 unreadable line(s): line 10 (no tree time 't')",
        "state at 3 s:",
    ),
    Read(
        "events-kind-number", insert(EV, b'{"tick": 1, "t": 0.1, "kind": 5}'), REPLAY, EV, "no 'kind'", "home"
    ),
    Read(
        "events-status-without-node",
        insert(EV, b'{"tick": 1, "t": 0.1, "kind": "status", "new": 3}'),
        ("replay", "r", "--at", "2"),
        EV,
        "a status event without 'node' and 'new'",
        "state at 2 s:",
    ),
    Read(
        "events-only-garbage",
        write(EV, b"garbage\n\x00\x01\n{"),
        REPLAY,
        EV,
        "skipped 3 unreadable line(s)",
        "success after",
    ),
    Read(
        "events-1000-garbage-lines",
        insert(EV, *([b"%%%"] * 1000)),
        REPLAY,
        EV,
        "skipped 1000 unreadable line(s): line 10 (Expecting value), 11 (Expecting value), "
        "12 (Expecting value) and 997 more",
        "singulate/home",
    ),
    Read("events-empty", write(EV, b""), REPLAY, None, "", "success after"),
    Read("events-empty-plot", write(EV, b""), PLOT, None, "", "gripper width"),
    Read("events-crlf", crlf(EV), ("replay", "r", "--at", "5"), None, "", "    approach [SUCCESS]"),
    # summary.json: missing when the run was killed, cut when the disk filled
    Read(
        "summary-missing",
        remove("summary.json"),
        REPLAY,
        "summary.json",
        "missing (the run did not finish",
        "r: no summary (the run did not finish)",
    ),
    Read("summary-missing-plot", remove("summary.json"), PLOT, "summary.json", "missing", "outcome unknown"),
    Read(
        "summary-truncated", cut_file("summary.json"), REPLAY, "summary.json", "not valid JSON", "no summary"
    ),
    Read(
        "summary-truncated-plot",
        cut_file("summary.json"),
        PLOT,
        "summary.json",
        "not valid JSON",
        "outcome unknown",
    ),
    Read(
        "summary-not-json",
        write("summary.json", "outcome: success\n"),
        REPLAY,
        "summary.json",
        "not valid JSON",
        "no summary",
    ),
    Read(
        "summary-a-list",
        write("summary.json", "[1, 2, 3]"),
        REPLAY,
        "summary.json",
        "a JSON list, not an object",
        "no summary",
    ),
    Read(
        "summary-wrong-types",
        write("summary.json", '{"tree": "t", "outcome": 5, "rate_hz": "fast", "ticks": []}'),
        REPLAY,
        "summary.json",
        "wrong type ignored: outcome (int), ticks (list), rate_hz (str)",
        "t: ? after ? s tree time, ? ticks",
    ),
    Read(
        "summary-rate-zero-plot",
        write("summary.json", '{"outcome": "success", "rate_hz": 0}'),
        PLOT,
        None,
        "",
        "tick period (16.7 ms)",
    ),
    Read(
        "summary-nested",
        write("summary.json", deep(5000)),
        REPLAY,
        "summary.json",
        "nests deeper than 100",
        "no summary",
    ),
    Read(
        "summary-not-utf8",
        write("summary.json", b'{"outcome": "\xff"}'),
        REPLAY,
        "summary.json:1:14",
        "not UTF-8",
        "no summary",
    ),
    Read(
        "summary-a-folder",
        folder_instead("summary.json"),
        REPLAY,
        "summary.json",
        "it is a folder",
        "no summary",
    ),
    # tree.yaml: broken, missing, huge, not a tree
    Read(
        "tree-broken",
        write("tree.yaml", "name: x\nroot: {sequence: [unclosed\n"),
        ("replay", "r", "--at", "5"),
        "tree.yaml:3:1",
        "YAML syntax error",
        "    approach [SUCCESS]",
    ),
    Read(
        "tree-broken-plot",
        write("tree.yaml", "name: x\nroot: {sequence: [unclosed\n"),
        PLOT,
        "tree.yaml",
        "YAML syntax error",
        "lift_holding",
    ),
    Read(
        "tree-missing",
        remove("tree.yaml"),
        ("replay", "r", "--at", "5"),
        "tree.yaml",
        "missing; node names",
        "approach [SUCCESS]",
    ),
    Read(
        "tree-huge",
        write("tree.yaml", "# padding\n" * 300_000),
        REPLAY,
        "tree.yaml",
        "larger than 1024 KiB",
        "success",
    ),
    Read(
        "tree-a-list",
        write("tree.yaml", "[1, 2]\n"),
        REPLAY,
        "tree.yaml",
        "not a resolved tree (no 'root' node)",
        "success",
    ),
    Read(
        "tree-node-without-name",
        tree_edit("name: home\n", "nam: home\n"),
        ("replay", "r", "--at", "1"),
        "tree.yaml",
        "not a resolved tree (root.children[0]: no name)",
        "state at 1 s:",
    ),
    Read(
        "tree-children-not-a-list",
        tree_edit("children:\n", "children: 5\nchildre:\n", 1),
        REPLAY,
        "tree.yaml",
        "root.children: not a list",
        "success",
    ),
    Read(
        "tree-alias-bomb",
        write("tree.yaml", yaml_bomb()),
        REPLAY,
        "tree.yaml",
        "expands to more than",
        "success",
    ),
    Read(
        "tree-yaml-tag",
        write("tree.yaml", "root: !!python/object/apply:os.system ['true']\n"),
        REPLAY,
        "tree.yaml",
        "YAML tags are not allowed",
        "success",
    ),
    Read(
        "tree-nested-300",
        write("tree.yaml", "root: " + deep(300) + "\n"),
        REPLAY,
        "tree.yaml",
        "nesting deeper than 256",
        "success",
    ),
    Read(
        "tree-c-desired-infinite",
        tree_edit("c_desired: 5500\n", "c_desired: .inf\n"),
        PLOT,
        "tree.yaml",
        "c_desired inf is not a finite number",
        "gripper width",
    ),
    # config.yaml: the title's object and seed come from it
    Read(
        "config-broken-plot",
        write("config.yaml", "sim: {object: [\n"),
        PLOT,
        "config.yaml",
        "YAML syntax error",
        "singulation · success",
    ),
    Read(
        "config-not-a-mapping",
        write("config.yaml", "- 1\n- 2\n"),
        PLOT,
        "config.yaml",
        "not a mapping",
        "singulation · success",
    ),
    Read(
        "config-wrong-types",
        write("config.yaml", "sim: {object: [1]}\nseed: x\nmpc: 5\nbackend: 3\n"),
        PLOT,
        None,
        "",
        "singulation · success",
    ),
    Read("config-missing", remove("config.yaml"), REPLAY, "config.yaml", "missing; object, seed", "success"),
    # ticks.csv: garbage rows, columns, NaN, cut short
    Read(
        "ticks-garbage-rows",
        insert("ticks.csv", b"abc,def,ghi", b"1,2,3,x,5,6,7,8,9"),
        PLOT,
        "ticks.csv",
        "skipped 2 unreadable line(s): line 10 (3 fields, expected 9), 11 (a cell that is not a number)",
        "gripper width",
    ),
    Read(
        "ticks-missing-columns",
        drop_columns(b"width_mm", b"left_deg"),
        PLOT,
        "ticks.csv",
        "no column(s) width_mm, left_deg: those readings are not drawn",
        "right angle",
    ),
    Read(
        "ticks-header-garbage",
        ticks_edit(lambda rows: [[b"garbage"], *rows[1:]]),
        PLOT,
        "ticks.csv",
        "names no 'tick' and 't' columns",
        "contact area",
    ),
    Read("ticks-nan-values", ticks_edit(nan_cells), PLOT, None, "", "gripper width"),
    Read(
        "ticks-not-utf8",
        insert("ticks.csv", b"5,0.1,\xff\xfe,0,1,1,1,0,0"),
        PLOT,
        "ticks.csv",
        "line 10 (a cell that is not a number)",
        "gripper width",
    ),
    Read(
        "ticks-cut-mid-line",
        cut_last_line("ticks.csv"),
        PLOT,
        "ticks.csv",
        "skipped 1 unreadable line(s)",
        "gripper width",
    ),
    Read(
        "ticks-tick-huge",
        insert("ticks.csv", b"1e30,0.1,1,0,20,0,0,0,0", b"-4,0.1,1,0,20,0,0,0,0"),
        PLOT,
        "ticks.csv",
        "skipped 2 unreadable line(s): line 10 (a tick number that is not a count)",
        "gripper width",
    ),
    Read(
        "ticks-empty",
        write("ticks.csv", b""),
        PLOT,
        "ticks.csv",
        "names no 'tick' and 't' columns",
        "contact area",
    ),
    # tactile/: the frames replay --monitor shows
    Read(
        "frames-missing",
        frames(delete_frames),
        REPLAY,
        "tactile/index.csv",
        "skipped 3 unreadable line(s)",
        "tactile: ",
    ),
    Read(
        "frames-not-images",
        frames(garble_frames),
        REPLAY,
        "tactile/index.csv",
        "skipped 2 unreadable line(s): line 6 (the tactile frame is not an image file that can be read)",
        "tactile: ",
    ),
    Read(
        "frames-huge-header",
        frames(huge_frame),
        REPLAY,
        "tactile/index.csv",
        "6000x6000 px (inputs.image_pixels)",
        "tactile: ",
    ),
    Read(
        "frames-outside-tactile",
        frames(escaping_frame),
        REPLAY,
        "tactile/index.csv",
        "'../events.jsonl' is not a file name inside tactile/",
        "tactile: ",
    ),
    Read(
        "frames-index-garbage",
        frames(garbage_index_rows),
        REPLAY,
        "tactile/index.csv",
        "skipped 2 unreadable line(s)",
        "tactile: ",
    ),
    Read(
        "frames-index-not-utf8",
        write("tactile/index.csv", b"i,tick,t\n\xff\n"),
        REPLAY,
        "tactile/index.csv:2:1",
        "not UTF-8",
        "success after",
    ),
    Read("frames-folder-missing", remove("tactile"), REPLAY, None, "", "success after"),
    # the other kinds of record
    Read(
        "card-events-cut",
        cut_last_line(EV),
        PLOT,
        EV,
        "skipped 1 unreadable line(s)",
        "explore_x",
        kind="card",
    ),
    Read(
        "card-tree-broken",
        write("tree.yaml", ":\n-"),
        PLOT,
        "tree.yaml",
        "YAML syntax error",
        "contact edge",
        kind="card",
    ),
    Read(
        "trial-record",
        nothing,
        PLOT,
        "ticks.csv",
        "missing (a trial's record keeps its events only)",
        "contact area",
        kind="trial",
    ),
]


def read_ok(outcome: Outcome, case: Read, cwd: Path) -> None:
    """Exit 0 within the bounds, warnings only (the one expected, at its place), the output."""
    what = outcome.describe()
    assert not outcome.timed_out and "Traceback" not in outcome.err + outcome.out, what
    assert outcome.code == 0, what
    lines = outcome.error_lines
    assert all(": warning: " in line for line in lines), what
    if case.place is None:
        assert not [line for line in lines if "ticks.csv: warning: missing" not in line], what
    else:
        mine = [line for line in lines if line.startswith(f"r/{case.place}:")]
        assert len(mine) == 1 and case.says in mine[0], what
    if case.argv[0] == "plot":
        assert f"wrote {Path('fig') / 'run.svg'}" in outcome.out, what
        text = (cwd / "fig" / "run.svg").read_text(encoding="utf-8")
        assert case.out in text, f"{case.out!r} not in the figure\n{what}"
    else:
        assert case.out in outcome.out, what
    assert outcome.seconds < 5 and outcome.max_rss_mib < 1024, what


#: cases that fail for a reason outside the record readers, until it is fixed where it lies
KNOWN: dict[str, str] = {}  # cases that still fail, with why (strict xfail)


@pytest.mark.parametrize(
    "case",
    [
        pytest.param(c, marks=pytest.mark.xfail(reason=KNOWN[c.id], strict=True)) if c.id in KNOWN else c
        for c in READ
    ],
    ids=[c.id for c in READ],
)
def test_a_damaged_record_still_reads(base: dict[str, Path], tmp_path: Path, case: Read) -> None:
    r = tmp_path / "r"
    shutil.copytree(base[case.kind], r)
    case.damage(r)
    read_ok(cli(tmp_path, *case.argv), case, tmp_path)


# -- refused ------------------------------------------------------------------------------------------
def _over(name: str, key: str, r: Path) -> str:
    """``--set inputs.KEY=N`` with N between the size (MiB) or line count of ``name`` and of
    every other file the command reads before it."""
    if key == "file_mib":
        return f"inputs.file_mib={(r / name).stat().st_size / (1 << 20) * 0.9:.4f}"
    return f"inputs.rows={int(len(_lines(r / name)) * 0.9)}"


@dataclass(frozen=True)
class Refused:
    """``argv`` (with ``{over:FILE:KEY}`` for a cap just below FILE) refused at ``place``."""

    id: str
    damage: Callable[[Path], None]
    argv: tuple[str, ...]
    place: str
    says: str
    cap: tuple[str, str] | None = None


REFUSED = [
    Refused("events-above-file-cap", nothing, REPLAY, "r/events.jsonl", "above the cap of", (EV, "file_mib")),
    Refused(
        "events-above-file-cap-plot", nothing, PLOT, "r/events.jsonl", "inputs.file_mib", (EV, "file_mib")
    ),
    Refused("events-above-rows-cap", nothing, REPLAY, "r/events.jsonl", "inputs.rows", (EV, "rows")),
    Refused("events-a-folder", folder_instead(EV), REPLAY, "r/events.jsonl", "it is a folder"),
    Refused("events-missing", remove(EV), REPLAY, "r", "not a run record (no events.jsonl)"),
    Refused("events-missing-plot", remove(EV), PLOT, "r", "not a run record (no events.jsonl)"),
    Refused(
        "ticks-125-mb",
        sparse("ticks.csv", 125 << 20),
        PLOT,
        "r/ticks.csv",
        "125.0 MiB, above the cap of 64 MiB (inputs.file_mib; raise it with --set inputs.file_mib=N)",
    ),
    Refused(
        "ticks-above-file-cap",
        more_ticks(4),
        PLOT,
        "r/ticks.csv",
        "inputs.file_mib",
        ("ticks.csv", "file_mib"),
    ),
    Refused(
        "ticks-above-rows-cap",
        more_ticks(4),
        PLOT,
        "r/ticks.csv",
        "rows of the tick table",
        ("ticks.csv", "rows"),
    ),
    Refused("ticks-a-folder", folder_instead("ticks.csv"), PLOT, "r/ticks.csv", "it is a folder"),
    Refused("folder-missing", shutil.rmtree, REPLAY, "r", "no such folder"),
    Refused("folder-missing-plot", shutil.rmtree, PLOT, "r", "no such folder"),
    Refused("folder-is-a-file", lambda r: (shutil.rmtree(r), r.write_text("x")), REPLAY, "r", "not a folder"),
    Refused(
        "folder-is-a-file-plot", lambda r: (shutil.rmtree(r), r.write_text("x")), PLOT, "r", "not a folder"
    ),
    Refused("folder-empty", lambda r: (shutil.rmtree(r), r.mkdir()), REPLAY, "r", "not a run record"),
    Refused("folder-empty-plot", lambda r: (shutil.rmtree(r), r.mkdir()), PLOT, "r", "not a run record"),
    Refused(
        "tree-missing-monitor",
        remove("tree.yaml"),
        ("replay", "r", "--monitor", "0"),
        "r/tree.yaml",
        "the page needs the resolved tree: missing",
    ),
    # options
    Refused("at-nan", nothing, ("replay", "r", "--at", "nan"), "main.py replay", "expected a finite number"),
    Refused("at-inf", nothing, ("replay", "r", "--at", "inf"), "main.py replay", "expected a finite number"),
    Refused(
        "at-1e400", nothing, ("replay", "r", "--at", "1e400"), "main.py replay", "expected a finite number"
    ),
    Refused(
        "at-negative", nothing, ("replay", "r", "--at", "-1"), "main.py replay", "expected a number >= 0"
    ),
    Refused(
        "at-text", nothing, ("replay", "r", "--at", "abc"), "main.py replay", "expected a number, got 'abc'"
    ),
    Refused(
        "kind-bogus", nothing, ("replay", "r", "--kind", "bogus"), "main.py replay", "unknown kind 'bogus'"
    ),
    Refused(
        "kind-one-bogus",
        nothing,
        ("replay", "r", "--kind", "status,bogus"),
        "main.py replay",
        "unknown kind 'bogus'; expected 'all' or some of start,status",
    ),
    Refused("kind-empty", nothing, ("replay", "r", "--kind", ","), "main.py replay", "no kind in ','"),
    Refused(
        "format-gif", nothing, ("plot", "r", "--format", "gif"), "main.py plot", "expected png and/or svg"
    ),
    Refused(
        "format-empty", nothing, ("plot", "r", "--format", ""), "main.py plot", "expected png and/or svg"
    ),
    # where the figures go
    Refused(
        "out-below-a-file",
        nothing,
        ("plot", "r", "--out", "r/events.jsonl/figs"),
        "r/events.jsonl/figs",
        "'r/events.jsonl' is not a folder",
    ),
    Refused(
        "out-a-file",
        nothing,
        ("plot", "r", "--out", "r/summary.json"),
        "r/summary.json",
        "it is a file, not a folder",
    ),
    Refused(
        "out-missing-parent",
        nothing,
        ("plot", "r", "--out", "nowhere/figs"),
        "nowhere/figs",
        "'nowhere' does not exist",
    ),
    Refused(
        "out-figure-is-a-folder",
        lambda r: (r / "plots" / "run.svg").mkdir(parents=True),
        ("plot", "r", "--format", "svg"),
        "r/plots/run.svg",
        "it is a folder",
    ),
]


@pytest.mark.parametrize("case", REFUSED, ids=[c.id for c in REFUSED])
def test_what_cannot_be_read_or_written_is_refused_in_one_line(
    base: dict[str, Path], tmp_path: Path, case: Refused
) -> None:
    r = tmp_path / "r"
    shutil.copytree(base["singulation"], r)
    case.damage(r)
    sets = ("--set", _over(*case.cap, r)) if case.cap else ()
    refused(cli(tmp_path, *case.argv, *sets), place=case.place, contains=case.says)


def test_a_trials_report_folder_is_not_taken_for_a_run_record(base: dict[str, Path], tmp_path: Path) -> None:
    for command in ("plot", "replay"):
        match = refused(cli(tmp_path, command, str(base["series"])), place=str(base["series"]))
        assert "a trials report, not a run record" in match["message"] and "records/" in match["message"]
