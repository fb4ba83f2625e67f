"""A loaded tree: its py_trees root, initial blackboard, files, and the plain-data view of it."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import yaml
from py_trees import behaviour

from ...errors import Diagnostic
from ...fields import did_you_mean
from ..nodes.base import Ref


@dataclass
class LoadedTree:
    """A loaded, validated tree: its py_trees root and what a run needs besides.

    ``warnings`` are dataflow findings that do not stop a run (a key written only in some
    branches); ``dataflow_errors`` are reads of keys that no earlier node writes (errors for
    ``validate`` and ``run``; a library caller that fills the blackboard itself may ignore them).
    """

    name: str
    description: str
    file: str
    rate_hz: float
    root: behaviour.Behaviour
    blackboard: list[tuple[str, Any]] = field(default_factory=list)
    files: list[str] = field(default_factory=list)
    warnings: list[Diagnostic] = field(default_factory=list)
    dataflow_errors: list[Diagnostic] = field(default_factory=list)

    def iter_nodes(self) -> Iterator[behaviour.Behaviour]:
        """Every node, parents before children, in file order."""
        stack = [self.root]
        while stack:
            node = stack.pop()
            yield node
            stack.extend(reversed(node.children))

    def find(self, name_or_path: str) -> behaviour.Behaviour:
        """The node with this path (``a/b/c``), path suffix (``b/c``) or unique name."""
        from ..context import node_path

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
        from ..context import node_path

        return [node_path(n) for n in self.iter_nodes()]

    def resolved(self) -> dict[str, Any]:
        """The tree as plain data after every reference was resolved (for records and ``show``)."""
        return {
            "name": self.name,
            "description": self.description,
            "rate_hz": self.rate_hz,
            "blackboard": {k: plain_value(v) for k, v in self.blackboard},
            "root": describe_node(self.root),
        }

    def resolved_text(self) -> str:
        return yaml.safe_dump(self.resolved(), sort_keys=False, allow_unicode=True, width=100)


def plain_value(v: Any) -> Any:
    """A value with references shown as their ``{key}`` text."""
    if isinstance(v, Ref):
        return str(v)
    if isinstance(v, list):
        return [plain_value(x) for x in v]
    if isinstance(v, dict):
        return {str(k): plain_value(x) for k, x in v.items()}
    return v


def describe_node(node: behaviour.Behaviour) -> dict[str, Any]:
    """``{kind: {name, params..., children|child}}`` of a built node, recursively."""
    kind = getattr(node, "kind", "") or type(node).__name__
    body: dict[str, Any] = {"name": node.name}
    body.update({k: plain_value(v) for k, v in getattr(node, "spec", {}).items()})
    kids = list(node.children)
    shape = getattr(getattr(node, "MANIFEST", None), "children", "none")
    if shape == "guard":
        body["condition"] = describe_node(kids[0])
        body["child"] = describe_node(kids[1])
    elif shape == "one":
        body["child"] = describe_node(kids[0])
    elif kids:
        body["children"] = [describe_node(c) for c in kids]
    return {kind: body}
