"""Configuration: layered YAML files with ``include:``, ``--set`` overrides, located errors.

``configs/default.yaml`` (the simulated cell) is used when no ``--config`` is given; several
``--config`` files are merged in order, each after the files it names under ``include:``
(relative to itself). Mappings merge key by key; any other value (lists too) replaces. Every
value keeps the file, line and column it came from, so that a bad value is reported as
``FILE:LINE:COL: error: key: message`` like an error in a tree file.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import Diagnostic, InputError
from ..fields import ConfigFieldError, FieldReader
from ..inputs import caps_problems
from .registry import did_you_mean
from .yamlsrc import Mark, YList, YMap, display_path, parse_file, parse_text, plain

BACKENDS = ("sim", "real")

#: Checks of config sections owned by other layers: fn(config) -> list of (key, message).
#: Registered by the layer that owns the section; run by :func:`validate_config`.
SectionCheck = Callable[[dict[str, Any]], list[tuple[str, str]]]


def default_config_path() -> Path:
    return Path(__file__).resolve().parents[2] / "configs" / "default.yaml"


@dataclass
class Config:
    """The merged configuration and where each value came from."""

    data: dict[str, Any]
    marks: dict[str, Mark] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)

    def get(self, key: str, default: Any = None) -> Any:
        """The value at a dotted key (``mpc.horizon``), or ``default``."""
        cur: Any = self.data
        for part in key.split("."):
            if not isinstance(cur, dict) or part not in cur:
                return default
            cur = cur[part]
        return cur

    def locate(self, key: str) -> Mark:
        """Where the value at ``key`` (or its nearest parent, or else a key below it, such as
        ``--set limts.x=1`` for the section ``limts``) was written."""
        parts = key.split(".")
        while parts:
            mark = self.marks.get(".".join(parts))
            if mark is not None:
                return mark
            parts.pop()
        below = next((m for k, m in self.marks.items() if k.startswith(key + ".")), None)
        return below or Mark(self.files[-1] if self.files else "<config>", 1, 1)

    def error(self, key: str, message: str) -> Diagnostic:
        return self.locate(key).error(f"{key}: {message}")


def _record_marks(value: Any, prefix: str, mark: Mark, marks: dict[str, Mark]) -> None:
    # Replacing a subtree forgets the marks of what it replaced.
    for k in [k for k in marks if k == prefix or k.startswith(prefix + ".")]:
        del marks[k]
    marks[prefix] = mark
    if isinstance(value, YMap):
        for k, v in value.items():
            _record_marks(v, f"{prefix}.{k}", value.value_mark(k), marks)


def _merge(dst: dict[str, Any], src: YMap, prefix: str, marks: dict[str, Mark]) -> None:
    for k, v in src.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, YMap) and isinstance(dst.get(k), dict):
            marks.setdefault(key, src.value_mark(k))
            _merge(dst[k], v, key, marks)
        else:
            dst[k] = plain(v)
            _record_marks(v, key, src.value_mark(k), marks)


class _Reader:
    def __init__(self) -> None:
        self.errors: list[Diagnostic] = []
        self.data: dict[str, Any] = {}
        self.marks: dict[str, Mark] = {}
        self.files: list[str] = []

    def read(self, path: Path, stack: tuple[Path, ...] = ()) -> None:
        real = path.resolve()
        shown = display_path(path)
        if real in stack:
            chain = " -> ".join(p.name for p in (*stack, real))
            self.errors.append(Diagnostic(shown, 1, 1, f"include cycle: {chain}"))
            return
        doc, errors = parse_file(str(path), shown)
        self.errors += errors
        if doc is None:
            return
        if not isinstance(doc, YMap):
            self.errors.append(Diagnostic(shown, 1, 1, "a config file must be a mapping of keys to values"))
            return
        includes = doc.get("include", [])
        if isinstance(includes, str):
            includes = [includes]
        if not isinstance(includes, list) or not all(isinstance(i, str) for i in includes):
            self.errors.append(doc.value_mark("include").error("include: expected a list of file names"))
            includes = []
        for i, inc in enumerate(includes):
            target = path.parent / inc
            if not target.is_file():
                mark = includes.item_mark(i) if isinstance(includes, YList) else doc.value_mark("include")
                self.errors.append(mark.error(f"include: file not found: {inc}"))
                continue
            self.read(target, (*stack, real))
        body = YMap({k: v for k, v in doc.items() if k != "include"})
        body.mark, body.key_marks, body.value_marks = doc.mark, doc.key_marks, doc.value_marks
        _merge(self.data, body, "", self.marks)
        self.files.append(shown)

    def apply_set(self, text: str) -> None:
        key, sep, raw = text.partition("=")
        key = key.strip()
        mark = Mark("--set", 0, 0)
        if not sep or not key or any(not p for p in key.split(".")):
            self.errors.append(mark.error(f"--set: expected KEY=VALUE with a dotted KEY, got '{text}'"))
            return
        value, errors = parse_text(raw if raw.strip() else "''", f"--set {key}")
        if errors:
            self.errors.append(mark.error(f"--set {key}: bad value '{raw}': {errors[0].message}"))
            return
        parts = key.split(".")
        cur = self.data
        for i, part in enumerate(parts[:-1]):
            nxt = cur.get(part)
            if nxt is None:
                nxt = cur[part] = {}
            if not isinstance(nxt, dict):
                self.errors.append(mark.error(f"--set {key}: '{'.'.join(parts[: i + 1])}' is not a mapping"))
                return
            cur = nxt
        cur[parts[-1]] = plain(value)
        mark = Mark(f"--set {key}={raw}", 1, len(key) + 2)
        if isinstance(value, YMap):
            _record_marks(value, key, mark, self.marks)
        for k in [k for k in self.marks if k == key or k.startswith(key + ".")]:
            self.marks[k] = mark
        self.marks[key] = mark


#: The command-line option behind each key ``overrides`` may set, for locating its errors.
OVERRIDE_OPTIONS = {"seed": "--seed", "sim.object": "--object", "faults": "--fault"}


def load_config(
    paths: Iterable[str | Path] | None = None,
    sets: Iterable[str] = (),
    overrides: dict[str, Any] | None = None,
) -> Config:
    """Read, merge and validate the configuration; raises :class:`InputError` with every error.

    Args:
        paths: config files in layering order (default: ``configs/default.yaml``).
        sets: ``KEY=VALUE`` overrides (VALUE is YAML: ``--set rate_hz=30``), applied last.
        overrides: values set by command-line options (``--seed``), applied after ``sets``.
    """
    reader = _Reader()
    for p in list(paths or []) or [default_config_path()]:
        path = Path(p)
        if not path.is_file():
            why = "is a folder, not a config file" if path.is_dir() else "config file not found"
            reader.errors.append(Diagnostic.at(str(p), why))
            continue
        reader.read(path)
    for text in sets:
        reader.apply_set(text)
    cfg = Config(reader.data, reader.marks, reader.files)
    for key, value in (overrides or {}).items():
        _set_dotted(cfg.data, key, value)
        cfg.marks[key] = Mark(OVERRIDE_OPTIONS.get(key, "the command line"), 0, 0)
    errors = reader.errors or validate_config(cfg)
    if errors:
        raise InputError(errors)
    return cfg


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    for part in parts[:-1]:
        data = data.setdefault(part, {})
    data[parts[-1]] = copy.deepcopy(value)


_SECTION_CHECKS: list[SectionCheck] = []
#: The top-level keys the engine reads itself.
ENGINE_SECTIONS = ("include", "backend", "rate_hz", "seed", "records", "trees", "faults", "inputs")
_SECTIONS: set[str] = set(ENGINE_SECTIONS)


def register_section_check(fn: SectionCheck, sections: Iterable[str] = ()) -> SectionCheck:
    """Add a check of config sections owned by another layer (drivers, control, skills).

    ``sections`` names the top-level keys that layer owns; a top-level key that no layer owns
    is an error with a did-you-mean.
    """
    _SECTION_CHECKS.append(fn)
    _SECTIONS.update(sections)
    return fn


def engine_checks(data: dict[str, Any]) -> list[tuple[str, str]]:
    """The engine's own keys (backend, rate_hz, seed, records, trees, faults) and unknown sections."""
    out: list[tuple[str, str]] = []
    root = FieldReader(data, "")
    for read in (
        lambda: root.choice("backend", BACKENDS, "sim"),
        lambda: root.number("rate_hz", 60, gt=0, le=1000),
        lambda: root.integer("seed", 0, ge=0),
        lambda: root.child("records", optional=True).string("dir", "runs"),
        lambda: _tree_path(root.child("trees", optional=True)),
        lambda: _faults(root.raw("faults", [])),
    ):
        try:
            read()
        except ConfigFieldError as exc:
            if exc.key == "backend":
                exc = ConfigFieldError(exc.key, exc.message + did_you_mean(str(data["backend"]), BACKENDS))
            out.append((exc.key, exc.message))
    out += caps_problems(data.get("inputs"))
    if len(_SECTIONS) > len(ENGINE_SECTIONS):  # the other layers have said what they own
        for key in data:
            if key not in _SECTIONS:
                out.append((str(key), "unknown config section" + did_you_mean(str(key), _SECTIONS)))
    return out


def _tree_path(trees: FieldReader) -> None:
    path = trees.raw("path", ["trees"])
    if not isinstance(path, list) or not path or not all(isinstance(p, str) and p for p in path):
        raise trees.fail("path", f"expected a non-empty list of folders, got {path!r}")


def _faults(faults: Any) -> None:
    if not isinstance(faults, list):
        raise ConfigFieldError("faults", "expected a list of faults")


def validate_config(cfg: Config) -> list[Diagnostic]:
    """Every error of the merged configuration, located in the file that set the value."""
    problems = engine_checks(cfg.data)
    for check in _SECTION_CHECKS:
        try:
            problems += check(cfg.data)
        except (ConfigFieldError, ValueError) as exc:
            problems.append(_field_problem(exc))
    return [cfg.error(key, message) for key, message in problems]


def _field_problem(exc: Exception) -> tuple[str, str]:
    if isinstance(exc, ConfigFieldError):
        return exc.key, exc.message
    return "config", str(exc)


def located(cfg: Config, exc: Exception) -> InputError:
    """An InputError for a config exception that names its key (``.key`` and ``.message``)."""
    key, message = _field_problem(exc)
    return InputError([cfg.error(key, message)])
