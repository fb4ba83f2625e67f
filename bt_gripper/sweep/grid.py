"""The grid of a sweep: ``--grid KEY=V1,V2,...`` axes, their cells, and their checks.

A KEY is, in this order of precedence:

1. a parameter of the tree file (its top-level ``params:``), e.g. ``rub_speed_mm_s``;
2. a dotted config key that the loaded config has, e.g. ``mpc.c_desired_px``;
3. a bare name that is the last part of exactly one config key, e.g. ``kp`` for ``rub.kp``.

Each value is YAML (``true``, ``4``, ``0.2``, ``text``) and must have the type of the key's
default. Every cell (one value per axis) is then checked the way a run would check it: its
config through the config readers (ranges of ``mpc``, ``rub``...) and its tree through the
tree loader (the skills' manifests). Any problem is a located :class:`InputError` before a
single trial runs: ``--grid rub_speed_mm_s=2,-1:1:18: error: ...``.

A cell runs the tree through a small wrapper tree that includes it as a file subtree with the
cell's parameters (``with:``), so the user's tree file is used unchanged (TREE_FORMAT.md: a
subtree's ``with`` sets its ``params``); config values go into the trials' config overrides.
"""

from __future__ import annotations

import copy
import itertools
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..compose import load_config, tree_loader
from ..engine.config import Config, validate_config
from ..engine.yamlsrc import Mark, YMap, parse_file, parse_text, plain
from ..errors import Diagnostic, InputError
from ..fields import did_you_mean
from ..trials.plan import is_card_tree

#: Config keys a sweep may not vary: they are the sweep's own axes or its run settings.
RESERVED_CONFIG = (
    "seed",
    "sim.object",
    "backend",
    "include",
    "records",
    "trees",
    "faults",
    "objects",
    "inputs",
)


@dataclass(frozen=True)
class Axis:
    """One ``--grid``: the key as resolved, where it goes, its values and its default."""

    key: str  # tree param name or dotted config key
    kind: str  # "param" | "config"
    values: tuple[Any, ...]
    default: Any
    text: str = ""  # the --grid argument as given (for located errors)
    cols: tuple[int, ...] = ()  # 1-based column of each value in ``text``
    asked: str = ""  # the key as the user wrote it (``kp`` for ``rub.kp``)

    def mark(self, i: int | None = None) -> Mark:
        col = self.cols[i] if i is not None and i < len(self.cols) else 1
        return Mark(f"--grid {self.text}", 1, col)


@dataclass(frozen=True)
class Cell:
    """One setting of every axis; ``baseline``: the tree's and config's defaults."""

    id: str
    settings: tuple[tuple[str, Any], ...]  # (axis key, value) in axis order
    baseline: bool = False

    def label(self) -> str:
        return ", ".join(f"{k}={show(v)}" for k, v in self.settings)

    def params(self, axes: Sequence[Axis]) -> dict[str, Any]:
        kinds = {a.key: a.kind for a in axes}
        return {k: v for k, v in self.settings if kinds[k] == "param"}

    def config(self, axes: Sequence[Axis]) -> dict[str, Any]:
        kinds = {a.key: a.kind for a in axes}
        return {k: v for k, v in self.settings if kinds[k] == "config"}


@dataclass
class TreeInfo:
    """What the grid needs of the tree file: its name, params (defaults resolved), rate, path."""

    path: Path
    use: str  # how a wrapper names it: a name in the search path, or the absolute path
    name: str
    root_name: str
    rate_hz: Any
    params: dict[str, Any] = field(default_factory=dict)
    extra_search: list[str] = field(default_factory=list)  # its folder, when outside trees/
    card: bool = False  # the card insertion (trials.plan.is_card_tree): one object, no rice


def show(value: Any) -> str:
    """A value as it is written in ``--grid`` (YAML/JSON scalars)."""
    return json.dumps(value) if not isinstance(value, str) else value


