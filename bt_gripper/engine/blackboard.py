"""The run's blackboard: dot-path keys in py_trees' global blackboard storage.

py_trees keeps blackboard storage in one process-wide dict and reads dotted names as nested
attributes; our keys are dot paths (``grasp.width_mm``) that name one entry each. This facade
stores every key as its own entry (``/grasp.width_mm``), reports each write to the run's
listeners (the recorder), and :meth:`Blackboard.reset` starts a run or a test clean.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

from py_trees.blackboard import Blackboard as _PyTreesBlackboard

KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_MISSING = object()


class Blackboard:
    """Read and write the run's blackboard; every write is reported to the listeners."""

    def __init__(self) -> None:
        self._storage = _PyTreesBlackboard.storage
        self.listeners: list[Callable[[str, Any], None]] = []

    @staticmethod
    def reset() -> None:
        """Forget every key of every tree in this process (py_trees' storage is global)."""
        _PyTreesBlackboard.clear()

    def get(self, key: str, default: Any = None) -> Any:
        return self._storage.get("/" + key, default)

    def exists(self, key: str) -> bool:
        return ("/" + key) in self._storage

    def set(self, key: str, value: Any) -> None:
        self._storage["/" + key] = value
        for listener in self.listeners:
            listener(key, value)

    def __getitem__(self, key: str) -> Any:
        value = self._storage.get("/" + key, _MISSING)
        if value is _MISSING:
            raise KeyError(key)
        return value

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and self.exists(key)

    def snapshot(self) -> dict[str, Any]:
        """A copy of every entry, keyed without the leading slash."""
        return {k.lstrip("/"): v for k, v in sorted(self._storage.items())}
