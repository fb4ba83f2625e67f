"""Configuration: layered YAML files with ``include:``, ``--set`` overrides, located errors.

``configs/default.yaml`` (the simulated cell) is always read first; each ``--config`` file is
then layered over it in order, each after the files it names under ``include:`` (relative to
itself), so a file changes only the keys it names. Mappings merge key by key; any other value
(lists too) replaces. Every value keeps the file, line and column it came from.

The merged mapping is then checked as one typed object (``bt_gripper.settings.Settings``, every
section declared by the layer that owns it): every error at once, each reported where its value
was written, as ``FILE:LINE:COL: error: key: message`` like an error in a tree file, before
anything runs. ``Config.data`` stays the plain merged mapping (``$config.A.B`` in trees, run
records); ``Config.settings`` is the checked object.
"""

from __future__ import annotations

import copy
import importlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import Diagnostic, InputError
from .yamlsrc import Mark, YList, YMap, display_path, parse_file, parse_text, plain

#: The module that makes the application's typed settings from the sections the layers declare:
#: ``settings_model()`` (the pydantic model of a whole configuration) and ``file_problems(settings)``
#: (what only a file can say). The engine knows no section; it imports this when it checks one.
SETTINGS = "bt_gripper.settings"


def default_config_path() -> Path:
    return Path(__file__).resolve().parents[2] / "configs" / "default.yaml"


@dataclass
class Config:
    """The merged configuration, where each value came from, and its checked settings."""

    data: dict[str, Any]
    marks: dict[str, Mark] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    _checked: tuple[str, Any] | None = field(default=None, repr=False)

    @property
    def settings(self) -> Any:
        """The checked settings of :attr:`data` (checked again if ``data`` was changed since);
        raises :class:`InputError` with every error, located."""
        stamp = repr(self.data)
        if self._checked is None or self._checked[0] != stamp:
            errors = validate_config(self)
            if errors:
                raise InputError(errors)
        assert self._checked is not None
        return self._checked[1]

    def get(self, key: str, default: Any = None) -> Any:
        """The value at a dotted key (``mpc.horizon``), or ``default``."""
        cur: Any = self.data
        for part in key.split("."):
            if not isinstance(cur, dict) or part not in cur:
                return default
            cur = cur[part]
        return cur

    def locate(self, key: str) -> Mark:
        """Where the value at ``key`` (``faults[0].at_s``; or its nearest parent, or else a key
        below it, such as ``--set limts.x=1`` for the section ``limts``) was written."""
        from ..sections import dotted, split_key

        parts = list(split_key(key))
        while parts:
            here = dotted(parts)
            mark = self.marks.get(here) or next((m for k, m in self.marks.items() if _below(k, here)), None)
            if mark is not None:
                return mark
            parts.pop()
        return Mark(self.files[-1] if self.files else "<config>", 1, 1)

    def error(self, key: str, message: str) -> Diagnostic:
        return self.locate(key).error(f"{key}: {message}")


def _below(key: str, prefix: str) -> bool:
    """``key`` is ``prefix`` or a key inside it (``a.b``, ``a[0]`` inside ``a``)."""
    return key == prefix or key.startswith((prefix + ".", prefix + "["))


def _record_marks(value: Any, prefix: str, mark: Mark, marks: dict[str, Mark]) -> None:
    # Replacing a subtree forgets the marks of what it replaced.
    for k in [k for k in marks if _below(k, prefix)]:
        del marks[k]
    _add_marks(value, prefix, mark, marks)


def _add_marks(value: Any, prefix: str, mark: Mark, marks: dict[str, Mark]) -> None:
    marks[prefix] = mark
    if isinstance(value, YMap):
        for k, v in value.items():
            _add_marks(v, f"{prefix}.{k}", value.value_mark(k), marks)
    elif isinstance(value, YList):
        for i, v in enumerate(value):
            _add_marks(v, f"{prefix}[{i}]", value.item_mark(i), marks)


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
        for k in [k for k in self.marks if _below(k, key)]:
            del self.marks[k]  # and set again below, in the order the values were given
            self.marks[k] = mark
        self.marks.pop(key, None)
        self.marks[key] = mark


#: The command-line option behind each key ``overrides`` may set, for locating its errors.
OVERRIDE_OPTIONS = {"seed": "--seed", "sim.object": "--object", "faults": "--fault"}


