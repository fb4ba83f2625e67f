"""Subtree nodes: ``subtree: NAME`` or ``subtree: {use, with, remap}``, expanded in place.

The subtree's root takes the instance's name and place, its ``params`` are set by ``with:``
(resolved in the caller's scope), and ``remap:`` renames blackboard keys (or every key under a
prefix) for this instance; remaps of nested subtrees compose. An include cycle is an error.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Protocol

from ...fields import did_you_mean
from ..spec import BB_KEY_RE
from ..spec import describe_value as show
from ..yamlsrc import Mark, YMap
from .dataflow import Built
from .files import FileReader
from .values import Scope, ValueResolver

SUBTREE_BODY_KEYS = ("use", "with", "remap", "name")


class Walker(Protocol):
    """What expanding a subtree needs of the loader (:class:`.walker.TreeLoader`)."""

    files: FileReader
    values: ValueResolver
    search_path: list[Path]
    roots: list[Path]
    base_dir_for_text: Path
    extra_blackboard: list[tuple[str, Any]]

    def err(self, mark: Mark, message: str) -> None: ...

    def declared_params(self, owner: YMap, scope: Scope) -> dict[str, Any]: ...

    def initial_blackboard(self, doc: YMap, scope: Scope) -> list[tuple[str, Any]]: ...

    def node(
        self, y: Any, mark: Mark, scope: Scope, name: str, parent_path: str, depth: int
    ) -> Built | None: ...


def subtree_call(y: dict[str, Any]) -> tuple[Any, Any, Any]:
    """(use, with, remap) of a ``subtree:`` node: inside its mapping, or ``with``/``remap`` beside."""
    raw = y["subtree"]
    if isinstance(raw, dict):
        return raw.get("use"), raw.get("with", y.get("with")), raw.get("remap", y.get("remap"))
    return raw, y.get("with"), y.get("remap")


def expand_subtree(loader: Walker, y: YMap, scope: Scope, name: str, path: str, depth: int) -> Built | None:
    """Build the subtree a ``subtree:`` node names, as its root node renamed to ``name``."""
    err = loader.err
    raw = y["subtree"]
    use, with_, remap = subtree_call(y)
    use_mark = y.value_mark("subtree")
    if isinstance(raw, YMap):
        for key in raw:
            if key not in SUBTREE_BODY_KEYS:
                err(raw.key_mark(key), f"subtree: unknown key '{key}'{did_you_mean(key, SUBTREE_BODY_KEYS)}")
        if "name" in raw and "name" in y:
            beside = y.key_mark("name")
            err(
                raw.key_mark("name"),
                f"subtree: name given twice, here inside the mapping and beside 'subtree' at line "
                f"{beside.line}, column {beside.col} (give it once)",
            )
        for key in ("with", "remap"):
            if key in raw and key in y:
                err(raw.key_mark(key), f"subtree: '{key}' given twice")
        use_mark = raw.value_mark("use")
        if "use" not in raw:
            err(y.key_mark("subtree"), "subtree: missing 'use' (a local subtree name or a file)")
            return None
        wmark = raw.value_mark("with") if "with" in raw else y.value_mark("with")
        rmark = raw.value_mark("remap") if "remap" in raw else y.value_mark("remap")
    elif isinstance(raw, str):
        wmark, rmark = y.value_mark("with"), y.value_mark("remap")
    else:
        err(use_mark, f"subtree: expected a subtree name or file, got {show(raw)}")
        return None
    if not isinstance(use, str) or not use:
        err(use_mark, f"subtree: expected a subtree name or file, got {show(use)}")
        return None
    target = loader.files.subtree_target(
        use, use_mark, scope.file, loader.base_dir_for_text, loader.search_path, loader.roots
    )
    if target is None:
        return None
    owner, file, ident = target
    if ident in scope.stack:
        chain = " -> ".join(Path(s).name if os.sep in s else s for s in (*scope.stack, ident))
        err(use_mark, f"subtree include cycle: {chain}")
        return None
    if with_ is not None and not isinstance(with_, YMap):
        err(wmark, "subtree.with: expected a mapping of parameter to value")
        with_ = None
    if remap is not None and not isinstance(remap, YMap):
        err(rmark, "subtree.remap: expected a mapping of inner key to outer key")
        remap = None
    remap_table: dict[str, str] = {}
    for inner, outer in (remap or {}).items():
        if not BB_KEY_RE.match(inner):
            err(remap.key_mark(inner), f"subtree.remap: bad key '{inner}'")
        elif not isinstance(outer, str) or not BB_KEY_RE.match(outer):
            err(
                remap.value_mark(inner),
                f"subtree.remap.{inner}: expected a blackboard key, got {show(outer)}",
            )
        else:
            remap_table[inner] = outer
    # remap targets are keys of the caller: resolve them through the caller's scope once
    child_scope = Scope(
        file,
        {},
        {inner: scope.map_key(outer) for inner, outer in remap_table.items()},
        scope,
        (*scope.stack, ident),
    )
    declared = loader.declared_params(owner, child_scope)
    for pname, value in (with_ or {}).items():
        if pname not in declared:
            err(
                with_.key_mark(pname),
                f"subtree '{use}': unknown parameter '{pname}'"
                f"{did_you_mean(pname, declared)} (parameters: {', '.join(declared) or 'none'})",
            )
            continue
        declared[pname] = loader.values.value(value, with_.value_mark(pname), scope, f"{use}.{pname}")
    child_scope.params = declared
    if file is not scope.file and file.doc is owner:
        loader.extra_blackboard += loader.initial_blackboard(owner, child_scope)
    if "root" not in owner:
        if file.doc is owner:
            err(file.doc.mark, "missing 'root' (exactly one node)")
        return None
    # The subtree's root takes the instance's name and place: paths read
    # `singulate/grasp/mpc_grasp`, not `singulate/grasp/sequence/mpc_grasp`.
    parent_path = path.rpartition("/")[0]
    built = loader.node(owner["root"], owner.value_mark("root"), child_scope, name, parent_path, depth)
    if built is None:
        return None
    info: dict[str, Any] = {"use": use}
    if declared:
        info["with"] = dict(declared)
    if remap_table:
        info["remap"] = dict(remap_table)
    built.node.spec = {"subtree": info, **getattr(built.node, "spec", {})}  # type: ignore[attr-defined]
    return built
