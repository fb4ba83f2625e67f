"""Values in a tree file: ``$params.NAME``, ``$config.A.B`` and ``{bb.key}`` references.

``$params`` and ``$config`` are resolved at load; ``{key}`` becomes a :class:`Ref`, read when
the node starts. A scope carries the parameters and the blackboard remaps of one (sub)tree
instance, so that keys written inside a subtree are mapped to the caller's keys at load.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ...fields import did_you_mean
from ..nodes.base import Ref
from ..spec import BB_KEY_RE
from ..yamlsrc import INVALID_VALUE, Mark, YList, YMap

if TYPE_CHECKING:
    from .files import TreeFile

REF_RE = re.compile(r"^\{\s*([^{}\s]+)\s*\}$")
PARAM_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass
class Scope:
    """One tree or subtree instance: its file, parameters and remaps, and the include chain."""

    file: TreeFile
    params: dict[str, Any]
    remap: dict[str, str]
    parent: Scope | None
    stack: tuple[str, ...]

    def map_key(self, key: str) -> str:
        """The blackboard key that ``key`` names inside this scope (remaps are already final)."""
        for inner, outer in self.remap.items():
            if key == inner:
                return outer
            if key.startswith(inner + "."):
                return outer + key[len(inner) :]
        return self.parent.map_key(key) if self.parent is not None else key


class ValueResolver:
    """Resolves values against the configuration; reports errors through ``err``."""

    def __init__(self, config: dict[str, Any], err: Callable[[Mark, str], None]) -> None:
        self.config = config
        self.err = err

    def value(self, v: Any, mark: Mark, scope: Scope, where: str, *, allow_params: bool = True) -> Any:
        """Resolve ``$params``, ``$config`` and ``{key}`` in a value (recursively)."""
        if isinstance(v, str):
            if v.startswith("$params.") or v == "$params":
                pname = v[len("$params.") :]
                if not allow_params:
                    self.err(mark, f"{where}: a parameter default cannot refer to $params")
                    return INVALID_VALUE
                if pname not in scope.params:
                    self.err(
                        mark,
                        f"{where}: unresolved '{v}'{did_you_mean(pname, scope.params)} "
                        f"(declared params: {', '.join(scope.params) or 'none'})",
                    )
                    return INVALID_VALUE
                return scope.params[pname]
            if v.startswith("$config.") or v == "$config":
                return self.config_value(v, mark, where)
            m = REF_RE.match(v)
            if m:
                return self.ref(m.group(1), mark, scope, where)
            return v
        if isinstance(v, YMap):
            if len(v) == 1 and next(iter(v.values())) is None and BB_KEY_RE.match(next(iter(v))):
                return self.ref(next(iter(v)), mark, scope, where)  # unquoted {a.b} in YAML flow style
            return {
                k: self.value(x, v.value_mark(k), scope, f"{where}.{k}", allow_params=allow_params)
                for k, x in v.items()
            }
        if isinstance(v, YList):
            return [
                self.value(x, v.item_mark(i), scope, f"{where}[{i}]", allow_params=allow_params)
                for i, x in enumerate(v)
            ]
        return v

    def ref(self, key: str, mark: Mark, scope: Scope, where: str) -> Any:
        if not BB_KEY_RE.match(key):
            self.err(mark, f"{where}: bad blackboard key '{key}' in {{...}}")
            return INVALID_VALUE
        return Ref(scope.map_key(key))

    def config_value(self, v: str, mark: Mark, where: str) -> Any:
        parts = v.split(".")[1:]
        cur: Any = self.config
        for i, part in enumerate(parts):
            if not isinstance(cur, dict) or part not in cur:
                have = ", ".join(sorted(cur)) if isinstance(cur, dict) else "not a mapping"
                under = ".".join(parts[:i]) or "the config root"
                hint = did_you_mean(part, cur) if isinstance(cur, dict) else ""
                self.err(mark, f"{where}: unresolved '{v}': no key '{part}' under {under}{hint} ({have})")
                return INVALID_VALUE
            cur = cur[part]
        return cur


def is_bad(v: Any) -> bool:
    """True when ``v`` holds a value that already produced an error (checks skip it)."""
    if v is INVALID_VALUE:
        return True
    if isinstance(v, list):
        return any(is_bad(x) for x in v)
    if isinstance(v, dict):
        return any(is_bad(x) for x in v.values())
    return False


