"""The pixel model: a linear classifier over the difference image's pixel features (the default).

**Model file** (``*.json``, written by ``train-classifier``; loading it never executes code): a
JSON object with

- ``format: "bt-gripper-tactile-classifier"``, ``format_version: 1``, ``kind: "pixels"``;
- ``pixel_version`` (:data:`~bt_gripper.classify.pixels.PIXEL_VERSION`) and ``feature_count``
  (checked against the code's, so a model never meets features it was not trained on);
- ``gate``: when a frame shows no contact (:class:`Gate`);
- ``class_names`` (output order; ``no_contact`` is a class like any other when the training
  data had frames of it), ``normalisation: {mean, scale}`` (one per feature),
  ``weights`` (one row of ``len(class_names)`` numbers per feature) and ``bias``: the logits are
  ``((x - mean) / scale) @ weights + bias``, their softmax the probabilities. Training fits a
  standardisation, a PCA and a logistic regression (scikit-learn) and folds the three into
  this one matrix, so that inference is one product with numpy;
- ``training``: free-form metadata (the data, and, for ``evaluate-classifier``'s baseline, the
  training frames: ``training.frames`` with the data folder or the run folders).

Loading reads the file within ``inputs.file_mib`` and ``inputs.nesting``, checks every field
for its type, length and range, and refuses unknown keys; every error names the file and the
field's JSON path.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bt_gripper import inputs

from .common import MAX_CLASSES, Fields, ModelError, Prediction, prediction_from, softmax
from .features import FeatureParams, NoContactError
from .pixels import GLOBAL_COUNT, PIXEL_VERSION, feature_count, half_difference, magnitude_of, pixel_vector

FORMAT = "bt-gripper-tactile-classifier"
FORMAT_VERSION = 1
KIND = "pixels"
NO_CONTACT = "no_contact"
"""The label of frames without contact: a model's class when trained on such frames, and the
answer of the ``classify`` skill and ``evaluate-classifier`` when the gate sees none."""
_KEYS = ("format", "format_version", "kind", "pixel_version", "feature_count", "gate", "class_names",
         "normalisation", "weights", "bias", "training")
_HALF_AREA = 4  # a half-size pixel stands for four of the 320x240 image


@dataclass(frozen=True)
class Gate:
    """When a frame shows no contact: too little of it changed, or nearly all of it."""

    threshold_grey: float = 6.0
    """Least change (the smoothed sum over B, G, R of |frame - reference| at 160x120) that counts
    as contact; raise it for a noisier sensor."""
    min_contact_px: int = 150
    """Fewer changed pixels (of the 320x240 image) than this: no contact (about 0.6 mm2)."""
    max_contact_fraction: float = 0.8
    """A change over more of the image than this is no contact but a dark frame, other lighting
    or a reference of another sensor."""

    def __post_init__(self) -> None:
        checks = (
            ("threshold_grey", 0 < self.threshold_grey <= 765, "in (0, 765]"),
            ("min_contact_px", isinstance(self.min_contact_px, int) and 1 <= self.min_contact_px <= 76_800,
             "a whole number in [1, 76800]"),
            ("max_contact_fraction", 0 < self.max_contact_fraction <= 1, "in (0, 1]"),
        )
        for name, ok, allowed in checks:
            value = getattr(self, name)
            if not ok or not math.isfinite(value):
                raise ValueError(f"gate.{name}: expected {allowed}, got {value!r}")

    def check(self, magnitude: np.ndarray) -> None:
        """Raises :class:`NoContactError` (with the numbers) unless ``magnitude`` shows contact."""
        changed = int(np.count_nonzero(magnitude > self.threshold_grey)) * _HALF_AREA
        total = magnitude.size * _HALF_AREA
        if changed > self.max_contact_fraction * total:
            raise NoContactError(
                f"no contact visible in the tactile frame: {100 * changed / total:.0f}% of the image "
                f"changed (more than {100 * self.max_contact_fraction:.0f}%): a dark frame, changed "
                "lighting or a reference of another sensor, not a contact")
        if changed < self.min_contact_px:
            raise NoContactError(
                f"no contact visible in the tactile frame: {changed} px changed (need "
                f"{self.min_contact_px}), largest change {float(magnitude.max()):.0f} grey levels "
                f"(contact threshold {self.threshold_grey:g})")


@dataclass(frozen=True)
class PixelModel:
    """Standardised pixel features into one softmax layer."""

    class_names: tuple[str, ...]
    mean: np.ndarray
    scale: np.ndarray
    weights: np.ndarray  # (n_features, n_classes)
    bias: np.ndarray
    gate: Gate = field(default_factory=Gate)
    training: dict[str, Any] = field(default_factory=dict)
    source: str = "<memory>"
    feature_params: FeatureParams = field(default_factory=FeatureParams)  # the protocol's; unused here

    def __post_init__(self) -> None:
        n, k = feature_count(), len(self.class_names)
        if self.mean.shape != (n,) or self.scale.shape != (n,) or not np.all(self.scale > 0):
            raise ModelError(self.source, f"normalisation must have {n} entries, scale > 0")
        if self.weights.shape != (n, k) or self.bias.shape != (k,):
            raise ModelError(self.source, f"weights must be {n} x {k} and bias {k}, got {self.weights.shape} "
                                          f"and {self.bias.shape}")
        if k < 2 or len(set(self.class_names)) != k:
            raise ModelError(self.source, "class_names must be at least two distinct names")

    def predict_proba(self, rows: np.ndarray) -> np.ndarray:
        """Class probabilities of feature rows (n, n_features) or of one vector."""
        x = (np.atleast_2d(np.asarray(rows, np.float64)) - self.mean) / self.scale
        p = softmax(x @ self.weights + self.bias)
        return p if np.ndim(rows) == 2 else p[0]

    def features(self, frame: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """The pixel features of a frame; NoContactError when the gate sees no contact."""
        half = half_difference(frame, reference)
        magnitude = magnitude_of(half)
        self.gate.check(magnitude)
        return pixel_vector(half, magnitude)

    def classify(self, frame: np.ndarray, reference: np.ndarray) -> Prediction:
        """The most probable class of ``frame`` against ``reference``; NoContactError if none."""
        return prediction_from(self.predict_proba(self.features(frame, reference)), self.class_names)

    def describe(self) -> str:
        where = "" if self.source == "<memory>" else f" ({self.source})"
        return (f"pixel model (difference image, linear), {len(self.class_names)} classes: "
                f"{', '.join(inputs.printable(n, 40) for n in self.class_names[:12])}"
                f"{' ...' if len(self.class_names) > 12 else ''}{where}")

    def to_json_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "kind": KIND,
            "pixel_version": PIXEL_VERSION,
            "feature_count": feature_count(),
            "gate": asdict(self.gate),
            "class_names": list(self.class_names),
            "normalisation": {"mean": _floats(self.mean), "scale": _floats(self.scale)},
            "weights": [_floats(row) for row in self.weights],
            "bias": _floats(self.bias),
            "training": self.training,
        }

    def save(self, path: str | Path) -> None:
        """Writes the model as JSON (same model, same bytes); InputError naming the path."""
        text = json.dumps(self.to_json_dict(), indent=None, separators=(",", ":")) + "\n"
        inputs.write_output(path, text, "model file")

    @classmethod
    def from_json_dict(cls, data: Any, source: str) -> PixelModel:
        """Parses a pixel model file's content; ModelError naming the field when it is wrong."""
        top = Fields(data, source, "", _KEYS)
        top.require([k for k in _KEYS if k != "training"])
        top.string("kind", choices=(KIND,))
        n = feature_count()
        if top.integer("pixel_version") != PIXEL_VERSION or top.integer("feature_count") != n:
            raise ModelError(source, f"made for pixel features version {top.raw('pixel_version')!r} "
                                     f"({top.raw('feature_count')!r} features), this code computes version "
                                     f"{PIXEL_VERSION} ({n}): retrain it with train-classifier")
        gate_fields = top.child("gate", tuple(Gate.__dataclass_fields__))
        try:
            gate = Gate(
                threshold_grey=gate_fields.number("threshold_grey", Gate.threshold_grey),
                min_contact_px=gate_fields.integer("min_contact_px", Gate.min_contact_px),
                max_contact_fraction=gate_fields.number("max_contact_fraction", Gate.max_contact_fraction),
            )
        except ValueError as exc:
            raise ModelError(source, str(exc)) from None
        names = top.strings("class_names", distinct=True, count=(2, MAX_CLASSES))
        norm = top.child("normalisation", ("mean", "scale"))
        norm.require(("mean", "scale"))
        mean = norm.numbers("mean", n, "one per feature")
        scale = norm.numbers("scale", n, "one per feature", positive=True)
        weights = top.matrix("weights", n)
        if weights.shape[1] != len(names):
            raise top.error("weights", f"{weights.shape[1]} numbers a row for {len(names)} class_names")
        bias = top.numbers("bias", len(names), "one per class")
        training = top.child("training", None).data if top.has("training") else {}
        return cls(tuple(names), mean, scale, weights, bias, gate, training, source)


