"""Tactile classifier models: the feature model (JSON) and loading any supported model file.

**Feature model file** (``*.json``, written by ``train-classifier``; loading it never executes
code): a JSON object with

- ``format: "bt-gripper-tactile-classifier"``, ``format_version: 1``, ``kind: "dense"``;
- ``feature_version`` (:data:`~bt_gripper.classify.features.FEATURE_VERSION` it was fit on) and
  ``feature_names`` (checked against the code's, so a model never meets features it was not
  trained on), ``features`` (the contact-mask parameters, see
  :class:`~bt_gripper.classify.features.FeatureParams`);
- ``class_names`` (output order), ``normalisation: {mean, scale}`` (features are standardised
  as ``(x - mean) / scale`` before the first layer);
- ``layers``: a list of ``{weights: [[...] * n_out] * n_in, bias: [...] * n_out, activation}``
  with activation ``relu`` between layers and ``softmax`` on the last (a single softmax layer
  is multinomial logistic regression);
- ``training``: free-form metadata (data, sample counts, library versions).

Loading reads the file within ``inputs.file_mib`` and ``inputs.nesting`` and checks every field
for its type, its length and its range (a boolean is no version, a string no weight, NaN no
number); an unknown key is an error too. Every error names the file and the field's JSON path
(``layers[0].weights[3][2]``). At most :data:`MAX_CLASSES` classes and :data:`MAX_LAYERS` layers.

Inference is plain numpy. :func:`load_model` also loads ONNX models (``*.onnx`` with a JSON
sidecar, see :mod:`bt_gripper.classify.onnx_model`); both kinds offer
:meth:`TactileClassifier.classify`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from bt_gripper import inputs
from bt_gripper.errors import InputError

from .errors import LocatedError
from .features import FEATURE_VERSION, FeatureParams, extract_features, feature_names

FORMAT = "bt-gripper-tactile-classifier"
FORMAT_VERSION = 1
MAX_CLASSES = 1000
"""Classes a model may have (a confusion matrix of them stays a few MB)."""
MAX_LAYERS = 16
MAX_NAME_CHARS = 255
"""Characters of a class name (a label folder's name: at most 255 bytes on common file systems)."""
_KEYS = ("format", "format_version", "kind", "feature_version", "feature_names", "features", "class_names",
         "normalisation", "layers", "training")
_OPTIONAL = ("features", "training")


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


@dataclass(frozen=True)
class DenseLayer:
    weights: np.ndarray  # (n_in, n_out)
    bias: np.ndarray  # (n_out,)
    activation: str


@dataclass(frozen=True)
class FeatureModel:
    """Standardised tactile features into a small dense network (softmax output)."""

    class_names: tuple[str, ...]
    mean: np.ndarray
    scale: np.ndarray
    layers: tuple[DenseLayer, ...]
    feature_params: FeatureParams = field(default_factory=FeatureParams)
    training: dict[str, Any] = field(default_factory=dict)
    source: str = "<memory>"

    def __post_init__(self) -> None:
        n = len(feature_names())
        if self.mean.shape != (n,) or self.scale.shape != (n,):
            raise ModelError(self.source, f"normalisation must have {n} entries, got "
                                          f"{self.mean.shape} and {self.scale.shape}")
        if not np.all(self.scale > 0):
            raise ModelError(self.source, "normalisation.scale must be > 0 everywhere")
        width = n
        for i, layer in enumerate(self.layers):
            if layer.weights.ndim != 2 or layer.weights.shape[0] != width:
                raise ModelError(self.source, f"layers[{i}].weights must be {width} x N, got "
                                              f"{layer.weights.shape}")
            if layer.bias.shape != (layer.weights.shape[1],):
                raise ModelError(self.source, f"layers[{i}].bias must have {layer.weights.shape[1]} entries, "
                                              f"got {layer.bias.shape[0] if layer.bias.ndim else 0}")
            want = "softmax" if i == len(self.layers) - 1 else "relu"
            if layer.activation != want:
                raise ModelError(self.source, f"layers[{i}].activation must be '{want}', got "
                                              f"'{layer.activation}'")
            width = layer.weights.shape[1]
        if not self.layers:
            raise ModelError(self.source, "layers must not be empty")
        if width != len(self.class_names):
            raise ModelError(self.source, f"the last layer has {width} outputs for {len(self.class_names)} "
                                          "class_names")
        if len(set(self.class_names)) != len(self.class_names) or len(self.class_names) < 2:
            raise ModelError(self.source, "class_names must be at least two distinct names")

    def predict_proba(self, features: np.ndarray) -> np.ndarray:
        """Class probabilities of feature rows (n, n_features) or one vector."""
        x = (np.atleast_2d(np.asarray(features, np.float64)) - self.mean) / self.scale
        for layer in self.layers:
            x = x @ layer.weights + layer.bias
            x = np.maximum(x, 0.0) if layer.activation == "relu" else softmax(x)
        return x if np.ndim(features) == 2 else x[0]

    def classify(self, frame: np.ndarray, reference: np.ndarray) -> Prediction:
        """Features of ``frame`` against ``reference``, then the network; NoContactError if none."""
        return prediction_from(
            self.predict_proba(extract_features(frame, reference, self.feature_params)), self.class_names
        )

    def describe(self) -> str:
        hidden = [layer.weights.shape[1] for layer in self.layers[:-1]]
        kind = f"dense {hidden} hidden" if hidden else "logistic regression"
        where = "" if self.source == "<memory>" else f" ({self.source})"
        return f"tactile features -> {kind}, {len(self.class_names)} classes{where}"

    # -- file format ----------------------------------------------------------------------
    def to_json_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "kind": "dense",
            "feature_version": FEATURE_VERSION,
            "feature_names": feature_names(),
            "features": self.feature_params.to_dict(),
            "class_names": list(self.class_names),
            "normalisation": {"mean": _floats(self.mean), "scale": _floats(self.scale)},
            "layers": [
                {
                    "weights": [_floats(row) for row in layer.weights],
                    "bias": _floats(layer.bias),
                    "activation": layer.activation,
                }
                for layer in self.layers
            ],
            "training": self.training,
        }

    def save(self, path: str | Path) -> None:
        """Writes the model as JSON (same model, same bytes); InputError naming the path if it
        cannot be written (the old file, if any, stays whole)."""
        text = json.dumps(self.to_json_dict(), indent=1, sort_keys=False) + "\n"
        inputs.write_output(path, text, "model file")

    @classmethod
    def from_json_dict(cls, data: Any, source: str) -> FeatureModel:
        """Parses a model file's content; ModelError naming the field when it is wrong."""
        top = Fields(data, source, "", _KEYS)
        if top.raw("format") != FORMAT:
            raise ModelError(source, f"not a bt-gripper tactile classifier (format is "
                                     f"{inputs.printable(repr(top.raw('format')), 60)}, expected '{FORMAT}')")
        version = top.integer("format_version")
        if version != FORMAT_VERSION:
            raise ModelError(source, f"format_version {version} is not supported (this version reads "
                                     f"{FORMAT_VERSION})")
        top.require([k for k in _KEYS if k not in _OPTIONAL])
        top.string("kind", choices=("dense",))
        trained_on = top.integer("feature_version"), top.strings("feature_names")
        if trained_on != (FEATURE_VERSION, feature_names()):
            raise ModelError(source, f"trained on feature version {top.raw('feature_version')!r}, this code "
                                     f"computes version {FEATURE_VERSION}: retrain it with train-classifier")
        names = top.strings("class_names", distinct=True, count=(2, MAX_CLASSES))
        n = len(feature_names())
        norm = top.child("normalisation", ("mean", "scale"))
        norm.require(("mean", "scale"))
        mean = norm.numbers("mean", n, "one per feature")
        scale = norm.numbers("scale", n, "one per feature", positive=True)
        layers = cls._layers(top, n, len(names))
        features = top.child("features", None).data if top.has("features") else {}
        try:
            params = FeatureParams.from_dict(features)
        except ValueError as exc:
            raise ModelError(source, str(exc)) from None
        training = top.child("training", None).data if top.has("training") else {}
        return cls(tuple(names), mean, scale, layers, params, training, source)

    @staticmethod
    def _layers(top: Fields, width: int, classes: int) -> tuple[DenseLayer, ...]:
        raw = top.raw("layers")
        if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_LAYERS:
            raise top.error("layers", f"expected a list of 1 to {MAX_LAYERS} layers, got {kind_of(raw)}")
        layers = []
        for i in range(len(raw)):
            layer = top.child(f"layers[{i}]", ("weights", "bias", "activation"), raw[i])
            layer.require(("weights", "bias", "activation"))
            last = i == len(raw) - 1
            weights = layer.matrix("weights", width)
            if last and weights.shape[1] != classes:
                raise layer.error("weights", f"the last layer has {weights.shape[1]} outputs for {classes} "
                                             "class_names")
            bias = layer.numbers("bias", weights.shape[1], "one per output")
            activation = layer.string("activation", choices=("softmax",) if last else ("relu",))
            layers.append(DenseLayer(weights, bias, activation))
            width = weights.shape[1]
        return tuple(layers)

    @classmethod
    def load(cls, path: str | Path) -> FeatureModel:
        """Reads a model file written by :meth:`save`, bounded in size and nesting."""
        p = Path(path)
        if not p.exists():
            raise ModelError(str(p), "model file not found")
        try:
            data = inputs.load_json(p, what="model file")
        except InputError as exc:
            raise ModelError.from_input(exc) from None
        return cls.from_json_dict(data, str(p))


def _floats(values: np.ndarray) -> list[float]:
    # 9 significant digits: far below any effect on a prediction, and the file stays the same
    # when the last bits of a fit differ between BLAS builds.
    return [float(f"{v:.9g}") for v in np.asarray(values, np.float64).ravel()]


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


def load_model(path: str | Path) -> TactileClassifier:
    """Loads a feature model (``.json``) or an ONNX model (``.onnx`` plus ``.onnx.json`` sidecar)."""
    p = Path(path)
    if p.suffix.lower() == ".onnx":
        from .onnx_model import OnnxModel

        return OnnxModel.load(p)
    if p.suffix.lower() != ".json":
        raise ModelError(str(p), "unknown model type (expected a .json feature model or an .onnx model)")
    return FeatureModel.load(p)