def tree_info(tree: str, config: dict[str, Any]) -> TreeInfo:
    """Load ``tree`` (raising :class:`InputError` when it does not load) and read its params."""
    loader = tree_loader(config)
    loaded = loader.load(tree)  # located errors of the tree itself come first
    path = loader.find_tree(tree)
    doc, _ = parse_file(str(path))
    raw = doc.get("params") if isinstance(doc, YMap) else None
    params: dict[str, Any] = {}
    for name, default in (raw or {}).items():
        params[str(name)] = _resolve_default(plain(default), config)
    inside = next((folder for folder in loader.search_path if path.is_relative_to(folder)), None)
    use = str(path.relative_to(inside)) if inside is not None else str(path)
    return TreeInfo(
        path=path,
        use=use,
        name=loaded.name,
        root_name=loaded.root.name,
        rate_hz=doc.get("rate_hz") if isinstance(doc, YMap) else None,
        params=params,
        extra_search=[] if inside is not None else [str(path.parent)],
        card=is_card_tree(loaded),
    )


def _resolve_default(value: Any, config: dict[str, Any]) -> Any:
    if isinstance(value, str) and value.startswith("$config."):
        cur: Any = config
        for part in value.split(".")[1:]:
            if not isinstance(cur, dict) or part not in cur:
                return None
            cur = cur[part]
        return cur
    return value


def _config_leaves(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in data.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict) and v:
            out.update(_config_leaves(v, key))
        else:
            out[key] = v
    return out


def _lookup(data: dict[str, Any], dotted: str) -> tuple[bool, Any]:
    cur: Any = data
    for part in dotted.split("."):
        if not isinstance(cur, dict) or part not in cur:
            return False, None
        cur = cur[part]
    return True, cur


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean (true/false)"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "text"
    if value is None:
        return "null"
    return f"a {type(value).__name__}"


def _same_kind(default: Any, value: Any) -> bool:
    if default is None:
        return True
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(default, bool) and isinstance(value, bool)
    if isinstance(default, (int, float)):
        return isinstance(value, (int, float))
    return isinstance(value, type(default))


def parse_axes(texts: Sequence[str], tree: TreeInfo, config: dict[str, Any]) -> list[Axis]:
    """The axes of ``--grid`` arguments; raises :class:`InputError` with every problem found."""
    errors: list[Diagnostic] = []
    axes: list[Axis] = []
    leaves = _config_leaves(config)
    for text in texts:
        where = f"--grid {text}"
        key, sep, raw = text.partition("=")
        key = key.strip()
        if not sep or not key or not raw.strip():
            errors.append(
                Diagnostic(where, 1, 1, "expected KEY=VALUE[,VALUE...], e.g. --grid kp=0.1,0.2,0.4")
            )
            continue
        resolved = _resolve_key(key, tree, config, leaves, where, errors)
        if resolved is None:
            continue
        name, kind, default = resolved
        values: list[Any] = []
        cols: list[int] = []
        col = len(key) + 2
        ok = True
        for part in raw.split(","):
            stripped = part.strip()
            at = col + (len(part) - len(part.lstrip()))
            col += len(part) + 1
            if not stripped:
                errors.append(Diagnostic(where, 1, at, f"{key}: empty value"))
                ok = False
                continue
            value, errs = parse_text(stripped, where)
            if errs or isinstance(value, (YMap, list, dict)):
                errors.append(Diagnostic(where, 1, at, f"{key}: expected a single value, got '{stripped}'"))
                ok = False
                continue
            value = plain(value)
            if isinstance(default, (list, dict)):
                errors.append(
                    Diagnostic(where, 1, at, f"{key}: a grid cannot vary a {type(default).__name__} value")
                )
                ok = False
                break
            if not _same_kind(default, value):
                errors.append(
                    Diagnostic(
                        where,
                        1,
                        at,
                        f"{key}: expected {_type_name(default)} like its default {show(default)}, "
                        f"got {show(value)} ({_type_name(value)})",
                    )
                )
                ok = False
                continue
            if value in values:
                errors.append(Diagnostic(where, 1, at, f"{key}: value {show(value)} given twice"))
                ok = False
                continue
            values.append(value)
            cols.append(at)
        if any(a.key == name for a in axes):
            errors.append(Diagnostic(where, 1, 1, f"{name}: this key has a --grid already"))
            continue
        if ok:
            axes.append(Axis(name, kind, tuple(values), default, text, tuple(cols), key))
    if not texts:
        errors.append(Diagnostic("--grid", 1, 1, "a sweep needs at least one --grid KEY=VALUE[,VALUE...]"))
    if errors:
        raise InputError(errors)
    return axes