def _floats(values: np.ndarray) -> list[float]:
    # 7 significant digits: far below any effect on a prediction, and the file stays the same
    # when the last bits of a fit differ between BLAS builds.
    return [float(f"{v:.7g}") for v in np.asarray(values, np.float64).ravel()]


def fit_pixels(
    rows: np.ndarray,
    labels: Sequence[str],
    *,
    components: int = 96,
    c: float = 1.0,
    seed: int = 0,
    copies: int = 0,
    gate: Gate | None = None,
    training: dict[str, Any] | None = None,
) -> PixelModel:
    """Fits standardisation, PCA (``components``) and logistic regression (inverse L2 ``c``) on
    pixel feature ``rows`` (each frame's and its ``copies`` augmented ones, as
    :func:`~bt_gripper.classify.train.pixel_matrix` gives them) and folds them into a
    :class:`PixelModel`; classes sorted by name.

    Raises:
        ValueError: fewer than two classes, or rows and labels that do not pair up.
    """
    import sklearn
    from sklearn.decomposition import PCA
    from sklearn.linear_model import LogisticRegression

    names = sorted(set(labels))
    if len(names) < 2:
        raise ValueError(f"need frames of at least two labels to train, got {names or 'none'}")
    if rows.shape[0] != len(labels):
        raise ValueError(f"{rows.shape[0]} feature rows for {len(labels)} labels")
    x = np.asarray(rows, np.float64)
    y = np.array([names.index(label) for label in labels])
    mean = x.mean(axis=0)
    std = x.std(axis=0)
    scale = np.where(std > 1e-6, std, 1.0)
    xs = (x - mean) / scale
    g = GLOBAL_COUNT  # the summary block is kept whole; the image block is projected
    k = max(1, min(components, x.shape[0] - 1, x.shape[1] - g))
    pca = PCA(n_components=k, svd_solver="randomized", random_state=seed).fit(xs[:, g:])
    # Whitened scores (unit variance each): the logistic regression converges in a few seconds.
    project = pca.components_.T / np.sqrt(np.maximum(pca.explained_variance_, 1e-12))
    z = np.hstack([xs[:, :g], (xs[:, g:] - pca.mean_) @ project])
    lr = LogisticRegression(C=c, max_iter=3000, tol=1e-5).fit(z, y)
    coef, intercept = lr.coef_, lr.intercept_
    if coef.shape[0] == 1:  # two classes: one logit z; softmax([-z/2, z/2]) = sigmoid(z)
        coef = np.vstack([-coef / 2, coef / 2])
        intercept = np.array([-intercept[0] / 2, intercept[0] / 2])
    projected = project @ coef[:, g:].T  # logits = xs[:, :g] @ A + (xs[:, g:] - m) @ P @ B
    weights = np.vstack([coef[:, :g].T, projected])
    bias = intercept - pca.mean_ @ projected
    meta = dict(training or {})
    meta["library"] = f"scikit-learn {sklearn.__version__}"
    meta["samples_per_class"] = {name: int(np.sum(y == i)) // (1 + copies) for i, name in enumerate(names)}
    meta["model"] = {"components": k, "c": c, "seed": seed}
    return PixelModel(tuple(names), mean, scale, weights, bias, gate or Gate(), meta)
