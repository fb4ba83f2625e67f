"""The sweep's folder: ``sweep.json`` (the plan) and ``results.csv`` (one line per finished trial).

``results.csv`` is appended to and flushed to disk as each trial finishes, so that a crash
loses at most the trials in flight; a resumed sweep reads it to run only what is missing. A
line cut short by a crash is dropped (and cut from the file) when the file is read back.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any

MANIFEST = "sweep.json"
RESULTS = "results.csv"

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


def columns(grid_keys: list[str]) -> list[str]:
    return ["cell", *(f"grid.{k}" for k in grid_keys), *TRIAL_COLUMNS]


def trial_key(cell: str, obj: str, index: int | str) -> tuple[str, str, int]:
    return cell, obj, int(index)


def write_manifest(folder: Path, manifest: dict[str, Any]) -> None:
    tmp = folder / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, folder / MANIFEST)


def read_manifest(folder: Path) -> dict[str, Any]:
    with open(folder / MANIFEST, encoding="utf-8") as fh:
        data: dict[str, Any] = json.load(fh)
    return data


def read_results(path: Path) -> list[dict[str, str]]:
    """The rows of ``results.csv`` (none if it does not exist), last one kept per trial."""
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):  # the process died in the middle of a line
        text = text[: text.rfind("\n") + 1]
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
    rows: dict[tuple[str, str, int], dict[str, str]] = {}
    for row in csv.DictReader(io.StringIO(text)):
        try:
            rows[trial_key(row["cell"], row["object"], row["index"])] = row
        except (KeyError, TypeError, ValueError):
            continue  # not a row of ours
    return list(rows.values())


class ResultsFile:
    """``results.csv`` opened for appending; :meth:`append` writes one row and syncs it."""

    def __init__(self, path: Path, header: list[str]) -> None:
        self.header = header
        fresh = not path.exists() or path.stat().st_size == 0
        if not fresh:
            with open(path, encoding="utf-8") as fh:
                have = next(csv.reader(fh), [])
            if have != header:
                raise ValueError(f"{path}: its columns {have} are not this sweep's {header}")
        self.fh = open(path, "a", encoding="utf-8", newline="")  # noqa: SIM115 (closed by close())
        self.writer = csv.DictWriter(self.fh, fieldnames=header, lineterminator="\n", extrasaction="ignore")
        if fresh:
            self.writer.writeheader()
            self._sync()

    def append(self, row: dict[str, Any]) -> None:
        self.writer.writerow({k: _text(v) for k, v in row.items()})
        self._sync()

    def _sync(self) -> None:
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        self.fh.close()


def _text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return str(value)