def _resolve_key(
    key: str,
    tree: TreeInfo,
    config: dict[str, Any],
    leaves: dict[str, Any],
    where: str,
    errors: list[Diagnostic],
) -> tuple[str, str, Any] | None:
    if key in tree.params:
        return key, "param", tree.params[key]
    found, value = _lookup(config, key)
    candidate = key
    if not found and "." not in key:
        matches = [k for k in leaves if k.rsplit(".", 1)[-1] == key]
        if len(matches) > 1:
            errors.append(
                Diagnostic(
                    where,
                    1,
                    1,
                    f"'{key}' is ambiguous: it names {', '.join(sorted(matches))}; give the dotted key",
                )
            )
            return None
        if matches:
            candidate = matches[0]
            found, value = True, leaves[candidate]
    if not found or isinstance(value, dict):
        names = [*tree.params, *leaves]
        hint = did_you_mean(key, names)
        if not hint and "." not in key:  # a bare name close to the last part of a config key
            close = [
                k
                for k in leaves
                if did_you_mean(key, [k.rsplit(".", 1)[-1]]) or k.rsplit(".", 1)[-1].startswith(key + "_")
            ]
            if close:
                hint = f" (did you mean '{close[0]}'?)"
        if found:  # a section: name what is under it instead of guessing
            hint = f" (keys under it: {', '.join(sorted(value)[:8])}{', ...' if len(value) > 8 else ''})"
        what = (
            "a config section, not a value" if found else "neither a parameter of the tree nor a config key"
        )
        errors.append(
            Diagnostic(
                where,
                1,
                1,
                f"'{key}' is {what}{hint} (tree {tree.name} params: {', '.join(tree.params) or 'none'})",
            )
        )
        return None
    if candidate in RESERVED_CONFIG or any(candidate.startswith(r + ".") for r in RESERVED_CONFIG):
        errors.append(
            Diagnostic(
                where,
                1,
                1,
                f"'{candidate}' cannot be swept: objects, seeds and run settings "
                "are the sweep's own options (--object, --n, --seed)",
            )
        )
        return None
    return candidate, "config", value


def make_cells(axes: Sequence[Axis]) -> list[Cell]:
    """Every combination, first axis slowest; plus a ``defaults`` cell when none is the defaults."""
    cells: list[Cell] = []
    defaults = tuple((a.key, a.default) for a in axes)
    for i, combo in enumerate(itertools.product(*(a.values for a in axes)), 1):
        settings = tuple(zip((a.key for a in axes), combo, strict=True))
        cells.append(Cell(f"c{i:03d}", settings, baseline=settings == defaults))
    if not any(c.baseline for c in cells):
        cells.append(Cell("defaults", defaults, baseline=True))
    return cells


def wrapper_text(tree: TreeInfo, cell: Cell, axes: Sequence[Axis]) -> str:
    """The tree of one cell: the user's tree as a file subtree with the cell's params."""
    params = cell.params(axes)
    lines = [
        f"# sweep cell {cell.id}: {tree.use} with {cell.label() or 'its defaults'}",
        f"name: {tree.name}",
    ]
    if tree.rate_hz is not None:
        lines.append(f"rate_hz: {json.dumps(tree.rate_hz)}")
    lines += [
        "root:",
        "  subtree:",
        f"    name: {json.dumps(tree.root_name)}",
        f"    use: {json.dumps(tree.use)}",
    ]
    if params:
        lines.append("    with: {" + ", ".join(f"{k}: {json.dumps(v)}" for k, v in params.items()) + "}")
    return "\n".join(lines) + "\n"


