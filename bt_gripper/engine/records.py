"""Run records: ``runs/<UTC stamp>-<tree>/`` with events, summary, resolved tree and config.

``events.jsonl`` holds one JSON object per line (status changes, blackboard writes, device
commands and faults), flushed at the end of every tick, so that a run that is killed still
leaves everything up to its last tick on disk.

Reading a record back (:func:`read_record`) expects exactly that: a last line cut short, a
missing ``summary.json``, a broken ``tree.yaml``. Such lines and files are skipped with one
warning line each and the rest is read; every file goes through :mod:`bt_gripper.inputs`
(JSON) or :mod:`bt_gripper.engine.yamlsrc` (YAML), bounded before it is parsed.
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
    ``keep_in_memory`` every event is also kept in :attr:`events` (tests, ``trials --record failed``);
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


# -- reading a record back ----------------------------------------------------------------------
#: The kinds of events a run writes (``replay --kind`` takes these).
EVENT_KINDS = ("start", "status", "bb", "command", "refused", "fault", "card", "safe_stop", "end")
#: The fields of ``summary.json`` the readers use, with the types they must have.
SUMMARY_TYPES: dict[str, tuple[type, ...]] = {
    "tree": (str,),
    "file": (str,),
    "outcome": (str,),
    "reason": (str, type(None)),
    "ticks": (int,),
    "tree_time_s": (int, float),
    "rate_hz": (int, float),
    "overruns": (int,),
}
MAX_RATE_HZ = 10_000.0


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def finite_number(value: Any, limit: float = 1e300) -> bool:
    """A number (no bool) within +-``limit``: not NaN or infinite, and an int that converts to
    a float (``math.isfinite`` raises on ints too large for one)."""
    return _is_number(value) and -limit < value < limit


def _event_problem(event: dict[str, Any], max_tick: int) -> str | None:
    """Why a JSON object of ``events.jsonl`` is no event the readers can place, or None
    (exact type checks: a bool is no tick number; run once per event, so kept cheap)."""
    tick, t, kind = event.get("tick"), event.get("t"), event.get("kind")
    if type(tick) is not int or not 0 <= tick <= max_tick:
        return f"no tick number from 0 to {max_tick} (inputs.rows)"
    if type(t) not in (int, float) or not -1e300 < t < 1e300:
        return "no tree time 't'"
    if type(kind) is not str:
        return "no 'kind'"
    if kind == "status" and not (type(event.get("node")) is str and type(event.get("new")) is str):
        return "a status event without 'node' and 'new'"
    return None


def read_event_lines(run_dir: Path) -> Any:
    """The events of ``run_dir/events.jsonl`` as :class:`bt_gripper.inputs.Lines`: a line cut
    short by a crash, a garbage line, or an object that is no event (no tick, tree time or
    kind) is skipped and counted, never fatal. A file above ``inputs.file_mib`` or with more
    lines than ``inputs.rows`` is an :class:`InputError`."""
    from .. import inputs

    max_tick = inputs.CAPS.rows
    return inputs.read_jsonl(Path(run_dir) / "events.jsonl", what="event log",
                             check=lambda event: _event_problem(event, max_tick))


def read_events(run_dir: Path) -> list[dict[str, Any]]:
    """The events of a recorded run, in order (unreadable lines skipped: see
    :func:`read_event_lines`, which counts them)."""
    return read_event_lines(run_dir).items


@dataclasses.dataclass
class RunRecord:
    """What a run record folder holds, read so that a crashed or damaged record still reads.

    ``events.jsonl`` must be there (a folder without it is no run record); ``summary.json``,
    ``tree.yaml`` and ``config.yaml`` may be missing, cut short or broken: each such file gives
    one warning line in :attr:`notes` and the record goes on without it.
    """

    folder: Path
    events: list[dict[str, Any]]
    summary: dict[str, Any]  # the fields of SUMMARY_TYPES that have their type ({}: none)
    tree: dict[str, Any] | None  # the resolved tree (None: missing or broken)
    config: dict[str, Any]  # the configuration used ({}: missing or broken)
    notes: list[str] = dataclasses.field(default_factory=list)

    @property
    def tree_name(self) -> str:
        name = (self.tree or {}).get("name", self.summary.get("tree"))
        return str(name) if isinstance(name, (str, int, float)) and name != "" else self.folder.name

    @property
    def rate_hz(self) -> float | None:
        for value in (self.summary.get("rate_hz"), (self.tree or {}).get("rate_hz"), self.setting("rate_hz")):
            if finite_number(value) and 0 < value <= MAX_RATE_HZ:
                return float(value)
        return None

    def setting(self, dotted: str) -> Any:
        """A value of the recorded configuration by its dotted key (None when absent)."""
        node: Any = self.config
        for part in dotted.split("."):
            if not isinstance(node, dict):
                return None
            node = node.get(part)
        return node

    @property
    def seed(self) -> int | None:
        seed = self.setting("seed")
        return seed if isinstance(seed, int) and not isinstance(seed, bool) else None

    @property
    def object_name(self) -> str | None:
        """The simulated object (None on the real cell or when the config does not say)."""
        name = self.setting("sim.object")
        return name if self.setting("backend") in (None, "sim") and isinstance(name, str) else None

    @property
    def c_desired_px(self) -> float | None:
        value = self.setting("mpc.c_desired_px")
        return float(value) if finite_number(value, 1e12) and value > 0 else None

    def warn(self) -> None:
        """Print the notes (one warning line per damaged or missing file) on standard error."""
        import sys

        for note in self.notes:
            print(note, file=sys.stderr)


def _warning(place: Any, message: str) -> str:
    return f"{place}: warning: {message}"


def diagnostic_warning(diagnostic: Any, consequence: str) -> str:
    """A :class:`Diagnostic` as one warning line, with what follows from it."""
    where = diagnostic.file + (f":{diagnostic.line}:{diagnostic.col}" if diagnostic.line else "")
    return _warning(where, f"{diagnostic.message}; {consequence}")


def check_record_folder(folder: Path) -> None:
    """An :class:`InputError` unless ``folder`` is a run record folder (it has events.jsonl)."""
    from ..errors import InputError

    if not folder.exists():
        raise InputError.at(str(folder), "no such folder (a run record is runs/<stamp>-<tree>)")
    if not folder.is_dir():
        raise InputError.at(str(folder), "not a folder: a run record is a folder (runs/<stamp>-<tree>)")
    if (folder / "events.jsonl").exists():
        return
    if (folder / "trials.jsonl").is_file():
        raise InputError.at(str(folder), "a trials report, not a run record: its figures are successes.png "
                                         "and confusion-*.png; a trial's own record is under records/ "
                                         "(trials --record all)")
    raise InputError.at(str(folder), "not a run record (no events.jsonl)")


def read_record(folder: str | Path) -> RunRecord:
    """Read the run record in ``folder`` (see :class:`RunRecord`); an :class:`InputError` when
    it is no record or its ``events.jsonl`` cannot be read at all (above its caps)."""
    folder = Path(folder)
    check_record_folder(folder)
    lines = read_event_lines(folder)
    notes = [note] if (note := lines.note(folder / "events.jsonl")) else []
    summary = _read_summary(folder / "summary.json", notes)
    tree = _read_yaml(folder / "tree.yaml", notes, "node names and phases come from the events alone")
    problem = _tree_problem(tree) if tree is not None else None
    if problem:
        notes.append(_warning(folder / "tree.yaml", f"not a resolved tree ({problem}); node names and "
                                                    "phases come from the events alone"))
        tree = None
    config = _read_yaml(folder / "config.yaml", notes, "object, seed and c_desired are unknown")
    if config is not None and not isinstance(config, dict):
        notes.append(_warning(folder / "config.yaml", "not a mapping of settings; object, seed and "
                                                      "c_desired are unknown"))
        config = None
    return RunRecord(folder, lines.items, summary, tree, config or {}, notes)


def _read_summary(path: Path, notes: list[str]) -> dict[str, Any]:
    from .. import inputs
    from ..errors import InputError

    if not path.exists():
        notes.append(_warning(path, "missing (the run did not finish: killed or crashed?); its outcome "
                                    "is unknown"))
        return {}
    try:
        value = inputs.load_json(path, what="summary")
    except InputError as exc:
        notes.append(diagnostic_warning(exc.diagnostics[0], "the summary is not used"))
        return {}
    if not isinstance(value, dict):
        notes.append(_warning(path, f"a JSON {type(value).__name__}, not an object; the summary is not used"))
        return {}
    kept, wrong = {}, []
    for key, types in SUMMARY_TYPES.items():
        if key not in value:
            continue
        item = value[key]
        if isinstance(item, types) and not (isinstance(item, bool) and bool not in types):
            kept[key] = item
        else:
            wrong.append(f"{key} ({type(item).__name__})")
    if wrong:
        notes.append(_warning(path, f"field(s) of the wrong type ignored: {', '.join(wrong)}"))
    return kept


def _read_yaml(path: Path, notes: list[str], consequence: str) -> Any:
    """A record's YAML file through the bounded loader (size, nesting, aliases, tags); None
    with a note when it is missing or broken."""
    from .yamlsrc import parse_file, plain

    if not path.exists():
        notes.append(_warning(path, f"missing; {consequence}"))
        return None
    value, problems = parse_file(str(path))
    if problems:
        notes.append(diagnostic_warning(problems[0], consequence))
        return None
    return plain(value)


def _tree_problem(resolved: Any) -> str | None:
    """What keeps ``resolved`` from being a resolved tree (``TreeLoader.resolved()``), or None."""
    if not isinstance(resolved, dict) or not isinstance(resolved.get("root"), dict):
        return "no 'root' node"
    stack: list[tuple[str, Any]] = [("root", resolved["root"])]
    while stack:
        where, node = stack.pop()
        if not isinstance(node, dict) or len(node) != 1 or not isinstance(next(iter(node.values())), dict):
            return f"{where}: not a node (a mapping of one kind to its fields)"
        body = next(iter(node.values()))
        name = body.get("name")
        if not isinstance(name, (str, int, float)) or isinstance(name, bool):
            return f"{where}: no name"
        c_desired = body.get("c_desired")
        if _is_number(c_desired) and not finite_number(c_desired, 1e12):
            return f"{where}: c_desired {c_desired!r} is not a finite number"
        stack += [(f"{where}.{key}", body[key]) for key in ("condition", "child") if key in body]
        children = body.get("children")
        if children is not None and not isinstance(children, list):
            return f"{where}.children: not a list"
        stack += [(f"{where}.children[{i}]", child) for i, child in enumerate(children or [])]
    return None
