"""Run records: ``runs/<UTC stamp>-<tree>/`` with events, summary, resolved tree and config.

``events.jsonl`` holds one JSON object per line (status changes, blackboard writes, device
commands and faults), flushed at the end of every tick, so that a run that is killed still
leaves everything up to its last tick on disk.
"""

from __future__ import annotations

import collections
import dataclasses
import datetime as dt
import enum
import json
import math
from pathlib import Path
from typing import IO, Any

import yaml

MAX_LIST_ITEMS = 64
RECENT_EVENTS = 256  # what a recorder without a folder (``--no-record``) keeps: the latest only


def jsonable(value: Any, depth: int = 0) -> Any:
    """A JSON-safe rendering of ``value``: arrays and big objects are summarised, not dumped."""
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if depth > 6:
        return repr(value)[:200]
    shape = getattr(value, "shape", None)
    if shape is not None and hasattr(value, "dtype"):
        if shape == ():
            return jsonable(value.item(), depth + 1)
        if len(shape) == 1 and shape[0] <= MAX_LIST_ITEMS:
            return [jsonable(v, depth + 1) for v in value.tolist()]
        return {"array": list(shape), "dtype": str(value.dtype)}
    if isinstance(value, enum.Enum):
        return value.name
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name), depth + 1) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): jsonable(v, depth + 1) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        items = [jsonable(v, depth + 1) for v in value[:MAX_LIST_ITEMS]]
        return items + ([f"... {len(value) - MAX_LIST_ITEMS} more"] if len(value) > MAX_LIST_ITEMS else [])
    if isinstance(value, (bytes, bytearray)):
        return {"bytes": len(value)}
    return repr(value)[:200]


def utc_stamp() -> str:
    return dt.datetime.now(dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")


def new_run_dir(root: Path, tree_name: str) -> Path:
    """A fresh ``<root>/<UTC stamp>-<tree>`` folder (suffixed if that second is taken)."""
    base = root / f"{utc_stamp()}-{tree_name}"
    path, n = base, 1
    while True:
        try:
            path.mkdir(parents=True, exist_ok=False)
            return path
        except FileExistsError:
            n += 1
            path = base.with_name(f"{base.name}-{n}")


class Recorder:
    """Collects events of a run and writes them to ``run_dir``.

    Events are buffered during a tick and written and flushed by :meth:`flush`. With
    ``keep_in_memory`` every event is also kept in :attr:`events` (tests, ``--records failed``);
    otherwise :attr:`events` holds only the latest :data:`RECENT_EVENTS`, so a long run without
    a folder (``--no-record``) does not grow without bound.
    """

    def __init__(self, run_dir: Path | None = None, *, keep_in_memory: bool = False) -> None:
        self.run_dir = run_dir
        self.keep = keep_in_memory
        self._events: collections.deque[dict[str, Any]] | list[dict[str, Any]] = (
            [] if keep_in_memory else collections.deque(maxlen=RECENT_EVENTS)
        )
        self._pending: list[str] = []
        self._fh: IO[str] | None = None
        self.tick = 0
        self.time_s = 0.0
        if run_dir is not None:
            run_dir.mkdir(parents=True, exist_ok=True)
            self._fh = open(run_dir / "events.jsonl", "a", encoding="utf-8")  # noqa: SIM115

    def event(self, kind: str, **fields: Any) -> None:
        record = {"tick": self.tick, "t": round(self.time_s, 6), "kind": kind, **fields}
        self._events.append(record)
        if self._fh is not None:
            self._pending.append(json.dumps(jsonable(record), separators=(",", ":")))

    @property
    def events(self) -> list[dict[str, Any]]:
        """The events kept in memory (all of them with ``keep_in_memory``, else the latest)."""
        return self._events if isinstance(self._events, list) else list(self._events)

    def device_event(self, event: dict[str, Any]) -> None:
        """A listener for the robot's device events (commands, refusals, faults)."""
        fields = dict(event)
        kind = str(fields.pop("kind", "device"))
        self.event(kind, **fields)

    def flush(self) -> None:
        if self._fh is not None and self._pending:
            self._fh.write("\n".join(self._pending) + "\n")
            self._fh.flush()
            self._pending.clear()

    def write_json(self, name: str, data: Any) -> None:
        if self.run_dir is not None:
            (self.run_dir / name).write_text(json.dumps(jsonable(data), indent=2) + "\n", encoding="utf-8")

    def write_text(self, name: str, text: str) -> None:
        if self.run_dir is not None:
            (self.run_dir / name).write_text(text, encoding="utf-8")

    def write_yaml(self, name: str, data: Any) -> None:
        self.write_text(name, yaml.safe_dump(jsonable(data), sort_keys=False, allow_unicode=True))

    def close(self) -> None:
        self.flush()
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def read_events(run_dir: Path) -> list[dict[str, Any]]:
    """The events of a recorded run, in order."""
    with open(run_dir / "events.jsonl", encoding="utf-8") as fh:
        return [json.loads(line) for line in fh if line.strip()]