def config_overrides(
    tree: TreeInfo, cell: Cell, axes: Sequence[Axis], config: dict[str, Any]
) -> dict[str, Any]:
    """The cell's config values, plus the tree's folder on the search path when outside trees/
    (``config``: the data of a checked configuration, which holds every key)."""
    out = dict(cell.config(axes))
    if tree.extra_search:
        path = list(config["trees"]["path"])
        out["trees.path"] = [*path, *tree.extra_search]
    return out


def count_cells(texts: Sequence[str]) -> int:
    """The cells of ``--grid`` arguments before they are parsed: their lengths multiplied."""
    count = 1
    for text in texts:
        count *= max(1, text.partition("=")[2].count(",") + 1)
    return count


class CellChecker:
    """Checks settings as a run would: config readers, then the tree loader against the manifests."""

    def __init__(
        self,
        tree: TreeInfo,
        axes: Sequence[Axis],
        paths: Sequence[str],
        sets: Sequence[str],
        overrides: dict[str, Any],
    ) -> None:
        self.tree = tree
        self.axes = list(axes)
        self.base = load_config(list(paths) or None, list(sets), overrides)
        self.checks = 0  # how many settings were checked (tests: the checks stay few)

    def config(self, values: dict[str, Any]) -> Config:
        cfg = Config(copy.deepcopy(self.base.data), dict(self.base.marks), list(self.base.files))
        for dotted, value in values.items():
            *parents, last = dotted.split(".")
            node = cfg.data
            for part in parents:
                node = node.setdefault(part, {})
            node[last] = copy.deepcopy(value)
            cfg.marks[dotted] = Mark("--grid", 1, 1)
        return cfg

    def check(self, cell: Cell, *, tree: bool = True) -> tuple[list[str], dict[str, Any] | None]:
        """What is wrong with ``cell`` (empty: it would run) and its tree as loaded (resolved;
        None if it did not load or ``tree`` is False: the config only)."""
        self.checks += 1
        cfg = self.config(config_overrides(self.tree, cell, self.axes, self.base.data))
        errors = validate_config(cfg)
        if errors:
            return [d.message for d in errors], None
        if not tree:
            return [], None
        try:
            loaded = tree_loader(cfg.data, settings=cfg.settings).load_text(
                wrapper_text(self.tree, cell, self.axes), f"cell {cell.id}", self.tree.path.parent
            )
        except InputError as exc:
            return [f"{Path(d.file).name}:{d.line}:{d.col}: {d.message}" for d in exc.diagnostics], None
        return [], loaded.resolved()


#: In a reach: the value changed the tree's shape, a name or a text, so it may meet any other.
ANYWHERE = ("*",)


def _node_fields(resolved: dict[str, Any]) -> dict[tuple[Any, ...], Any]:
    """Each node's own fields (not its children, not the subtree it came from) by its place in
    the tree; the tree's own fields and its initial blackboard entries as places of their own."""
    out: dict[tuple[Any, ...], Any] = {
        ("tree",): {k: v for k, v in resolved.items() if k not in ("root", "blackboard")},
    }
    for key, value in (resolved.get("blackboard") or {}).items():
        out[("blackboard", key)] = {"value": value}

    def walk(node: dict[str, Any], place: tuple[Any, ...]) -> None:
        ((kind, body),) = node.items()
        own = {k: v for k, v in body.items() if k not in ("children", "child", "condition", "subtree")}
        out[place] = {"kind": kind, **own}
        kids = [body[k] for k in ("condition", "child") if k in body] + list(body.get("children") or [])
        for i, kid in enumerate(kids):
            walk(kid, (*place, i))

    walk(resolved["root"], ("root",))
    return out


def _reach(base: dict[tuple[Any, ...], Any], other: dict[tuple[Any, ...], Any]) -> frozenset[tuple[Any, ...]]:
    """The places whose numbers or booleans differ between two loads of the tree; ANYWHERE if
    anything else differs (the shape, a kind, a name, a text, a list: keys and structure that the
    checks of other nodes may depend on)."""
    if base.keys() != other.keys():
        return frozenset({ANYWHERE})
    places = set()
    for place, fields in base.items():
        theirs = other[place]
        if fields == theirs:
            continue
        if place == ("tree",) or fields.keys() != theirs.keys():
            return frozenset({ANYWHERE})
        for k, v in fields.items():
            if v != theirs[k] and not (_scalar(v) and _scalar(theirs[k])):
                return frozenset({ANYWHERE})
        places.add(place)
    return frozenset(places)


