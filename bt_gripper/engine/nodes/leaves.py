"""Engine leaves: ``check``, ``set`` and ``wait``."""

from __future__ import annotations

import operator
from collections.abc import Callable
from typing import Any

from ..context import EPS_S
from .base import RUNNING, SUCCESS, Leaf, Status, resolve_refs

_COMPARE: dict[str, Callable[[Any, Any], bool]] = {
    "equals": operator.eq,
    "not_equals": operator.ne,
    "in": lambda a, b: a in b,
    "less": operator.lt,
    "greater": operator.gt,
}
CHECK_OPS = (*_COMPARE, "exists")


class Check(Leaf):
    """SUCCESS when the blackboard value satisfies the test, else FAILURE.

    A missing key fails, except for ``exists: false``.
    """

    def __init__(self, name: str, *, key: str, op: str, operand: Any) -> None:
        super().__init__(name)
        self.key, self.op, self.operand = key, op, operand

    def update(self) -> Status:
        assert self.ctx is not None
        bb = self.ctx.blackboard
        present = bb.exists(self.key)
        if self.op == "exists":
            if present == bool(self.operand):
                self.feedback_message = f"'{self.key}' {'is' if present else 'is not'} set"
                return SUCCESS
            return self.fail(f"'{self.key}' {'is set' if present else 'is not set'}")
        if not present:
            return self.fail(f"'{self.key}' is not set")
        value = bb.get(self.key)
        operand = resolve_refs(self.operand, self.ctx)
        try:
            ok = bool(_COMPARE[self.op](value, operand))
        except TypeError:
            return self.fail(f"cannot compare '{self.key}' = {value!r} {self.op} {operand!r}")
        if ok:
            self.feedback_message = f"'{self.key}' = {value!r} {self.op} {operand!r}"
            return SUCCESS
        return self.fail(f"'{self.key}' = {value!r}, not {self.op} {operand!r}")


class SetValue(Leaf):
    """Writes ``value`` (refs read at start) to the blackboard key; SUCCESS."""

    def __init__(self, name: str, *, key: str, value: Any) -> None:
        super().__init__(name)
        self.key, self.value = key, value

    def update(self) -> Status:
        assert self.ctx is not None
        value = resolve_refs(self.value, self.ctx)
        self.ctx.blackboard.set(self.key, value)
        self.feedback_message = f"{self.key} = {value!r}"
        return SUCCESS


class Wait(Leaf):
    """RUNNING for ``seconds`` of tree time from its start, then SUCCESS."""

    def __init__(self, name: str, *, seconds: Any) -> None:
        super().__init__(name)
        self.seconds = seconds
        self.until_s = 0.0

    def initialise(self) -> None:
        assert self.ctx is not None
        seconds = resolve_refs(self.seconds, self.ctx)
        if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or seconds < 0:
            raise ValueError(f"wait.seconds: expected a number >= 0, got {seconds!r}")
        self.until_s = self.now() + float(seconds)

    def update(self) -> Status:
        remaining_s = self.until_s - self.now()
        if remaining_s <= EPS_S:
            self.feedback_message = "done"
            return SUCCESS
        self.feedback_message = f"{remaining_s:.2f} s left"
        return RUNNING
