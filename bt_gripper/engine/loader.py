"""Tree files (TREE_FORMAT.md sections 1-3) to py_trees trees, with every error of a file in one pass.

The loader walks the YAML once: it checks each node against the tree language and each skill
against its manifest, resolves ``$params`` and ``$config`` references, expands local and file
subtrees (with ``with:`` and ``remap:``), and builds the behaviours, collecting located
diagnostics instead of stopping at the first. Node names are derived deterministically from
the kind, the skill or subtree name and the position among siblings.
"""

from __future__ import annotations

import difflib
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from py_trees import behaviour

from ..errors import Diagnostic, InputError
from . import nodes
from .nodes.base import Ref, has_refs
from .nodes.leaves import CHECK_OPS
from .registry import SkillRegistry, check_value, did_you_mean
from .yamlsrc import INVALID_VALUE, Mark, YList, YMap, display_path, parse_file, parse_text

MAX_NODE_DEPTH = 64
MAX_NODES = 20_000
TREE_NAME_RE = re.compile(r"^[a-z0-9_]+$")
PARAM_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
BB_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
REF_RE = re.compile(r"^\{\s*([^{}\s]+)\s*\}$")

COMPOSITES = (
    "sequence",
    "reactive_sequence",
    "selector",
    "fallback",
    "reactive_selector",
    "reactive_fallback",
    "parallel",
)
DECORATORS = (
    "retry",
    "repeat",
    "timeout",
    "delay",
    "inverter",
    "force_success",
    "force_failure",
    "oneshot",
    "guard",
)
LEAVES = ("skill", "check", "set", "wait", "subtree")
KINDS = COMPOSITES + DECORATORS + LEAVES
TOP_KEYS = ("name", "description", "rate_hz", "params", "blackboard", "subtrees", "root")
SUBTREE_KEYS = ("description", "params", "root")
_DECORATOR_KEYS = {
    "retry": ("attempts",),
    "repeat": ("times",),
    "timeout": ("seconds",),
    "delay": ("seconds",),
    "guard": ("condition",),
}
_NODE_EXTRA_KEYS = {"skill": ("name", "with", "out"), "subtree": ("name", "with", "remap")}


@dataclass
class LoadedTree:
    """A loaded, validated tree: its py_trees root and what a run needs besides."""

    name: str
    description: str
    file: str
    rate_hz: float
    root: behaviour.Behaviour
    blackboard: list[tuple[str, Any]] = field(default_factory=list)
    files: list[str] = field(default_factory=list)

    def iter_nodes(self) -> Iterator[behaviour.Behaviour]:
        """Every node, parents before children, in file order."""
        stack = [self.root]
        while stack:
            node = stack.pop()
            yield node
            stack.extend(reversed(node.children))

    def find(self, name_or_path: str) -> behaviour.Behaviour:
        """The node with this path (``a/b/c``), path suffix (``b/c``) or unique name."""
        from .context import node_path

        found = [
            n
            for n in self.iter_nodes()
            if node_path(n) == name_or_path or node_path(n).endswith("/" + name_or_path)
        ]
        exact = [n for n in found if node_path(n) == name_or_path]
        if exact:
            return exact[0]
        if len(found) == 1:
            return found[0]
        if not found:
            raise KeyError(f"no node '{name_or_path}'{did_you_mean(name_or_path, self.paths())}")
        raise KeyError(f"'{name_or_path}' is ambiguous: " + ", ".join(node_path(n) for n in found))

    def paths(self) -> list[str]:
        from .context import node_path

        return [node_path(n) for n in self.iter_nodes()]

    def resolved(self) -> dict[str, Any]:
        """The tree as plain data after every reference was resolved (for records and ``show``)."""
        return {
            "name": self.name,
            "description": self.description,
            "rate_hz": self.rate_hz,
            "blackboard": {k: _plain_value(v) for k, v in self.blackboard},
            "root": describe_node(self.root),
        }

    def resolved_text(self) -> str:
        return yaml.safe_dump(self.resolved(), sort_keys=False, allow_unicode=True, width=100)