def _scalar(v: Any) -> bool:
    return isinstance(v, (bool, int, float)) or v is None


def _groups(axes: Sequence[Axis], reach: dict[str, frozenset[tuple[Any, ...]]]) -> list[list[Axis]]:
    """Axes whose checks may depend on each other's values: config keys of one section (its
    reader checks fields against each other) and axes whose values reach one node of the tree
    (a node checks its fields together)."""
    parent = {a.key: a.key for a in axes}

    def find(k: str) -> str:
        while parent[k] != k:
            k = parent[k]
        return k

    def join(a: Axis, b: Axis) -> None:
        parent[find(a.key)] = find(b.key)

    for i, a in enumerate(axes):
        for b in axes[i + 1 :]:
            same_section = a.kind == b.kind == "config" and a.key.split(".")[0] == b.key.split(".")[0]
            ra, rb = reach[a.key], reach[b.key]
            meet = bool(ra and rb) and (ANYWHERE in ra or ANYWHERE in rb or bool(ra & rb))
            if same_section or meet:
                join(a, b)
    groups: dict[str, list[Axis]] = {}
    for a in axes:
        groups.setdefault(find(a.key), []).append(a)
    return [g for g in groups.values() if len(g) > 1]


def check_cells(checker: CellChecker, cells: Sequence[Cell]) -> None:
    """Every grid value on its own (the other axes at their defaults), then the combinations of
    the axes whose checks may depend on each other (:func:`_groups`); a grid whose axes are
    independent is checked in one pass over its values, not one check per cell.

    Raises :class:`InputError` located at the offending ``--grid`` value, or naming the cells
    when only a combination fails.
    """
    axes = checker.axes
    defaults = {a.key: a.default for a in axes}

    def at(values: dict[str, Any]) -> Cell:
        return Cell("check", tuple((k, values.get(k, v)) for k, v in defaults.items()))

    problems, base_tree = checker.check(at({}))
    if problems:
        raise InputError([Diagnostic("--grid", 1, 1, f"the defaults: {p}") for p in problems])
    base = _node_fields(base_tree) if base_tree is not None else {}
    errors: list[Diagnostic] = []
    reach: dict[str, frozenset[tuple[Any, ...]]] = {}
    for axis in axes:
        places: set[tuple[Any, ...]] = set()
        for i, value in enumerate(axis.values):
            if value == axis.default and type(value) is type(axis.default):
                continue
            found, loaded = checker.check(at({axis.key: value}))
            for problem in found:
                m = axis.mark(i)
                errors.append(Diagnostic(m.file, m.line, m.col, f"{axis.asked}={show(value)}: {problem}"))
            if loaded is not None:
                places |= _reach(base, _node_fields(loaded))
        reach[axis.key] = frozenset(places)
    if errors:
        raise InputError(errors)
    for group in _groups(axes, reach):
        tree = any(reach[a.key] for a in group)
        for combo in itertools.product(*(a.values for a in group)):
            values = dict(zip((a.key for a in group), combo, strict=True))
            if sum(v != defaults[k] for k, v in values.items()) < 2:
                continue  # one value off the defaults: checked above
            found, _ = checker.check(at(values), tree=tree)
            if found:
                errors += _combination_errors(cells, values, found)
    if errors:
        raise InputError(errors)


def _combination_errors(
    cells: Sequence[Cell], values: dict[str, Any], problems: list[str]
) -> list[Diagnostic]:
    ids = [c.id for c in cells if all(dict(c.settings).get(k) == v for k, v in values.items())]
    shown = ", ".join(ids[:4]) + (f" and {len(ids) - 4} more" if len(ids) > 4 else "")
    setting = ", ".join(f"{k}={show(v)}" for k, v in values.items())
    return [Diagnostic("--grid", 1, 1, f"cell {shown} ({setting}): {p}") for p in problems]
