"""The sweep's folder: ``sweep.json`` (the plan), ``results.csv`` (one line per finished trial),
``results.rejected.txt`` (lines set aside) and ``sweep.lock`` (who is working on it).

``results.csv`` is appended to and synced to disk as each trial finishes, so that a crash
loses at most the trials in flight. Every row is one physical line (a value's line ends and
other control characters are written as escapes, ``\\n``), so that the file is read back line
by line: a damaged line (an unterminated quote, garbage, a NUL byte, bytes that are not UTF-8,
a line cut short by a crash) is that line's problem only and never hides the rows after it.
A resumed sweep keeps the rows that are trials of its plan, with the seed and grid values the
plan gives them, once each; every other line (damaged, foreign to the plan, a second row of
a trial) is moved, byte for byte and with its line number and the reason, to
``results.rejected.txt``, and ``results.csv`` is rewritten with the good rows only (atomically:
a new file synced and moved over the old one). A trial whose row was set aside runs again.

``sweep.lock`` is held with ``flock`` by the process working on the folder (the kernel lets go
of it when that process dies, however it dies) and names that process: a second process on the
same folder is refused and told who holds it.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as dt
import fcntl
import io
import json
import math
import os
import re
import socket
import stat
import sys
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import inputs
from ..errors import Diagnostic, InputError
from ..trials.trial import NOT_RUN

MANIFEST = "sweep.json"
RESULTS = "results.csv"
REJECTED = "results.rejected.txt"
LOCK = "sweep.lock"

#: The columns of results.csv after ``cell`` and the grid's ``grid.<key>`` columns.
TRIAL_COLUMNS = (
    "object",
    "index",
    "seed",
    "outcome",
    "held",
    "counted",
    "reason",
    "node",
    "skill",
    "device",
    "tree_time_s",
    "wall_time_s",
    "ticks",
    "label",
    "confidence",
    "rub_cycles_done",
    "rub_cycles_requested",
)
#: Outcomes of a finished trial (``interrupted`` trials are never written).
OUTCOMES = frozenset(
    {"success", "failure", "device_fault", "max_seconds", "stopped", "error", "skipped", "infrastructure"}
)
#: No row of ours comes near this (a reason is a line of text); a longer line is not parsed.
MAX_LINE_BYTES = 64 * 1024
#: Warnings printed per kind of problem before the rest are summed up.
SHOWN_WARNINGS = 10

TrialKey = tuple[str, str, int]


def columns(grid_keys: list[str]) -> list[str]:
    return ["cell", *(f"grid.{k}" for k in grid_keys), *TRIAL_COLUMNS]


def trial_key(cell: str, obj: str, index: int | str) -> TrialKey:
    return cell, obj, int(index)


def _utc_now() -> str:
    return dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


# -- sweep.json ----------------------------------------------------------------------------------
def write_manifest(folder: Path, manifest: dict[str, Any]) -> None:
    inputs.write_output(folder / MANIFEST, json.dumps(manifest, indent=2) + "\n", "sweep plan")


def _is_str_list(v: Any) -> bool:
    return isinstance(v, list) and all(isinstance(x, str) for x in v)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_cells(v: Any) -> bool:
    return isinstance(v, list) and all(
        isinstance(c, dict) and isinstance(c.get("id"), str) and isinstance(c.get("settings"), dict)
        for c in v
    )


#: What --resume reads of sweep.json: key -> (test, what it must be).
_MANIFEST_KEYS: dict[str, tuple[Any, str]] = {
    "tree": (lambda v: isinstance(v, str) and v, "the tree as given (text)"),
    "tree_file": (lambda v: isinstance(v, str) and v, "the tree file's path (text)"),
    "grid": (lambda v: _is_str_list(v) and v, "a non-empty list of --grid arguments (text)"),
    "cells": (lambda v: _is_cells(v) and v, 'a non-empty list of {"id": text, "settings": {...}}'),
    "objects": (lambda v: _is_str_list(v) and v, "a non-empty list of object names"),
    "n": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "seed": (lambda v: _is_int(v) and v >= 0, "an integer >= 0"),
    "config_paths": (_is_str_list, "a list of config file paths"),
    "sets": (_is_str_list, "a list of KEY=VALUE texts"),
    "max_seconds": (
        lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0,
        "a number of seconds > 0",
    ),
}
MANIFEST_VERSION = 1


@dataclass
class Manifest:
    """A checked ``sweep.json``: its values, and where each key is (for located errors)."""

    path: Path
    data: dict[str, Any]
    text: str

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    def place(self, key: str) -> str:
        """``PATH:LINE:COL`` of ``"key":`` (a top-level key as written by us, indented by two, then
        anywhere; ``PATH`` if it is not there)."""
        name = re.escape(json.dumps(key))
        match = None
        for pattern in (rf"^  ({name})\s*:", rf"^\s*({name})\s*:", rf"({name})\s*:"):
            match = match or re.search(pattern, self.text, re.MULTILINE)
        if match is None:
            return str(self.path)
        start = match.start(1)
        line = self.text.count("\n", 0, start) + 1
        return f"{self.path}:{line}:{start - self.text.rfind(chr(10), 0, start)}"

    def error(self, key: str, message: str) -> Diagnostic:
        return Diagnostic.at(self.place(key), f"{key}: {message}")


def read_manifest(folder: Path) -> Manifest:
    """``folder/sweep.json``, bounded (inputs caps) and checked key by key; every problem is a
    located :class:`InputError`."""
    path = folder / MANIFEST
    if not folder.is_dir():
        what = "does not exist" if not folder.exists() else "is not a folder"
        raise InputError.at(str(folder), f"--resume: {what}; give the folder of an earlier sweep")
    if not path.exists():
        raise InputError.at(
            str(path), "--resume: no sweep plan here (no sweep.json): give the folder of an earlier sweep"
        )
    _regular(path, "sweep plan")
    text = inputs.read_text(path, what="sweep plan")
    data = inputs.parse_json(text, path, "sweep plan")
    if not isinstance(data, dict):
        raise InputError.at(str(path), f"the sweep plan is a JSON {type(data).__name__}, not an object")
    m = Manifest(path, data, text)
    errors: list[Diagnostic] = []
    version = data.get("version", MANIFEST_VERSION)
    if version != MANIFEST_VERSION:
        errors.append(m.error("version", f"expected {MANIFEST_VERSION}, got {_brief(version)}"))
    for key, (ok, what) in _MANIFEST_KEYS.items():
        if key not in data:
            errors.append(Diagnostic.at(str(path), f"missing key '{key}' ({what}): the plan is damaged"))
        elif not ok(data[key]):
            errors.append(m.error(key, f"expected {what}, got {_brief(data[key])}"))
    if errors:
        raise InputError(errors)
    return m


def _regular(path: Path, what: str) -> None:
    """A FIFO or a device would block a read or never end: only regular files (and folders,
    which :func:`inputs.read_bytes` names) are read."""
    if path.exists() and not path.is_file() and not path.is_dir():
        raise InputError.at(str(path), f"cannot read the {what}: it is not a regular file")


def _brief(value: Any) -> str:
    return inputs.printable(json.dumps(value), 80)


# -- results.csv ---------------------------------------------------------------------------------
@dataclass
class Rejected:
    """A line of results.csv that is not a row of the plan: where, what it held, why."""

    line: int
    raw: bytes
    why: str


@dataclass
class Results:
    """The good rows of results.csv (in file order) with their lines, and the lines set aside."""

    rows: dict[TrialKey, dict[str, str]] = field(default_factory=dict)
    lines: dict[TrialKey, bytes] = field(default_factory=dict)
    rejected: list[Rejected] = field(default_factory=list)
    clean: bool = True  # False: the file must be rewritten (lines set aside, a header cut short)


def header_line(header: list[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(header)
    return buf.getvalue()


def read_results(path: Path, header: list[str], expected: Mapping[TrialKey, Mapping[str, str]]) -> Results:
    """The rows of ``path`` that are trials of the plan, line by line.

    ``expected`` maps each trial of the plan to the values its row must have (the seed, the
    cell's grid values). A header that is not ``header`` is an error (nothing is read or
    changed: its rows cannot be told apart); any other bad line is set aside (:class:`Rejected`).
    """
    out = Results()
    if not path.exists() and not path.is_symlink():
        return out
    _regular(path, "results file")
    data = inputs.read_bytes(path, what="results file")
    if not data:
        return out
    lines = data.split(b"\n")
    cut = lines.pop()  # b"" when the file ends with a line end; else the last line, cut short
    inputs.check_count(len(lines) + bool(cut), "rows", "lines of the results file", str(path))
    first = lines[0] if lines else cut
    _check_header(path, first, header)
    if not lines:  # the header, cut short of its line end
        out.clean = False
        return out
    first_line: dict[TrialKey, int] = {}
    for number, raw in enumerate(lines[1:], 2):
        if not raw.strip():
            continue
        row, why = _parse(raw, header)
        key, why = _belongs(row, expected) if row is not None else (None, why)
        if key is not None and key in first_line:
            key, why = None, f"a second row of trial {_trial(key)} (the first is line {first_line[key]})"
        if row is None or key is None:
            out.rejected.append(Rejected(number, raw, why))
            continue
        first_line[key] = number
        out.rows[key] = row
        out.lines[key] = raw.rstrip(b"\r")
    if cut:
        out.rejected.append(
            Rejected(len(lines) + 1, cut, "cut short (no line end: the sweep stopped while writing it)")
        )
    out.clean = not out.rejected
    return out


def _check_header(path: Path, raw: bytes, header: list[str]) -> None:
    text = inputs.decode_utf8(raw, path, "results file").rstrip("\r")
    try:
        have = next(csv.reader([text], strict=True), [])
    except csv.Error:
        have = []
    if have != header:
        raise InputError(
            [
                Diagnostic(
                    str(path),
                    1,
                    1,
                    f"the header is not this sweep's columns: expected '{','.join(header)}', got "
                    f"'{inputs.printable(text, 160)}' (the file is left as it is; move it away to start the "
                    "results afresh)",
                )
            ]
        )


def _parse(raw: bytes, header: list[str]) -> tuple[dict[str, str] | None, str]:
    if len(raw) > MAX_LINE_BYTES:
        return None, f"a line of {len(raw)} bytes, longer than any row of a sweep ({MAX_LINE_BYTES})"
    if b"\0" in raw:
        return None, f"a NUL byte at column {raw.index(0) + 1}"
    try:
        text = raw.decode("utf-8").rstrip("\r")
    except UnicodeDecodeError as exc:
        return None, f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at column {exc.start + 1})"
    try:
        fields = next(csv.reader([text], strict=True), [])
    except csv.Error as exc:
        if "unexpected end of data" in str(exc):
            return None, "an unterminated quote"
        return None, f"not a CSV row ({exc})"
    if len(fields) != len(header):
        return None, f"{len(fields)} field(s), not the {len(header)} of the header"
    return dict(zip(header, fields, strict=True)), ""


def _belongs(
    row: dict[str, str], expected: Mapping[TrialKey, Mapping[str, str]]
) -> tuple[TrialKey | None, str]:
    """The row's trial and '' if it is a finished trial of the plan; else (key or None, why)."""
    index = row["index"]
    if not index.isdigit() or not index.isascii():
        return None, f"index '{inputs.printable(index, 40)}' is not a trial number"
    key = trial_key(row["cell"], row["object"], index)
    want = expected.get(key)
    if want is None:
        return None, f"not a trial of this sweep ({_trial(key)})"
    for column, value in want.items():
        if row[column] != value:
            return None, (
                f"{column} is '{inputs.printable(row[column], 40)}' where trial {_trial(key)} of this "
                f"sweep has '{value}'"
            )
    outcome = row["outcome"]
    if outcome not in OUTCOMES:
        return None, f"outcome '{inputs.printable(outcome, 40)}' is not a finished trial's"
    for flag in ("held", "counted"):
        if row[flag] not in ("true", "false"):
            return None, f"{flag} is '{inputs.printable(row[flag], 40)}', not true or false"
    if (row["counted"] == "true") != (outcome not in NOT_RUN):
        return None, f"counted is {row['counted']} for outcome {outcome}"
    for column in ("tree_time_s", "wall_time_s"):
        if not _finite(row[column]):
            return None, f"{column} is '{inputs.printable(row[column], 40)}', not a number"
    if not (row["ticks"].isdigit() and row["ticks"].isascii()):
        return None, f"ticks is '{inputs.printable(row['ticks'], 40)}', not a count"
    return key, ""


