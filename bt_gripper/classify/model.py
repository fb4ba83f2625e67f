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

Inference is plain numpy. :func:`load_model` also loads ONNX models (``*.onnx`` with a JSON
sidecar, see :mod:`bt_gripper.classify.onnx_model`); both kinds offer
:meth:`TactileClassifier.classify`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from .features import FEATURE_VERSION, FeatureParams, extract_features, feature_names

FORMAT = "bt-gripper-tactile-classifier"
FORMAT_VERSION = 1
_ACTIVATIONS = ("relu", "softmax")


class ModelError(ValueError):
    """A model file is missing, unreadable or inconsistent (the message names the file and field)."""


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
            raise ModelError(
                f"{self.source}: normalisation must have {n} entries, got "
                f"{self.mean.shape} and {self.scale.shape}"
            )
        if not np.all(self.scale > 0):
            raise ModelError(f"{self.source}: normalisation.scale must be > 0 everywhere")
        width = n
        for i, layer in enumerate(self.layers):
            if layer.weights.ndim != 2 or layer.weights.shape[0] != width:
                raise ModelError(
                    f"{self.source}: layers[{i}].weights must be {width} x N, got {layer.weights.shape}"
                )
            if layer.bias.shape != (layer.weights.shape[1],):
                raise ModelError(
                    f"{self.source}: layers[{i}].bias must have {layer.weights.shape[1]} "
                    f"entries, got {layer.bias.shape[0] if layer.bias.ndim else 0}"
                )
            want = "softmax" if i == len(self.layers) - 1 else "relu"
            if layer.activation != want:
                raise ModelError(
                    f"{self.source}: layers[{i}].activation must be '{want}', got '{layer.activation}'"
                )
            width = layer.weights.shape[1]
        if not self.layers:
            raise ModelError(f"{self.source}: layers must not be empty")
        if width != len(self.class_names):
            raise ModelError(
                f"{self.source}: the last layer has {width} outputs for {len(self.class_names)} class_names"
            )
        if len(set(self.class_names)) != len(self.class_names) or len(self.class_names) < 2:
            raise ModelError(f"{self.source}: class_names must be at least two distinct names")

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
        """Writes the model as JSON (same model, same bytes)."""
        text = json.dumps(self.to_json_dict(), indent=1, sort_keys=False) + "\n"
        Path(path).write_text(text, encoding="utf-8")

    @classmethod
    def from_json_dict(cls, data: Any, source: str) -> FeatureModel:
        """Parses a model file's content; ModelError naming the field when it is wrong."""
        r = _Fields(data, source)
        if r.get("format") != FORMAT:
            raise ModelError(
                f"{source}: not a bt-gripper tactile classifier (format is "
                f"{r.get('format')!r}, expected '{FORMAT}')"
            )
        if r.get("format_version") != FORMAT_VERSION:
            raise ModelError(
                f"{source}: format_version {r.get('format_version')!r} is not supported "
                f"(this version reads {FORMAT_VERSION})"
            )
        if r.get("kind") != "dense":
            raise ModelError(f"{source}: kind {r.get('kind')!r} is not supported (expected 'dense')")
        if r.get("feature_version") != FEATURE_VERSION or r.get("feature_names") != feature_names():
            raise ModelError(
                f"{source}: trained on feature version {r.get('feature_version')!r}, this "
                f"code computes version {FEATURE_VERSION}: retrain it with train-classifier"
            )
        names = r.get("class_names")
        if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
            raise ModelError(f"{source}: class_names must be a list of non-empty strings")
        norm = _Fields(r.get("normalisation"), f"{source}: normalisation")
        layers_raw = r.get("layers")
        if not isinstance(layers_raw, list):
            raise ModelError(f"{source}: layers must be a list")
        layers = []
        for i, raw in enumerate(layers_raw):
            lr = _Fields(raw, f"{source}: layers[{i}]")
            layers.append(DenseLayer(lr.array("weights", 2), lr.array("bias", 1), str(lr.get("activation"))))
        features = r.get("features", {})
        if not isinstance(features, dict):
            raise ModelError(f"{source}: features must be a mapping")
        try:
            params = FeatureParams.from_dict(features)
        except ValueError as exc:
            raise ModelError(f"{source}: {exc}") from None
        training = r.get("training", {})
        return cls(
            tuple(names),
            norm.array("mean", 1),
            norm.array("scale", 1),
            tuple(layers),
            params,
            training if isinstance(training, dict) else {},
            source,
        )

    @classmethod
    def load(cls, path: str | Path) -> FeatureModel:
        """Reads a model file written by :meth:`save`."""
        p = Path(path)
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ModelError(f"{p}: model file not found") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ModelError(f"{p}: cannot read the model: {exc}") from None
        return cls.from_json_dict(data, str(p))


def _floats(values: np.ndarray) -> list[float]:
    # 9 significant digits: far below any effect on a prediction, and the file stays the same
    # when the last bits of a fit differ between BLAS builds.
    return [float(f"{v:.9g}") for v in np.asarray(values, np.float64).ravel()]


class _Fields:
    def __init__(self, data: Any, where: str) -> None:
        if not isinstance(data, dict):
            raise ModelError(f"{where}: expected a JSON object, got {type(data).__name__}")
        self.data, self.where = data, where

    def get(self, key: str, default: Any = None) -> Any:
        return self.data.get(key, default)

    def array(self, key: str, ndim: int) -> np.ndarray:
        raw = self.data.get(key)
        try:
            arr = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError):
            raise ModelError(f"{self.where}.{key}: expected numbers") from None
        if arr.ndim != ndim or arr.size == 0:
            raise ModelError(f"{self.where}.{key}: expected a non-empty {ndim}-d array of numbers")
        if not np.all(np.isfinite(arr)):
            raise ModelError(f"{self.where}.{key}: contains a non-finite number")
        return arr


def load_model(path: str | Path) -> TactileClassifier:
    """Loads a feature model (``.json``) or an ONNX model (``.onnx`` plus ``.onnx.json`` sidecar)."""
    p = Path(path)
    if p.suffix.lower() == ".onnx":
        from .onnx_model import OnnxModel

        return OnnxModel.load(p)
    if p.suffix.lower() != ".json":
        raise ModelError(f"{p}: unknown model type (expected a .json feature model or an .onnx model)")
    return FeatureModel.load(p)