def load_config(
    paths: Iterable[str | Path] | None = None,
    sets: Iterable[str] = (),
    overrides: dict[str, Any] | None = None,
    additions: dict[str, list[Any]] | None = None,
) -> Config:
    """Read, merge and check the configuration; raises :class:`InputError` with every error.

    Args:
        paths: config files layered, in order, over ``configs/default.yaml`` (always read first).
        sets: ``KEY=VALUE`` overrides (VALUE is YAML: ``--set rate_hz=30``), applied after them.
        overrides: values set by command-line options (``--seed``), applied after ``sets``.
        additions: items command-line options add to a list (``--fault``: ``faults``), after
            the items the files and ``sets`` gave it.
    """
    reader = _Reader()
    for p in [default_config_path(), *(paths or [])]:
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
    for key, items in (additions or {}).items():
        given = cfg.get(key)
        if items and isinstance(given, list):  # not a list: the check says so, at the file's value
            _set_dotted(cfg.data, key, [*given, *items])
            for i in range(len(given), len(given) + len(items)):
                cfg.marks[f"{key}[{i}]"] = Mark(OVERRIDE_OPTIONS.get(key, "the command line"), 0, 0)
    errors = reader.errors or validate_config(cfg)
    if errors:
        raise InputError(errors)
    _LOADED[id(cfg.data)] = cfg
    while len(_LOADED) > 16:
        del _LOADED[next(iter(_LOADED))]
    return cfg


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    for part in parts[:-1]:
        data = data.setdefault(part, {})
    data[parts[-1]] = copy.deepcopy(value)


def validate_config(cfg: Config) -> list[Diagnostic]:
    """Every error of the merged configuration, located in the file that set the value, in the
    order they were written (an empty list: ``cfg.settings`` holds the checked settings)."""
    from pydantic import ValidationError

    from ..sections import problems

    composed = importlib.import_module(SETTINGS)
    model = composed.settings_model()
    try:
        settings = model.model_validate(cfg.data)
    except ValidationError as exc:
        found = problems(exc, model)
    else:
        found = composed.file_problems(settings)
        if not found:
            # What no file wrote takes its model's default: ``data`` is the whole configuration
            # (``$config.rub.kp`` in a tree, a sweep's config keys, the run record's config.yaml).
            _fill(cfg.data, settings.model_dump(mode="json", by_alias=True))
            cfg._checked = (repr(cfg.data), settings)
    rank: dict[str, int] = {}
    for mark in cfg.marks.values():  # the order the files, --set values and options were read in
        rank.setdefault(mark.file, len(rank))
    errors = [cfg.error(key, message) for key, message in found]
    return sorted(errors, key=lambda d: (rank.get(d.file, len(rank)), d.line, d.col))


def _fill(data: dict[str, Any], defaults: dict[str, Any]) -> None:
    for key, value in defaults.items():
        if key not in data:
            if value is not None:
                data[key] = value
        elif isinstance(value, dict) and isinstance(data[key], dict):
            _fill(data[key], value)


_LOADED: dict[int, Config] = {}
_DEFAULTS: list[Config] = []


def _default_config() -> Config:
    if not _DEFAULTS:
        _DEFAULTS.append(load_config())
    return _DEFAULTS[0]


def default_settings() -> Any:
    """The checked settings of configs/default.yaml alone (read once per process): where a plain
    mapping leaves a key out, the one default of that key."""
    return _default_config().settings


def config_of(data: Mapping[str, Any]) -> Config:
    """The configuration of a plain config mapping: the one :func:`load_config` made of it, or
    else ``data`` layered over the default configuration (checked when its settings are read)."""
    cfg = _LOADED.get(id(data))
    if cfg is not None and cfg.data is data:
        return cfg
    base = _default_config()
    layered = Config(copy.deepcopy(base.data), dict(base.marks), list(base.files))
    given = {k: v for k, v in data.items() if k != "include"}  # no file to be relative to
    _merge_plain(layered.data, given)
    for key in given:  # what the mapping sets was written nowhere in a file
        _record_marks(None, str(key), Mark("<config>", 0, 0), layered.marks)
    return layered


def settings_of(data: Mapping[str, Any]) -> Any:
    """The checked settings of a plain config mapping (:func:`config_of`); InputError with every
    error."""
    return config_of(data).settings


def _merge_plain(dst: dict[str, Any], src: Mapping[str, Any]) -> None:
    for k, v in src.items():
        if isinstance(v, Mapping) and isinstance(dst.get(k), dict):
            _merge_plain(dst[k], v)
        else:
            dst[k] = copy.deepcopy(v)


def located(cfg: Config, exc: Exception) -> InputError:
    """An InputError for a config exception that names its key (``.key`` and ``.message``)."""
    key, message = getattr(exc, "key", "config"), getattr(exc, "message", str(exc))
    return InputError([cfg.error(key, message)])
