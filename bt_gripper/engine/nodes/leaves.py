"""Engine leaves: ``check``, ``set`` and ``wait``.

Own classes because py_trees' blackboard behaviours (``CheckBlackboardVariableValue``,
``SetBlackboardVariable``) split dotted keys into attribute access and know no ``{key}``
references, and its ``Timer`` runs on wall time.
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from typing import Any

from py_trees import behaviour

from ..context import EPS_S
from ..spec import REQUIRED, Field, Manifest
from .base import RUNNING, SUCCESS, Leaf, Status, TimeLeftFeedback, has_refs, ref_keys, resolve_refs

_COMPARE: dict[str, Callable[[Any, Any], bool]] = {
    "equals": operator.eq,
    "not_equals": operator.ne,
    "in": lambda a, b: a in b,
    "less": operator.lt,
    "greater": operator.gt,
}
_UNSET = object()
_KEY = Field("key", "blackboard key", default=REQUIRED, refs=False)
Kids = list[behaviour.Behaviour]


class Check(Leaf):
    """SUCCESS when the blackboard value satisfies the test, else FAILURE (a READ client).

    Own class because py_trees' CheckBlackboardVariableValue splits a dotted key into attribute
    access and reads no ``{key}`` operand. A missing key fails, except for ``exists: false``.
    """

    #: the tests, of which a check gives exactly one
    OPS = (*_COMPARE, "exists")
    MANIFEST = Manifest(
        "check",
        "SUCCESS when the blackboard value satisfies the test (a missing key fails, but exists: false)",
        params={
            "key": _KEY,
            "equals": Field("any", "SUCCESS when the value equals this", default=REQUIRED),
            "not_equals": Field("any", "SUCCESS when the value differs from this", default=REQUIRED),
            "in": Field("list", "SUCCESS when the value is one of these", default=REQUIRED),
            "less": Field("number", "SUCCESS when the value is less than this", default=REQUIRED),
            "greater": Field("number", "SUCCESS when the value is greater than this", default=REQUIRED),
            "exists": Field(
                "boolean",
                "SUCCESS when the key is set (true) or not set (false)",
                default=REQUIRED,
                refs=False,
            ),
        },
        category="condition",
        one_of=OPS,
    )

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        op = next(o for o in cls.OPS if o in values)
        return cls(name, key=values["key"], op=op, operand=values[op])

    def __init__(self, name: str, *, key: str, op: str, operand: Any) -> None:
        super().__init__(name)
        self.key, self.op, self.operand = key, op, operand
        self._compare = _COMPARE.get(op)
        self._has_refs = has_refs(operand)
        self._seen: tuple[Any, Any, bool] | None = None  # (value, operand, ok) of the last message
        self._message = ""

    def blackboard_keys(self) -> tuple[set[str], set[str]]:
        return {self.key} | ref_keys(self.operand), set()

    def poll(self) -> Status:
        value = self.bb.get(self.key, _UNSET)
        present = value is not _UNSET
        if self._compare is None:  # exists
            if present == bool(self.operand):
                self.feedback_message = f"'{self.key}' {'is' if present else 'is not'} set"
                return SUCCESS
            return self.fail(f"'{self.key}' {'is set' if present else 'is not set'}")
        if not present:
            return self.fail(f"'{self.key}' is not set")
        operand = resolve_refs(self.operand, self.bb) if self._has_refs else self.operand
        try:
            ok = bool(self._compare(value, operand))
        except TypeError:
            return self.fail(f"cannot compare '{self.key}' = {value!r} {self.op} {operand!r}")
        seen = self._seen
        if seen is None or seen[0] is not value or seen[1] is not operand or seen[2] is not ok:
            # the same objects give the same words: a check re-ticked every tick formats once
            self._seen = (value, operand, ok)
            self._message = (
                f"'{self.key}' = {value!r} {self.op} {operand!r}"
                if ok
                else f"'{self.key}' = {value!r}, not {self.op} {operand!r}"
            )
        if ok:
            self.feedback_message = self._message
            return SUCCESS
        return self.fail(self._message)


class SetValue(Leaf):
    """Writes ``value`` (refs read at start) to the blackboard key; SUCCESS (a WRITE client).

    Own class because py_trees' SetBlackboardVariable splits a dotted key and reads no refs.
    """

    MANIFEST = Manifest(
        "set",
        "writes the blackboard; SUCCESS",
        params={
            "key": _KEY,
            "value": Field("any", "the value; {key} references are read at start", REQUIRED),
        },
        writes="key",
    )

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        return cls(name, key=values["key"], value=values["value"])

    def __init__(self, name: str, *, key: str, value: Any) -> None:
        super().__init__(name)
        self.key, self.value = key, value

    def blackboard_keys(self) -> tuple[set[str], set[str]]:
        return ref_keys(self.value), {self.key}

    def poll(self) -> Status:
        value = resolve_refs(self.value, self.bb)
        self.bb.set(self.key, value)
        self.feedback_message = f"{self.key} = {value!r}"
        return SUCCESS


class Wait(TimeLeftFeedback, Leaf):
    """RUNNING for ``seconds`` of tree time from its start, then SUCCESS.

    Own class because py_trees' Timer runs on wall time, not on the tree clock.
    """

    MANIFEST = Manifest(
        "wait",
        "RUNNING for seconds of tree time, then SUCCESS",
        params={"seconds": Field("number", "seconds of tree time", REQUIRED, unit="s", minimum=0)},
    )

    @classmethod
    def build(cls, name: str, values: dict[str, Any], children: Kids) -> behaviour.Behaviour:
        return cls(name, seconds=values["seconds"])

    def __init__(self, name: str, *, seconds: Any) -> None:
        super().__init__(name)
        self.seconds = seconds
        self.until_s = 0.0

    def blackboard_keys(self) -> tuple[set[str], set[str]]:
        return ref_keys(self.seconds), set()

    def begin(self) -> None:
        seconds = resolve_refs(self.seconds, self.bb)
        if seconds is not self.seconds:  # read from the blackboard: checked as at load
            self.MANIFEST.check_at_start("seconds", seconds, source=self.seconds)
        self.until_s = self.now() + float(seconds)

    def poll(self) -> Status:
        remaining_s = self.until_s - self.now()
        if remaining_s <= EPS_S:
            self.feedback_message = "done"
            return SUCCESS
        self.time_left_s = remaining_s  # the feedback "0.42 s left", formatted when read
        return RUNNING
