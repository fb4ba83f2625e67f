"""Fitting the classifier models with scikit-learn: the rows they learn from, and the contact-feature fit.

:func:`pixel_matrix` gives the rows of the default pixel model (fitted by
:func:`~bt_gripper.classify.pixel_model.fit_pixels`), augmented for session changes. The rest of
this module fits a :class:`~bt_gripper.classify.model.FeatureModel` on contact features:

Features are standardised (``StandardScaler``: mean and standard deviation over the training
set; a constant feature gets scale 1), then either multinomial logistic regression
(``LogisticRegression``, L2 penalty of strength ``1 / c``, lbfgs; the default) or, with
``hidden`` layer sizes, a small ReLU network (``MLPClassifier``, adam, L2 ``alpha``, seeded by
``seed``). Both fits are deterministic for the same data. The fitted parameters are copied into
the JSON model; scikit-learn is needed only here, never to load or run a model.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from .features import FeatureParams, NoContactError, extract_features
from .model import DenseLayer, FeatureModel
from .pixel_model import Gate

log = logging.getLogger(__name__)


def feature_matrix(
    pairs: Iterable[tuple[str, np.ndarray, np.ndarray]],
    params: FeatureParams,
    *,
    on_skip: Callable[[int, str], None] | None = None,
) -> tuple[np.ndarray, list[str]]:
    """Features of ``(label, frame, reference)`` triples; frames without contact are skipped.

    ``on_skip(index, reason)`` is told about each skipped frame. Returns ``(X, labels)``.
    """
    rows: list[np.ndarray] = []
    labels: list[str] = []
    for index, (label, frame, reference) in enumerate(pairs):
        try:
            rows.append(extract_features(frame, reference, params))
        except NoContactError as exc:
            if on_skip is not None:
                on_skip(index, str(exc))
            continue
        labels.append(label)
    n = len(rows[0]) if rows else 0
    return (np.vstack(rows) if rows else np.zeros((0, n))), labels


def fit(
    x: np.ndarray,
    labels: Sequence[str],
    *,
    params: FeatureParams | None = None,
    hidden: Sequence[int] = (),
    c: float = 1.0,
    alpha: float = 1e-3,
    seed: int = 0,
    training: dict[str, object] | None = None,
) -> FeatureModel:
    """Fits the model on feature rows ``x`` with ``labels``; classes sorted by name.

    Raises:
        ValueError: fewer than two classes, or a class without samples.
    """
    from sklearn.linear_model import LogisticRegression
    from sklearn.neural_network import MLPClassifier
    from sklearn.preprocessing import StandardScaler

    class_names = sorted(set(labels))
    if len(class_names) < 2:
        raise ValueError(f"need frames of at least two labels to train, got {class_names or 'none'}")
    if x.shape[0] != len(labels):
        raise ValueError(f"{x.shape[0]} feature rows for {len(labels)} labels")
    y = np.array([class_names.index(label) for label in labels])
    scaler = StandardScaler().fit(x)
    scale = np.where(scaler.scale_ > 1e-12, scaler.scale_, 1.0)
    xs = (x - scaler.mean_) / scale
    layers: list[DenseLayer]
    if hidden:
        net = MLPClassifier(
            hidden_layer_sizes=tuple(hidden),
            alpha=alpha,
            max_iter=3000,
            random_state=seed,
            tol=1e-5,
            n_iter_no_change=30,
        )
        net.fit(xs, y)
        weights, biases = list(net.coefs_), list(net.intercepts_)
        layers = [DenseLayer(w, b, "relu") for w, b in zip(weights[:-1], biases[:-1], strict=True)]
        layers.append(_softmax_layer(weights[-1], biases[-1]))
    else:
        lr = LogisticRegression(C=c, max_iter=5000, tol=1e-6)
        lr.fit(xs, y)
        layers = [_softmax_layer(lr.coef_.T, lr.intercept_)]
    meta = dict(training or {})
    meta.update(_versions())
    meta["samples_per_class"] = {name: int(np.sum(y == i)) for i, name in enumerate(class_names)}
    meta["model"] = {"hidden": list(hidden), "c": c, "alpha": alpha, "seed": seed}
    return FeatureModel(
        tuple(class_names),
        np.asarray(scaler.mean_, np.float64),
        scale,
        tuple(layers),
        params or FeatureParams(),
        meta,
    )


def _softmax_layer(weights: np.ndarray, bias: np.ndarray) -> DenseLayer:
    w = np.asarray(weights, np.float64)
    b = np.asarray(bias, np.float64).ravel()
    if w.shape[1] == 1:
        # scikit-learn's two-class models give one logit z; softmax([-z/2, z/2]) = sigmoid(z).
        w = np.hstack([-w / 2, w / 2])
        b = np.array([-b[0] / 2, b[0] / 2])
    return DenseLayer(w, b, "softmax")


def _versions() -> dict[str, object]:
    import sklearn

    return {"library": f"scikit-learn {sklearn.__version__}"}


def pixel_matrix(
    pairs: Iterable[tuple[str, np.ndarray, np.ndarray]],
    *,
    gate: Gate,
    copies: int = 3,
    seed: int = 0,
    on_skip: Callable[[int, str], None] | None = None,
    max_mib: float | None = None,
) -> tuple[np.ndarray, list[str]]:
    """Pixel features of ``(label, frame, reference)`` triples, each frame also in ``copies``
    augmented versions (:func:`~bt_gripper.classify.pixels.augment`, drawn from ``seed`` and the
    frame's index: the same data give the same rows). A frame the gate sees no contact in is
    skipped (``on_skip(index, reason)``) unless its label is ``no_contact``. Returns ``(X, labels)``.

    Raises:
        InputError: the rows would take more than ``max_mib`` MiB (at ``--augment``, naming
            the cap ``inputs.array_mib``).
    """
    from .pixel_model import NO_CONTACT
    from .pixels import augment, feature_count, half_difference, magnitude_of, pixel_vector

    rows: list[np.ndarray] = []
    labels: list[str] = []
    for index, (label, frame, reference) in enumerate(pairs):
        half = half_difference(frame, reference)
        magnitude = magnitude_of(half)
        if label != NO_CONTACT:
            try:
                gate.check(magnitude)
            except NoContactError as exc:
                if on_skip is not None:
                    on_skip(index, str(exc))
                continue
        if max_mib is not None and (len(rows) + 1 + copies) * feature_count() * 4 > max_mib * 2**20:
            _too_many_rows(len(rows) // (1 + copies), copies, max_mib)
        rows.append(pixel_vector(half, magnitude))
        rng = np.random.default_rng([seed, index])
        rows += [pixel_vector(augment(frame, reference, rng)) for _ in range(copies)]
        labels += [label] * (1 + copies)
    return (np.vstack(rows) if rows else np.zeros((0, feature_count()), np.float32)), labels


def _too_many_rows(frames: int, copies: int, max_mib: float) -> None:
    from bt_gripper.errors import InputError
    from bt_gripper.inputs import cap_hint

    raise InputError.at("--augment", f"the training rows of more than {frames} frames with {copies} "
                                     f"augmented copies each are above the cap of {max_mib:g} MiB "
                                     f"({cap_hint('array_mib')}), or give fewer copies")