def _plain_value(v: Any) -> Any:
    if isinstance(v, Ref):
        return str(v)
    if isinstance(v, list):
        return [_plain_value(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _plain_value(x) for k, x in v.items()}
    return v


def describe_node(node: behaviour.Behaviour) -> dict[str, Any]:
    """``{kind: {name, params..., children|child}}`` of a built node, recursively."""
    kind = getattr(node, "kind", "") or type(node).__name__
    body: dict[str, Any] = {"name": node.name}
    body.update({k: _plain_value(v) for k, v in getattr(node, "spec", {}).items()})
    kids = list(node.children)
    if kind == "guard":
        body["condition"] = describe_node(kids[0])
        body["child"] = describe_node(kids[1])
    elif kind in DECORATORS:
        body["child"] = describe_node(kids[0])
    elif kids:
        body["children"] = [describe_node(c) for c in kids]
    return {kind: body}


@dataclass
class _File:
    path: Path | None  # None for text loaded from memory
    display: str
    doc: YMap
    subtrees: dict[str, YMap]


@dataclass
class _Scope:
    file: _File
    params: dict[str, Any]
    remap: dict[str, str]
    parent: _Scope | None
    stack: tuple[str, ...]

    def map_key(self, key: str) -> str:
        """The blackboard key that ``key`` names inside this scope (remaps are already final)."""
        for inner, outer in self.remap.items():
            if key == inner:
                return outer
            if key.startswith(inner + "."):
                return outer + key[len(inner) :]
        return self.parent.map_key(key) if self.parent is not None else key


def repo_root() -> Path:
    return Path(__file__).resolve().parents[2]


class TreeLoader:
    """Loads tree files against a skill registry and a configuration.

    Args:
        registry: the skills that trees may use.
        config: the loaded configuration (for ``$config`` references and named poses).
        search_path: folders where tree files named without a path are found (``trees/``);
            subtree files must lie inside one of them or beside the top-level tree file.
    """

    def __init__(
        self,
        registry: SkillRegistry,
        config: dict[str, Any] | None = None,
        search_path: list[Path] | None = None,
    ) -> None:
        self.registry = registry
        self.config = config or {}
        if search_path is None:
            raw = (self.config.get("trees") or {}).get("path") or ["trees"]
            search_path = [Path(p) if Path(p).is_absolute() else repo_root() / p for p in raw]
        self.search_path = [p.resolve() for p in search_path]
        self.default_rate_hz = float(self.config.get("rate_hz", 60))
        self._errors: list[Diagnostic] = []
        self._files: dict[Path, _File | None] = {}
        self._roots: list[Path] = []
        self._node_count = 0
        self._extra_bb: list[tuple[str, Any]] = []
        self._base_dir_for_text = Path.cwd()

    # -- entry points -----------------------------------------------------------------------
    def find_tree(self, name: str) -> Path:
        """A tree given as a path, or as a name (with or without ``.yaml``) in the search path."""
        candidates = [Path(name)]
        for folder in self.search_path:
            candidates += [folder / name, folder / f"{name}.yaml", folder / f"{name}.yml"]
        for c in candidates:
            if c.is_file():
                return c.resolve()
        known = sorted(
            p.stem for folder in self.search_path if folder.is_dir() for p in folder.glob("*.y*ml")
        )
        raise InputError(
            [
                Diagnostic(
                    name,
                    1,
                    1,
                    f"tree file not found (looked in: "
                    f"{', '.join(display_path(f) for f in self.search_path)})"
                    f"{did_you_mean(Path(name).stem, known)}",
                )
            ]
        )

    def load(self, name: str | Path) -> LoadedTree:
        """Load, validate and build a tree file; raises :class:`InputError` with every error."""
        path = self.find_tree(str(name))
        self._roots = [*self.search_path, path.parent]
        file = self._read_file(path)
        return self._finish(file)

    def load_text(self, text: str, filename: str = "<tree>", base_dir: Path | None = None) -> LoadedTree:
        """Load a tree from a string (tests, tools); subtree files resolve from ``base_dir``."""
        base = (base_dir or Path.cwd()).resolve()
        self._roots = [*self.search_path, base]
        self._base_dir_for_text = base
        doc, errors = parse_text(text, filename)
        self._errors += errors
        file = self._make_file(None, filename, doc) if doc is not None else None
        return self._finish(file)

    # -- files ------------------------------------------------------------------------------
    def _finish(self, file: _File | None) -> LoadedTree:
        tree = None
        if file is not None:
            tree = self._build_tree(file)
        if self._errors or tree is None:
            errors = sorted(set(self._errors), key=lambda d: (d.file, d.line, d.col, d.message))
            raise InputError(
                errors or [Diagnostic(file.display if file else "<tree>", 1, 1, "tree could not be loaded")]
            )
        return tree

    def _read_file(self, path: Path) -> _File | None:
        if path in self._files:
            return self._files[path]
        doc, errors = parse_file(str(path), display_path(path))
        self._errors += errors
        file = self._make_file(path, display_path(path), doc) if doc is not None else None
        self._files[path] = file
        return file

    def _make_file(self, path: Path | None, display: str, doc: Any) -> _File | None:
        if not isinstance(doc, YMap):
            self._errors.append(
                Diagnostic(
                    display,
                    1,
                    1,
                    f"a tree file must be a mapping with 'name' and 'root', got {type(doc).__name__}",
                )
            )
            return None
        for key in doc:
            if key not in TOP_KEYS:
                self._err(doc.key_mark(key), f"unknown top-level key '{key}'{did_you_mean(key, TOP_KEYS)}")
        subtrees: dict[str, YMap] = {}
        raw = doc.get("subtrees")
        if raw is not None:
            if not isinstance(raw, YMap):
                self._err(doc.value_mark("subtrees"), "subtrees: expected a mapping of name to subtree")
            else:
                for sname, sub in raw.items():
                    if not isinstance(sub, YMap):
                        self._err(raw.value_mark(sname), f"subtree '{sname}': expected a mapping with 'root'")
                        continue
                    for key in sub:
                        if key not in SUBTREE_KEYS:
                            self._err(
                                sub.key_mark(key),
                                f"subtree '{sname}': unknown key '{key}'{did_you_mean(key, SUBTREE_KEYS)}",
                            )
                    if "root" not in sub:
                        self._err(raw.key_mark(sname), f"subtree '{sname}': missing 'root'")
                    subtrees[sname] = sub
        return _File(path, display, doc, subtrees)

    def _build_tree(self, file: _File) -> LoadedTree | None:
        doc = file.doc
        name = doc.get("name")
        if "name" not in doc:
            self._missing(doc, "name", doc.mark, "missing 'name' (the tree's name, [a-z0-9_]+)")
        elif not isinstance(name, str) or not TREE_NAME_RE.match(name):
            self._err(doc.value_mark("name"), f"name: expected [a-z0-9_]+, got {name!r}")
        description = doc.get("description", "")
        if not isinstance(description, str):
            self._err(doc.value_mark("description"), "description: expected text")
            description = ""
        rate_hz = doc.get("rate_hz", self.default_rate_hz)
        if not _number(rate_hz) or not 0 < rate_hz <= 1000:
            self._err(doc.value_mark("rate_hz"), f"rate_hz: expected a number in (0, 1000], got {rate_hz!r}")
            rate_hz = self.default_rate_hz
        scope = _Scope(file, {}, {}, None, (self._file_id(file),))
        scope.params = self._declared_params(doc, scope)
        init = self._initial_blackboard(doc, scope)
        if "root" not in doc:
            self._missing(doc, "root", doc.mark, "missing 'root' (exactly one node)")
            return None
        root = self._node(
            doc["root"],
            doc.value_mark("root"),
            scope,
            self._default_name(doc["root"], 0, [doc["root"]]),
            "",
            1,
        )
        if root is None:
            return None
        files = sorted(f.display for f in self._files.values() if f is not None)
        return LoadedTree(
            name=str(name),
            description=description,
            file=file.display,
            rate_hz=float(rate_hz),
            root=root,
            blackboard=init + self._extra_bb,
            files=files or [file.display],
        )

    def _file_id(self, file: _File) -> str:
        return str(file.path) if file.path is not None else file.display

    def _initial_blackboard(self, doc: YMap, scope: _Scope) -> list[tuple[str, Any]]:
        raw = doc.get("blackboard")
        if raw is None:
            return []
        if not isinstance(raw, YMap):
            self._err(doc.value_mark("blackboard"), "blackboard: expected a mapping of key to value")
            return []
        out = []
        for key, value in raw.items():
            if not BB_KEY_RE.match(key):
                self._err(raw.key_mark(key), f"blackboard: bad key '{key}' (expected a dot path like a.b_c)")
                continue
            resolved = self._value(value, raw.value_mark(key), scope, f"blackboard.{key}")
            if has_refs(resolved):
                self._err(raw.value_mark(key), f"blackboard.{key}: initial values cannot read the blackboard")
            out.append((scope.map_key(key), resolved))
        return out

    def _declared_params(self, owner: YMap, scope: _Scope) -> dict[str, Any]:
        """A tree's or subtree's params: declared defaults, overridden by the caller's ``with``."""
        raw = owner.get("params")
        declared: dict[str, Any] = {}
        if raw is not None and not isinstance(raw, YMap):
            self._err(owner.value_mark("params"), "params: expected a mapping of name to default")
        elif raw is not None:
            for pname, default in raw.items():
                if not PARAM_NAME_RE.match(pname):
                    self._err(raw.key_mark(pname), f"params: bad name '{pname}'")
                declared[pname] = self._value(
                    default, raw.value_mark(pname), scope, f"params.{pname}", allow_params=False
                )
        return declared

    # -- nodes ------------------------------------------------------------------------------
    def _err(self, mark: Mark, message: str) -> None:
        self._errors.append(mark.error(message))

    def _missing(self, where: dict[str, Any], key: str, mark: Mark, message: str) -> None:
        """Report a missing key, unless a misspelt key already named it as 'did you mean'."""
        if not difflib.get_close_matches(key, [k for k in where if k != key], n=1, cutoff=0.6):
            self._err(mark, message)

    @staticmethod
    def _peek(y: Any) -> tuple[str | None, Any]:
        """(kind, explicit name) of a node mapping, without checking it."""
        if not isinstance(y, dict):
            return None, None
        kinds = [k for k in y if k in KINDS]
        kind = kinds[0] if len(kinds) == 1 else None
        name = y.get("name")
        if name is None and kind in COMPOSITES + DECORATORS and isinstance(y.get(kind), dict):
            name = y[kind].get("name")
        return kind, name

    def _default_name(self, y: Any, index: int, siblings: list[Any]) -> str:
        kind, name = self._peek(y)
        if isinstance(name, str) and name:
            return name
        base = self._base_name(y, kind)
        taken = [
            self._peek(s)[1] if isinstance(self._peek(s)[1], str) else self._base_name(s, self._peek(s)[0])
            for j, s in enumerate(siblings)
            if j != index
        ]
        return f"{base}_{index + 1}" if base in taken else base

    @staticmethod
    def _base_name(y: Any, kind: str | None) -> str:
        if kind == "skill" and isinstance(y.get("skill"), str):
            return str(y["skill"])
        if kind == "subtree":
            use = y.get("subtree")
            if isinstance(use, dict):
                use = use.get("use")
            if isinstance(use, str):
                return Path(use).stem if use.endswith((".yaml", ".yml")) else use.replace("/", "_")
        return kind or "node"

    def _children_names(self, items: YList, owner: str) -> list[str]:
        names = [self._default_name(y, i, list(items)) for i, y in enumerate(items)]
        seen: dict[str, int] = {}
        for i, (y, name) in enumerate(zip(items, names, strict=True)):
            if name in seen:
                mark = items.item_mark(i)
                if isinstance(y, YMap) and "name" in y:
                    mark = y.value_mark("name")
                self._err(
                    mark,
                    f"duplicate name '{name}' among the children of '{owner}' "
                    f"(first at line {items.item_mark(seen[name]).line})",
                )
            else:
                seen[name] = i
        return names

    def _node(
        self, y: Any, mark: Mark, scope: _Scope, name: str, parent_path: str, depth: int
    ) -> behaviour.Behaviour | None:
        if y is INVALID_VALUE:
            return None
        if depth > MAX_NODE_DEPTH:
            self._err(mark, f"nodes nested deeper than {MAX_NODE_DEPTH} levels")
            return None
        self._node_count += 1
        if self._node_count > MAX_NODES:
            if self._node_count == MAX_NODES + 1:
                self._err(mark, f"tree has more than {MAX_NODES} nodes (after subtree expansion)")
            return None
        if not isinstance(y, YMap):
            self._err(
                mark, f"a node must be a mapping with one kind key ({', '.join(KINDS)}), got {_show(y)}"
            )
            return None
        kinds = [k for k in y if k in KINDS]
        if len(kinds) > 1:
            self._err(y.key_mark(kinds[1]), f"node has two kind keys: '{kinds[0]}' and '{kinds[1]}'")
            return None
        if not kinds:
            unknown = [k for k in y if k != "name"]
            if unknown:
                key = unknown[0]
                self._err(y.key_mark(key), f"unknown node kind '{key}'{did_you_mean(key, KINDS)}")
            else:
                self._err(mark, f"node has no kind key (one of {', '.join(KINDS)})")
            return None
        kind = kinds[0]
        allowed = _NODE_EXTRA_KEYS.get(kind, ("name",))
        for key in y:
            if key != kind and key not in allowed:
                self._err(y.key_mark(key), f"{kind}: unknown key '{key}'{did_you_mean(key, allowed)}")
        explicit = y.get("name")
        if explicit is not None and (not isinstance(explicit, str) or not explicit or "/" in explicit):
            self._err(y.value_mark("name"), f"name: expected a non-empty name without '/', got {explicit!r}")
        path = f"{parent_path}/{name}" if parent_path else name
        if kind in COMPOSITES:
            node = self._composite(kind, y, scope, name, path, depth)
        elif kind in DECORATORS:
            node = self._decorator(kind, y, scope, name, path, depth)
        elif kind == "skill":
            node = self._skill(y, scope, name)
        elif kind == "subtree":
            node = self._subtree(y, scope, name, path, depth)
        else:
            node = self._leaf(kind, y, scope, name)
        if node is not None:
            node.path = path  # type: ignore[attr-defined]
            if kind != "subtree":  # an expanded subtree is its root node, of the root's kind
                node.kind = kind  # type: ignore[attr-defined]
        return node

    def _body(self, kind: str, y: YMap, allowed: tuple[str, ...]) -> YMap | None:
        body = y[kind]
        if not isinstance(body, YMap):
            self._err(y.value_mark(kind), f"{kind}: expected a mapping, got {_show(body)}")
            return None
        for key in body:
            if key not in allowed:
                self._err(body.key_mark(key), f"{kind}: unknown key '{key}'{did_you_mean(key, allowed)}")
        if "name" in body and "name" in y:
            self._err(body.key_mark("name"), f"{kind}: name given twice")
        return body

    def _composite(
        self, kind: str, y: YMap, scope: _Scope, name: str, path: str, depth: int
    ) -> behaviour.Behaviour | None:
        raw = y[kind]
        if isinstance(raw, YList):  # shorthand: `sequence: [child, ...]`
            body: YMap | None = None
            children_y: Any = raw
            children_mark = y.value_mark(kind)
        else:
            allowed = {
                "sequence": ("name", "children", "memory"),
                "selector": ("name", "children", "memory"),
                "fallback": ("name", "children", "memory"),
                "parallel": ("name", "children", "success"),
            }.get(kind, ("name", "children"))
            body = self._body(kind, y, allowed)
            if body is None:
                return None
            if "children" not in body:
                self._missing(
                    body,
                    "children",
                    y.key_mark(kind),
                    f"{kind}: missing 'children' (a non-empty list of nodes)",
                )
                return None
            children_y = body["children"]
            children_mark = body.value_mark("children")
        if not isinstance(children_y, YList) or not children_y:
            self._err(
                children_mark, f"{kind}.children: expected a non-empty list of nodes, got {_show(children_y)}"
            )
            return None
        names = self._children_names(children_y, name)
        children = [
            self._node(c, children_y.item_mark(i), scope, names[i], path, depth + 1)
            for i, c in enumerate(children_y)
        ]
        spec: dict[str, Any] = {}
        memory = not kind.startswith("reactive")
        success_all = True
        if body is not None and "memory" in body:
            memory = body["memory"]
            if not isinstance(memory, bool):
                self._err(
                    body.value_mark("memory"), f"{kind}.memory: expected true or false, got {_show(memory)}"
                )
                memory = True
            spec["memory"] = memory
        if body is not None and "success" in body:
            success = body["success"]
            if success not in ("all", "one"):
                self._err(
                    body.value_mark("success"), f"parallel.success: expected all or one, got {_show(success)}"
                )
            success_all = success != "one"
            spec["success"] = success
        if any(c is None for c in children):
            return None
        kids: list[behaviour.Behaviour] = [c for c in children if c is not None]
        node: behaviour.Behaviour
        if kind == "parallel":
            node = nodes.Parallel(name, success_on_all=success_all, children=kids)
        elif kind in ("sequence", "reactive_sequence"):
            node = nodes.Sequence(name, memory=memory, children=kids)
        else:
            node = nodes.Selector(name, memory=memory, children=kids)
        node.spec = spec  # type: ignore[attr-defined]
        return node

    def _decorator(
        self, kind: str, y: YMap, scope: _Scope, name: str, path: str, depth: int
    ) -> behaviour.Behaviour | None:
        params = _DECORATOR_KEYS.get(kind, ())
        raw = y[kind]
        if isinstance(raw, YMap) and not params and "child" not in raw and self._peek(raw)[0]:
            body = YMap({"child": raw})  # shorthand: `inverter: {skill: x}`
            body.mark, body.key_marks, body.value_marks = raw.mark, {"child": raw.mark}, {"child": raw.mark}
        else:
            body = self._body(kind, y, ("name", "child", *params))
            if body is None:
                return None
        values: dict[str, Any] = {}
        for p in params:
            if p not in body:
                self._missing(body, p, y.key_mark(kind), f"{kind}: missing '{p}'")
                continue
            mark = body.value_mark(p)
            v = self._value(body[p], mark, scope, f"{kind}.{p}")
            if p == "condition" or _bad(v):
                continue
            why = _check_decorator_param(kind, p, v)
            if why:
                self._err(mark, f"{kind}.{p}: {why}")
            else:
                values[p] = v
        if "child" not in body:
            self._missing(body, "child", y.key_mark(kind), f"{kind}: missing 'child' (one node)")
            return None
        if kind == "guard":
            if "condition" not in body:
                return None
            cond = self._node(
                body["condition"],
                body.value_mark("condition"),
                scope,
                self._default_name(body["condition"], 0, [body["condition"], body["child"]]),
                path,
                depth + 1,
            )
            child_name = self._default_name(body["child"], 1, [body["condition"], body["child"]])
        else:
            cond = None
            child_name = self._default_name(body["child"], 0, [body["child"]])
        child = self._node(body["child"], body.value_mark("child"), scope, child_name, path, depth + 1)
        if child is None or len(values) < len(params) - (1 if kind == "guard" else 0):
            return None
        node: behaviour.Behaviour
        if kind == "guard":
            if cond is None:
                return None
            node = nodes.Guard(name, condition=cond, child=child)
        elif kind == "retry":
            node = nodes.Retry(name, child, attempts=values["attempts"])
        elif kind == "repeat":
            times = values["times"]
            node = nodes.Repeat(name, child, times=None if times == "forever" else times)
        elif kind == "timeout":
            node = nodes.Timeout(name, child, seconds=float(values["seconds"]))
        elif kind == "delay":
            node = nodes.Delay(name, child, seconds=float(values["seconds"]))
        else:
            cls = {
                "inverter": nodes.Inverter,
                "force_success": nodes.ForceSuccess,
                "force_failure": nodes.ForceFailure,
                "oneshot": nodes.OneShot,
            }[kind]
            node = cls(name, child)
        node.spec = values  # type: ignore[attr-defined]
        return node

    def _leaf(self, kind: str, y: YMap, scope: _Scope, name: str) -> behaviour.Behaviour | None:
        allowed = {
            "check": ("name", "key", *CHECK_OPS),
            "set": ("name", "key", "value"),
            "wait": ("name", "seconds"),
        }[kind]
        body = self._body(kind, y, allowed)
        if body is None:
            return None
        key = None
        if kind in ("check", "set"):
            if "key" not in body:
                self._missing(body, "key", y.key_mark(kind), f"{kind}: missing 'key'")
            elif not isinstance(body["key"], str) or not BB_KEY_RE.match(body["key"]):
                self._err(
                    body.value_mark("key"),
                    f"{kind}.key: expected a blackboard key like a.b_c, got {_show(body['key'])}",
                )
            else:
                key = scope.map_key(body["key"])
        if kind == "check":
            ops = [k for k in body if k in CHECK_OPS]
            if len(ops) != 1:
                where = body.key_mark(ops[1]) if len(ops) > 1 else y.key_mark(kind)
                self._err(
                    where,
                    f"check: expected exactly one of {', '.join(CHECK_OPS)}"
                    + (f", got {', '.join(ops)}" if ops else ""),
                )
                return None
            op = ops[0]
            mark = body.value_mark(op)
            operand = self._value(body[op], mark, scope, f"check.{op}")
            if _bad(operand):
                return None
            if op == "exists" and not isinstance(operand, bool):
                self._err(mark, f"check.exists: expected true or false, got {_show(operand)}")
            if op == "in" and not isinstance(operand, (list, Ref)):
                self._err(mark, f"check.in: expected a list, got {_show(operand)}")
            if op in ("less", "greater") and not (_number(operand) or isinstance(operand, Ref)):
                self._err(mark, f"check.{op}: expected a number, got {_show(operand)}")
            if key is None:
                return None
            node: behaviour.Behaviour = nodes.Check(name, key=key, op=op, operand=operand)
            node.spec = {"key": key, op: operand}  # type: ignore[attr-defined]
            return node
        if kind == "set":
            if "value" not in body:
                self._missing(body, "value", y.key_mark(kind), "set: missing 'value'")
                return None
            value = self._value(body["value"], body.value_mark("value"), scope, "set.value")
            if key is None or _bad(value):
                return None
            node = nodes.SetValue(name, key=key, value=value)
            node.spec = {"key": key, "value": value}  # type: ignore[attr-defined]
            return node
        if "seconds" not in body:
            self._missing(body, "seconds", y.key_mark(kind), "wait: missing 'seconds'")
            return None
        seconds = self._value(body["seconds"], body.value_mark("seconds"), scope, "wait.seconds")
        if _bad(seconds):
            return None
        if not isinstance(seconds, Ref) and (not _number(seconds) or seconds < 0):
            self._err(
                body.value_mark("seconds"), f"wait.seconds: expected a number >= 0, got {_show(seconds)}"
            )
            return None
        node = nodes.Wait(name, seconds=seconds)
        node.spec = {"seconds": seconds}  # type: ignore[attr-defined]
        return node

    def _skill(self, y: YMap, scope: _Scope, name: str) -> behaviour.Behaviour | None:
        skill_name = y["skill"]
        if not isinstance(skill_name, str):
            self._err(y.value_mark("skill"), f"skill: expected a skill name, got {_show(skill_name)}")
            return None
        cls = self.registry.get(skill_name)
        if cls is None:
            self._err(
                y.value_mark("skill"),
                f"unknown skill '{skill_name}'{did_you_mean(skill_name, self.registry.names())}",
            )
            return None
        m = cls.MANIFEST
        params: dict[str, Any] = {}
        raw = y.get("with")
        ok = True
        if raw is not None and not isinstance(raw, YMap):
            self._err(y.value_mark("with"), f"{skill_name}.with: expected a mapping of parameter to value")
            raw, ok = None, False
        poses = self.config.get("poses")
        for pname, value in (raw or {}).items():
            assert isinstance(raw, YMap)
            if pname not in m.params:
                known = ", ".join(m.params) or "none"
                self._err(
                    raw.key_mark(pname),
                    f"{skill_name}: unknown parameter '{pname}'"
                    f"{did_you_mean(pname, m.params)} (parameters: {known})",
                )
                ok = False
                continue
            mark = raw.value_mark(pname)
            v = self._value(value, mark, scope, f"{skill_name}.{pname}")
            if _bad(v):
                ok = False
            elif not has_refs(v):
                why = check_value(m.params[pname], v, poses if isinstance(poses, dict) else None)
                if why:
                    self._err(mark, f"{skill_name}.{pname}: {why}")
                    ok = False
            params[pname] = v
        for pname, p in m.params.items():
            if p.required and pname not in params:
                self._err(y.value_mark("skill"), f"{skill_name}: missing required parameter '{pname}'")
                ok = False
        outputs: dict[str, str] = {}
        raw_out = y.get("out")
        if raw_out is not None and not isinstance(raw_out, YMap):
            self._err(
                y.value_mark("out"), f"{skill_name}.out: expected a mapping of output to blackboard key"
            )
            ok = False
        elif raw_out is not None:
            by_key = {port.key: pname for pname, port in m.outputs.items()}
            for out_name, new_key in raw_out.items():
                port_name = out_name if out_name in m.outputs else by_key.get(out_name)
                if port_name is None:
                    names = [*m.outputs, *by_key]
                    self._err(
                        raw_out.key_mark(out_name),
                        f"{skill_name}: no output '{out_name}'"
                        f"{did_you_mean(out_name, names)} (outputs: {', '.join(names) or 'none'})",
                    )
                    ok = False
                elif not isinstance(new_key, str) or not BB_KEY_RE.match(new_key):
                    self._err(
                        raw_out.value_mark(out_name),
                        f"{skill_name}.out.{out_name}: expected a blackboard key, got {_show(new_key)}",
                    )
                    ok = False
                else:
                    outputs[port_name] = new_key
        if not ok:
            return None
        final_out = {p: scope.map_key(outputs.get(p, port.key)) for p, port in m.outputs.items()}
        final_in = {p: scope.map_key(port.key) for p, port in m.inputs.items()}
        node = cls(name, params=params, inputs=final_in, outputs=final_out)
        spec: dict[str, Any] = {"skill": skill_name, **params}
        if outputs:
            spec["out"] = {p: final_out[p] for p in outputs}
        node.spec = spec
        return node

    def _subtree(
        self, y: YMap, scope: _Scope, name: str, path: str, depth: int
    ) -> behaviour.Behaviour | None:
        raw = y["subtree"]
        with_: Any = y.get("with")
        remap: Any = y.get("remap")
        use_mark = y.value_mark("subtree")
        if isinstance(raw, YMap):
            body = self._body("subtree", y, ("use", "with", "remap", "name"))
            if body is None:
                return None
            for key in ("with", "remap"):
                if key in body and key in y:
                    self._err(body.key_mark(key), f"subtree: '{key}' given twice")
            use = body.get("use")
            use_mark = body.value_mark("use")
            with_ = body.get("with", with_)
            remap = body.get("remap", remap)
            if "use" not in body:
                self._err(y.key_mark("subtree"), "subtree: missing 'use' (a local subtree name or a file)")
                return None
            wmark = body.value_mark("with") if "with" in body else y.value_mark("with")
            rmark = body.value_mark("remap") if "remap" in body else y.value_mark("remap")
        else:
            use = raw
            wmark, rmark = y.value_mark("with"), y.value_mark("remap")
        if not isinstance(use, str) or not use:
            self._err(use_mark, f"subtree: expected a subtree name or file, got {_show(use)}")
            return None
        target = self._resolve_subtree(use, use_mark, scope)
        if target is None:
            return None
        owner, file, ident = target
        if ident in scope.stack:
            chain = " -> ".join(Path(s).name if os.sep in s else s for s in (*scope.stack, ident))
            self._err(use_mark, f"subtree include cycle: {chain}")
            return None
        if with_ is not None and not isinstance(with_, YMap):
            self._err(wmark, "subtree.with: expected a mapping of parameter to value")
            with_ = None
        if remap is not None and not isinstance(remap, YMap):
            self._err(rmark, "subtree.remap: expected a mapping of inner key to outer key")
            remap = None
        remap_table: dict[str, str] = {}
        for inner, outer in (remap or {}).items():
            if not BB_KEY_RE.match(inner):
                self._err(remap.key_mark(inner), f"subtree.remap: bad key '{inner}'")
            elif not isinstance(outer, str) or not BB_KEY_RE.match(outer):
                self._err(
                    remap.value_mark(inner),
                    f"subtree.remap.{inner}: expected a blackboard key, got {_show(outer)}",
                )
            else:
                remap_table[inner] = outer
        # remap targets are keys of the caller: resolve them through the caller's scope once
        child_scope = _Scope(
            file,
            {},
            {inner: scope.map_key(outer) for inner, outer in remap_table.items()},
            scope,
            (*scope.stack, ident),
        )
        declared = self._declared_params(owner, child_scope)
        for pname, value in (with_ or {}).items():
            if pname not in declared:
                self._err(
                    with_.key_mark(pname),
                    f"subtree '{use}': unknown parameter '{pname}'"
                    f"{did_you_mean(pname, declared)} (parameters: {', '.join(declared) or 'none'})",
                )
                continue
            declared[pname] = self._value(value, with_.value_mark(pname), scope, f"{use}.{pname}")
        child_scope.params = declared
        if file is not scope.file and file.doc is owner:
            self._extra_bb += self._initial_blackboard(owner, child_scope)
        if "root" not in owner:
            if file.doc is owner:
                self._err(file.doc.mark, "missing 'root' (exactly one node)")
            return None
        # The subtree's root takes the instance's name and place: paths read
        # `singulate/grasp/mpc_grasp`, not `singulate/grasp/sequence/mpc_grasp`.
        root_y = owner["root"]
        parent_path = path.rpartition("/")[0]
        inner = self._node(root_y, owner.value_mark("root"), child_scope, name, parent_path, depth)
        if inner is None:
            return None
        info: dict[str, Any] = {"use": use}
        if declared:
            info["with"] = dict(declared)
        if remap_table:
            info["remap"] = dict(remap_table)
        inner.spec = {"subtree": info, **getattr(inner, "spec", {})}  # type: ignore[attr-defined]
        return inner

    def _resolve_subtree(self, use: str, mark: Mark, scope: _Scope) -> tuple[YMap, _File, str] | None:
        file = scope.file
        if use in file.subtrees:
            return file.subtrees[use], file, f"{self._file_id(file)}#{use}"
        base = file.path.parent if file.path is not None else self._base_dir_for_text
        pathlike = use.endswith((".yaml", ".yml")) or "/" in use
        candidates: list[Path] = []
        if pathlike:
            candidates.append(base / use)
            candidates += [folder / use for folder in self.search_path]
        else:
            candidates += [folder / f"{use}{ext}" for folder in self.search_path for ext in (".yaml", ".yml")]
        found = next((c for c in candidates if c.is_file()), None)
        if found is None:
            local = ", ".join(file.subtrees) or "none"
            self._err(
                mark,
                f"subtree '{use}' not found (local subtrees: {local}; looked for files in "
                f"{', '.join(sorted({display_path(c.parent) for c in candidates}))})"
                f"{did_you_mean(use, list(file.subtrees))}",
            )
            return None
        real = found.resolve()
        if not any(real.is_relative_to(root) for root in self._roots):
            self._err(
                mark,
                f"subtree file '{use}' is outside the trees search path "
                f"({', '.join(display_path(r) for r in self._roots)})",
            )
            return None
        target = self._read_file(real)
        if target is None:
            return None
        return target.doc, target, str(real)

    # -- values -----------------------------------------------------------------------------
    def _value(self, v: Any, mark: Mark, scope: _Scope, where: str, *, allow_params: bool = True) -> Any:
        """Resolve ``$params``, ``$config`` and ``{key}`` in a value (recursively)."""
        if isinstance(v, str):
            if v.startswith("$params.") or v == "$params":
                pname = v[len("$params.") :]
                if not allow_params:
                    self._err(mark, f"{where}: a parameter default cannot refer to $params")
                    return INVALID_VALUE
                if pname not in scope.params:
                    self._err(
                        mark,
                        f"{where}: unresolved '{v}'{did_you_mean(pname, scope.params)} "
                        f"(declared params: {', '.join(scope.params) or 'none'})",
                    )
                    return INVALID_VALUE
                return scope.params[pname]
            if v.startswith("$config.") or v == "$config":
                return self._config_value(v, mark, where)
            m = REF_RE.match(v)
            if m:
                return self._ref(m.group(1), mark, scope, where)
            return v
        if isinstance(v, YMap):
            if len(v) == 1 and next(iter(v.values())) is None and BB_KEY_RE.match(next(iter(v))):
                return self._ref(next(iter(v)), mark, scope, where)  # unquoted {a.b} in YAML flow style
            return {
                k: self._value(x, v.value_mark(k), scope, f"{where}.{k}", allow_params=allow_params)
                for k, x in v.items()
            }
        if isinstance(v, YList):
            return [
                self._value(x, v.item_mark(i), scope, f"{where}[{i}]", allow_params=allow_params)
                for i, x in enumerate(v)
            ]
        return v

    def _ref(self, key: str, mark: Mark, scope: _Scope, where: str) -> Any:
        if not BB_KEY_RE.match(key):
            self._err(mark, f"{where}: bad blackboard key '{key}' in {{...}}")
            return INVALID_VALUE
        return Ref(scope.map_key(key))

    def _config_value(self, v: str, mark: Mark, where: str) -> Any:
        parts = v.split(".")[1:]
        cur: Any = self.config
        for i, part in enumerate(parts):
            if not isinstance(cur, dict) or part not in cur:
                have = ", ".join(sorted(cur)) if isinstance(cur, dict) else "not a mapping"
                under = ".".join(parts[:i]) or "the config root"
                hint = did_you_mean(part, cur) if isinstance(cur, dict) else ""
                self._err(mark, f"{where}: unresolved '{v}': no key '{part}' under {under}{hint} ({have})")
                return INVALID_VALUE
            cur = cur[part]
        return cur


def _bad(v: Any) -> bool:
    """True when ``v`` holds a value that already produced an error (checks skip it)."""
    if v is INVALID_VALUE:
        return True
    if isinstance(v, list):
        return any(_bad(x) for x in v)
    if isinstance(v, dict):
        return any(_bad(x) for x in v.values())
    return False


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _show(v: Any) -> str:
    if isinstance(v, dict):
        return "a mapping"
    if isinstance(v, list):
        return "a list"
    if v is None:
        return "nothing"
    return f"'{v}'" if isinstance(v, str) else repr(v)


def _check_decorator_param(kind: str, p: str, v: Any) -> str | None:
    if isinstance(v, Ref):
        return "blackboard references are not allowed here"
    if kind == "retry":
        ok = isinstance(v, int) and not isinstance(v, bool) and v >= 1
        return None if ok else f"expected an integer >= 1, got {_show(v)}"
    if kind == "repeat":
        ok = v == "forever" or (isinstance(v, int) and not isinstance(v, bool) and v >= 1)
        return None if ok else f"expected an integer >= 1 or forever, got {_show(v)}"
    if kind == "timeout":
        return None if _number(v) and v > 0 else f"expected a number > 0, got {_show(v)}"
    if kind == "delay":
        return None if _number(v) and v >= 0 else f"expected a number >= 0, got {_show(v)}"
    return None
