"""What every kind of tactile classifier model shares: the answer, the protocol, the errors, and
the reader of a model's JSON (a feature model's file, an ONNX model's sidecar)."""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from bt_gripper import inputs

from .errors import LocatedError
from .features import FeatureParams

MAX_CLASSES = 1000
"""Classes a model may have (a confusion matrix of them stays a few MB)."""
MAX_NAME_CHARS = 255
"""Characters of a class name (a label folder's name: at most 255 bytes on common file systems)."""


class ModelError(LocatedError):
    """A model file is missing, unreadable or inconsistent: ``ModelError(file, message)``, the
    message starting with the field's JSON path."""


@dataclass(frozen=True)
class Prediction:
    """The classifier's answer for one frame.

    Attributes:
        label: the most probable class.
        confidence: its probability in [0, 1].
        probabilities: every class's probability, in the model's class order.
    """

    label: str
    confidence: float
    probabilities: dict[str, float]


class TactileClassifier(Protocol):
    """What the ``classify`` skill and ``evaluate-classifier`` need of a model."""

    class_names: tuple[str, ...]
    feature_params: FeatureParams

    def classify(self, frame: np.ndarray, reference: np.ndarray) -> Prediction:
        """Classifies ``frame`` against ``reference``; raises NoContactError without contact."""
        ...

    def describe(self) -> str:
        """One line for a person: kind, classes, source."""
        ...


def softmax(logits: np.ndarray) -> np.ndarray:
    """Row-wise softmax, stable for large logits."""
    z = logits - logits.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def prediction_from(probabilities: np.ndarray, class_names: Sequence[str]) -> Prediction:
    best = int(np.argmax(probabilities))
    return Prediction(
        class_names[best],
        float(probabilities[best]),
        {name: float(p) for name, p in zip(class_names, probabilities, strict=True)},
    )


_MISSING = object()


def kind_of(value: Any) -> str:
    """A JSON value's kind for an error message (``a boolean (true)``, ``a string``, ...)."""
    if value is _MISSING:
        return "nothing"
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if value is None:
        return "null"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"a string ({inputs.printable(repr(value), 40)})"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return "an object" if isinstance(value, dict) else type(value).__name__


def _is_number(value: Any) -> bool:
    return type(value) in (int, float)  # not bool, not str


class Fields:
    """One JSON object of a model file (or an ONNX sidecar), read field by field: every error
    names the file and the field's JSON path (``layers[0].weights[3][2]``). A ``default`` is
    what a missing optional field stands for."""

    def __init__(self, data: Any, source: str, path: str, known: Collection[str] | None) -> None:
        self.source, self.path = source, path
        if not isinstance(data, dict):
            raise ModelError(source, f"{path or 'the file'}: expected a JSON object, got {kind_of(data)}")
        unknown = sorted(set(data) - set(known)) if known is not None else []
        if unknown:
            raise self.error(unknown[0], f"unknown key (known: {', '.join(known or ())})")
        self.data: dict[str, Any] = data

    def where(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, message: str) -> ModelError:
        return ModelError(self.source, f"{self.where(inputs.printable(key, 80))}: {message}")

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = None) -> Any:
        return self.data.get(key, default)

    def require(self, keys: Sequence[str]) -> None:
        missing = [k for k in keys if k not in self.data]
        if missing:
            raise self.error(missing[0], "missing")

    def child(self, key: str, known: Collection[str] | None, value: Any = _MISSING) -> Fields:
        """The object at ``key`` (or ``value``, named ``key``) with keys among ``known``."""
        return Fields(self.data.get(key) if value is _MISSING else value, self.source, self.where(key), known)

    def integer(self, key: str, default: Any = _MISSING) -> int:
        value = self.data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {kind_of(value)}")
        return value

    def number(self, key: str, default: Any = _MISSING, *, positive: bool = False) -> float:
        value = self.data.get(key, default)
        if not _is_number(value) or not math.isfinite(value) or (positive and not value > 0):
            raise self.error(key, f"expected {'a number > 0' if positive else 'a finite number'}, "
                                  f"got {kind_of(value)}")
        return float(value)

    def string(self, key: str, default: Any = _MISSING, *, choices: Sequence[str]) -> str:
        value = self.data.get(key, default)
        if not isinstance(value, str) or value not in choices:
            quoted = [repr(c) for c in choices]
            wanted = quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"
            raise self.error(key, f"expected {wanted}, got {kind_of(value)}")
        return value

    def strings(self, key: str, *, distinct: bool = False, count: tuple[int, int] = (0, 10_000)) -> list[str]:
        """A list of ``count`` non-empty strings of at most :data:`MAX_NAME_CHARS`."""
        value = self.data.get(key, _MISSING)
        lo, hi = count
        if not isinstance(value, list) or not lo <= len(value) <= hi:
            raise self.error(key, f"expected a list of {lo} to {hi} names, got {kind_of(value)}")
        for i, name in enumerate(value):
            if not isinstance(name, str) or not 0 < len(name) <= MAX_NAME_CHARS:
                raise self.error(f"{key}[{i}]", f"expected a name of 1 to {MAX_NAME_CHARS} characters, "
                                                f"got {kind_of(name)}")
        if distinct and len(set(value)) != len(value):
            twice = next(n for i, n in enumerate(value) if n in value[:i])
            raise self.error(key, f"expected distinct names, got {kind_of(twice)} twice")
        return value

    def numbers(self, key: str, length: int | None, what: str = "", *, positive: bool = False,
                default: Any = _MISSING) -> np.ndarray:
        """A list of ``length`` finite numbers (``what`` says what each stands for)."""
        return self._row(self.data.get(key, default), self.where(key), length, what, positive)

    def matrix(self, key: str, rows: int) -> np.ndarray:
        """A list of ``rows`` (one per input) lists of the same number (>= 1) of finite numbers."""
        value = self.data.get(key, _MISSING)
        if not isinstance(value, list) or len(value) != rows:
            raise self.error(key, f"expected {rows} rows (one per input), got {kind_of(value)}")
        cols = len(value[0]) if isinstance(value[0], list) and value[0] else None
        where = self.where(key)
        return np.vstack([self._row(row, f"{where}[{i}]", cols, "as in row 0", False)
                          for i, row in enumerate(value)])

    def _row(self, value: Any, where: str, length: int | None, what: str, positive: bool) -> np.ndarray:
        if not isinstance(value, list) or not value or (length is not None and len(value) != length):
            wanted = f"{length} numbers" if length is not None else "a non-empty list of numbers"
            raise ModelError(self.source, f"{where}: expected {wanted}{f' ({what})' if what else ''}, "
                                          f"got {kind_of(value)}")
        index = next((i for i, v in enumerate(value) if not _is_number(v)), None)
        if index is None:
            try:
                array = np.array(value, np.float64)
            except OverflowError:  # an integer beyond any float
                array = np.array([v if abs(v) < 1e308 else math.inf for v in value], np.float64)
            bad = ~np.isfinite(array) | (array <= 0 if positive else False)
            if not bad.any():
                return array
            index = int(np.flatnonzero(bad)[0])
        want = "a number > 0" if positive else "a finite number"
        raise ModelError(self.source, f"{where}[{index}]: expected {want}, got {kind_of(value[index])}")
