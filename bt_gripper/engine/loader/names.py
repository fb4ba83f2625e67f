"""Default node names: derived from the kind, the skill or subtree name and the position.

Deterministic (never a random id), so that records and tests see the same names on every run.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..registry import KINDS
from ..yamlsrc import Mark, YList, YMap

#: node names are printable text of at most this many characters
MAX_NAME_CHARS = 200
#: characters that make a name read differently from what it holds
_BIDI = {chr(c) for c in (*range(0x202A, 0x202F), *range(0x2066, 0x206A), 0x200E, 0x200F, 0x061C)}


def name_problem(name: Any) -> str | None:
    """Why ``name`` cannot name a node (None when it can)."""
    if not isinstance(name, str) or not name:
        return f"expected a non-empty name without '/', got {name!r}"
    if "/" in name:
        return f"expected a non-empty name without '/', got {name!r}"
    if len(name) > MAX_NAME_CHARS:
        return f"a name has at most {MAX_NAME_CHARS} characters, got {len(name)}"
    bad = next((c for c in name if not c.isprintable() or c in _BIDI), None)
    if bad is not None:
        return f"a name is printable text, got the character U+{ord(bad):04X} in {name!a}"
    return None


def peek(y: Any) -> tuple[str | None, Any]:
    """(kind, explicit name) of a node mapping, without checking it: the name beside the kind
    key, or else the one inside the kind's mapping (every node may carry ``name:``)."""
    if not isinstance(y, dict):
        return None, None
    kinds = [k for k in y if k in KINDS]
    kind = kinds[0] if len(kinds) == 1 else None
    name = y.get("name")
    if name is None and kind is not None and isinstance(y.get(kind), dict):
        name = y[kind].get("name")
    return kind, name


def base_name(y: Any, kind: str | None) -> str:
    """The name a node gets when it has none and no sibling takes the same."""
    if kind == "skill" and isinstance(y.get("skill"), str):
        return str(y["skill"])
    if kind == "subtree":
        use = y.get("subtree")
        if isinstance(use, dict):
            use = use.get("use")
        if isinstance(use, str):
            return Path(use).stem if use.endswith((".yaml", ".yml")) else use.replace("/", "_")
    return kind or "node"


def _label(y: Any) -> str:
    """What a sibling's default name is compared with: its explicit name, else its base name."""
    kind, name = peek(y)
    return name if isinstance(name, str) else base_name(y, kind)


def _default(y: Any, index: int, taken: Callable[[str], bool]) -> str:
    kind, name = peek(y)
    if isinstance(name, str) and name:
        return name
    base = base_name(y, kind)
    return f"{base}_{index + 1}" if taken(base) else base


def default_name(y: Any, index: int, siblings: list[Any]) -> str:
    """The node's name: its explicit one, else its base name, suffixed ``_N`` on a clash."""
    others = [_label(s) for j, s in enumerate(siblings) if j != index]
    return _default(y, index, lambda base: base in others)


def children_names(items: YList, owner: str, err: Callable[[Mark, str], None]) -> list[str]:
    """The names of a composite's children; a duplicate among them is reported. (The labels
    are counted once, not per sibling: thousands of siblings stay fast.)"""
    labels = [_label(y) for y in items]
    counts = Counter(labels)
    names = [
        _default(y, i, lambda base, i=i: counts[base] - (labels[i] == base) > 0) for i, y in enumerate(items)
    ]
    seen: dict[str, int] = {}
    for i, (y, name) in enumerate(zip(items, names, strict=True)):
        if name in seen:
            mark = items.item_mark(i)
            kind = peek(y)[0]
            body = y.get(kind) if isinstance(y, YMap) and kind is not None else None
            if isinstance(y, YMap) and "name" in y:
                mark = y.value_mark("name")
            elif isinstance(body, YMap) and "name" in body:  # the name inside the kind's mapping
                mark = body.value_mark("name")
            err(
                mark,
                f"duplicate name '{name}' among the children of '{owner}' "
                f"(first at line {items.item_mark(seen[name]).line})",
            )
        else:
            seen[name] = i
    return names
