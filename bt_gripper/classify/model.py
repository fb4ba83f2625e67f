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
(``layers[0].weights[3][2]``). At most :data:`~bt_gripper.classify.common.MAX_CLASSES` classes
and :data:`MAX_LAYERS` layers.

Inference is plain numpy. :func:`load_model` also loads ONNX models (``*.onnx`` with a JSON
sidecar, see :mod:`bt_gripper.classify.onnx_model`); both kinds offer
:meth:`TactileClassifier.classify`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bt_gripper import inputs
from bt_gripper.errors import InputError

from .common import (
    MAX_CLASSES,
    Fields,
    ModelError,
    Prediction,
    TactileClassifier,
    kind_of,
    prediction_from,
    softmax,
)
from .features import FEATURE_VERSION, FeatureParams, extract_features, feature_names

FORMAT = "bt-gripper-tactile-classifier"
FORMAT_VERSION = 1
MAX_LAYERS = 16
_KEYS = ("format", "format_version", "kind", "feature_version", "feature_names", "features", "class_names",
         "normalisation", "layers", "training")
_OPTIONAL = ("features", "training")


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


def load_model(path: str | Path) -> TactileClassifier:
    """Loads a ``.json`` model (``kind: "pixels"``: :class:`~.pixel_model.PixelModel`, the
    default; ``kind: "dense"``: a contact-feature model) or an ONNX model (``.onnx`` plus
    ``.onnx.json`` sidecar)."""
    p = Path(path)
    if p.suffix.lower() == ".onnx":
        from .onnx_model import OnnxModel

        return OnnxModel.load(p)
    if p.suffix.lower() != ".json":
        raise ModelError(str(p), "unknown model type (expected a .json model or an .onnx model)")
    if not p.exists():
        raise ModelError(str(p), "model file not found")
    try:
        data = inputs.load_json(p, what="model file")
    except InputError as exc:
        raise ModelError.from_input(exc) from None
    if isinstance(data, dict) and data.get("kind") == "pixels" and data.get("format") == FORMAT:
        from .pixel_model import PixelModel

        return PixelModel.from_json_dict(data, str(p))
    return FeatureModel.from_json_dict(data, str(p))
