"""A plain baseline for the tactile classifier: PCA and logistic regression on pixels.

The frame's difference against its reference is shrunk to ``size`` (area averaging, 32x24
by default), flattened, standardised, projected on its first principal components and
classified by a logistic regression (scikit-learn). It uses no knowledge of GelSight images
at all; ``evaluate-classifier`` trains it on the same frames as the model it evaluates and
prints both accuracies side by side, so that one sees whether the feature pipeline earns its
keep.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

SIZE_WH = (32, 24)
COMPONENTS = 40


def pixels(frame: np.ndarray, reference: np.ndarray, size_wh: tuple[int, int] = SIZE_WH) -> np.ndarray:
    """The downsampled difference ``frame - reference`` as one float32 row."""
    diff = frame.astype(np.float32) - np.asarray(reference, np.float32)
    return cv2.resize(diff, size_wh, interpolation=cv2.INTER_AREA).ravel()


@dataclass
class PixelBaseline:
    """A fitted PCA + logistic-regression pipeline on downsampled difference pixels."""

    pipeline: Any
    class_names: tuple[str, ...]

    @classmethod
    def fit(cls, samples: Iterable[tuple[str, np.ndarray, np.ndarray]], *, seed: int = 0) -> PixelBaseline:
        """Train on ``(label, frame, reference)`` triples; ValueError with fewer than two labels."""
        labels, rows = [], []
        for label, frame, reference in samples:
            labels.append(label)
            rows.append(pixels(frame, reference))
        return cls.fit_rows(rows, labels, seed=seed)

    @classmethod
    def fit_rows(cls, rows: Sequence[np.ndarray], labels: Sequence[str], *, seed: int = 0) -> PixelBaseline:
        """Train on :func:`pixels` rows (a few kB a frame: a caller may keep them all)."""
        from sklearn.decomposition import PCA
        from sklearn.linear_model import LogisticRegression
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler

        names = tuple(sorted(set(labels)))
        if len(names) < 2:
            raise ValueError(f"baseline: need frames of at least two labels, got {list(names)}")
        x = np.vstack(rows)
        components = max(1, min(COMPONENTS, x.shape[0] - 1, x.shape[1]))
        pipeline = make_pipeline(StandardScaler(), PCA(n_components=components, random_state=seed),
                                 LogisticRegression(max_iter=5000))
        pipeline.fit(x, np.array(labels))
        return cls(pipeline, names)

    def predict(self, frames: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[str]:
        """The label of each ``(frame, reference)``."""
        return self.predict_rows([pixels(f, r) for f, r in frames])

    def predict_rows(self, rows: Sequence[np.ndarray]) -> list[str]:
        """The label of each :func:`pixels` row."""
        if not rows:
            return []
        return [str(v) for v in self.pipeline.predict(np.vstack(rows))]