def _finite(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def _trial(key: TrialKey) -> str:
    cell, obj, index = key
    return f"{inputs.printable(cell, 40)}/{inputs.printable(obj, 40)}/{index}"


def notes(path: Path, results: Results) -> list[str]:
    """Warning lines for a person about the lines set aside (``results.csv:LINE: warning: ...``)."""
    if not results.rejected:
        return []
    out = [
        f"{path}:{r.line}: warning: {r.why}; the line is set aside in {REJECTED}"
        for r in results.rejected[:SHOWN_WARNINGS]
    ]
    more = len(results.rejected) - SHOWN_WARNINGS
    out.append(
        f"{path}: warning: {len(results.rejected)} line(s) set aside"
        + (f" ({more} more than shown)" if more > 0 else "")
        + f" in {path.with_name(REJECTED)}, with their line numbers; the sweep's trials among them run again"
    )
    return out


def repair(path: Path, header: list[str], results: Results) -> None:
    """Moves the rejected lines to ``results.rejected.txt`` (appended, synced), then replaces
    ``path`` with the header and the good rows (written beside it, synced, moved over it)."""
    if results.clean:
        return
    aside = path.with_name(REJECTED)
    stamp = _utc_now()
    blob = b"".join(
        f"# {stamp}: {path.name} line {r.line}: {r.why}\n".encode() + r.raw + b"\n" for r in results.rejected
    )
    good = header_line(header).encode() + b"".join(line + b"\n" for line in results.lines.values())
    try:
        if blob:
            with open(aside, "ab") as fh:
                fh.write(blob)
                fh.flush()
                os.fsync(fh.fileno())
    except OSError as exc:
        raise InputError.at(str(aside), f"cannot set the bad lines aside: {exc.strerror or exc}") from None
    inputs.write_output(path, good, "results file")
    _sync(path)
    results.clean = True


def _sync(path: Path) -> None:
    """The file and its folder's entry on disk (a rename is durable once the folder is synced)."""
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def text(value: Any) -> str:
    """A value as one line of text: line ends and other control characters become escapes."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    out = json.dumps(value) if isinstance(value, (list, dict)) else str(value)
    return _CONTROL.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), out)


class ResultsFile:
    """``results.csv`` opened for appending; :meth:`append` writes one row and syncs it."""

    def __init__(self, path: Path, header: list[str]) -> None:
        self.path = path
        self.header = header
        try:
            fresh = not path.exists() or path.stat().st_size == 0
            self.fh = open(path, "a", encoding="utf-8", newline="")  # noqa: SIM115 (closed by close())
            self.writer = csv.DictWriter(
                self.fh, fieldnames=header, lineterminator="\n", extrasaction="ignore"
            )
            if fresh:
                self.writer.writeheader()
                self._sync()
        except OSError as exc:
            raise InputError.at(str(path), f"cannot write the results file: {exc.strerror or exc}") from None

    def append(self, row: dict[str, Any]) -> dict[str, str]:
        """Writes ``row`` as one line and syncs it; returns it as written."""
        line = {k: text(v) for k, v in row.items()}
        try:
            self.writer.writerow(line)
            self._sync()
        except OSError as exc:
            why = exc.strerror or exc
            raise InputError.at(str(self.path), f"cannot write the results file: {why}") from None
        return line

    def _sync(self) -> None:
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.fh.close()


# -- sweep.lock ----------------------------------------------------------------------------------
def _holder_text(raw: bytes) -> tuple[str, dict[str, Any]]:
    try:
        info = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        info = None
    if not isinstance(info, dict):
        return "a process that left no readable details", {}
    return (
        f"pid {info.get('pid', '?')} on host {inputs.printable(str(info.get('host', '?')), 60)}, "
        f"since {inputs.printable(str(info.get('started_utc', '?')), 30)} "
        f"({inputs.printable(str(info.get('command', '')), 120)})"
    ), info


@contextlib.contextmanager
def locked(folder: Path) -> Iterator[None]:
    """Holds ``folder/sweep.lock`` for the block: another holder is an :class:`InputError` naming
    it (pid, host, start); a lock left by a process that is gone is taken over with a warning.

    The lock file is emptied, never removed, when the block ends: removing it would let a
    second process lock a file that a third one no longer sees.
    """
    path = folder / LOCK
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK, 0o644)
    except OSError as exc:
        raise InputError.at(str(path), f"cannot open the sweep's lock file: {exc.strerror or exc}") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise InputError.at(str(path), "the sweep's lock file is not a regular file; remove it")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder, _ = _holder_text(os.pread(fd, 64 * 1024, 0))
            raise InputError.at(
                str(path),
                f"another process is working on this sweep: {holder}; wait for it to end or stop it",
            ) from None
        left = os.pread(fd, 64 * 1024, 0)
        if left.strip():
            holder, info = _holder_text(left)
            gone = "that process is gone" if _gone(info) else "that process no longer holds it"
            print(f"{path}: warning: took over the lock of {holder}: {gone}", file=sys.stderr)
        me = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started_utc": _utc_now(),
            "command": " ".join(sys.argv),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(me) + "\n").encode(), 0)
        os.fsync(fd)
        try:
            yield
        finally:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, 0)
    finally:
        os.close(fd)  # lets go of the flock


def _gone(info: dict[str, Any]) -> bool:
    """Whether the process named in a lock file is known to be dead (on this host)."""
    pid = info.get("pid")
    if info.get("host") != socket.gethostname() or not _is_int(pid) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    return False
