"""Evaluation of a classifier: confusion matrix, per-class precision and recall, and a PNG of it.

Rows of the confusion matrix are the true labels, columns the predicted ones, both in the
order of ``labels``. Precision of a class: the share of frames predicted as it that are it;
recall: the share of its frames predicted as it (NaN, printed ``-``, when nothing to divide).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Evaluation:
    """Scores of one evaluation run."""

    labels: tuple[str, ...]
    matrix: np.ndarray  # (n, n) int: [true, predicted]

    @property
    def total(self) -> int:
        return int(self.matrix.sum())

    @property
    def accuracy(self) -> float:
        return float(np.trace(self.matrix)) / self.total if self.total else float("nan")

    def precision(self) -> np.ndarray:
        predicted = self.matrix.sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(predicted > 0, np.diag(self.matrix) / np.maximum(predicted, 1), np.nan)

    def recall(self) -> np.ndarray:
        actual = self.matrix.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(actual > 0, np.diag(self.matrix) / np.maximum(actual, 1), np.nan)

    def table(self) -> str:
        """Per-class precision, recall and support as aligned text."""
        width = max([len("label"), *(len(n) for n in self.labels)])
        lines = [f"{'label':<{width}}  precision  recall  frames"]
        support = self.matrix.sum(axis=1)
        for name, p, r, s in zip(self.labels, self.precision(), self.recall(), support, strict=True):
            lines.append(f"{name:<{width}}  {_pct(p):>9}  {_pct(r):>6}  {int(s):>6}")
        return "\n".join(lines)


def _pct(v: float) -> str:
    return "-" if np.isnan(v) else f"{100 * v:.1f}%"


def evaluate(
    true: Sequence[str], predicted: Sequence[str], labels: Sequence[str] | None = None
) -> Evaluation:
    """The confusion matrix of paired true and predicted labels.

    ``labels`` fixes the order (default: every label seen, sorted); a label outside it is a
    ValueError.
    """
    if len(true) != len(predicted):
        raise ValueError(f"{len(true)} true labels for {len(predicted)} predictions")
    names = tuple(labels) if labels is not None else tuple(sorted(set(true) | set(predicted)))
    index = {name: i for i, name in enumerate(names)}
    matrix = np.zeros((len(names), len(names)), np.int64)
    for t, p in zip(true, predicted, strict=True):
        if t not in index or p not in index:
            raise ValueError(f"label {t if t not in index else p!r} is not among {list(names)}")
        matrix[index[t], index[p]] += 1
    return Evaluation(names, matrix)


def confusion_image(evaluation: Evaluation, title: str = "", footer: str = "") -> np.ndarray:
    """A BGR uint8 picture of the confusion matrix: counts in cells shaded by row share.

    ``footer`` replaces the default last line (the accuracy over the matrix's frames).
    """
    labels, m = evaluation.labels, evaluation.matrix
    n = len(labels)
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.45
    cell = 44
    label_w = max([cv2.getTextSize(name, font, scale, 1)[0][0] for name in labels] + [40]) + 16
    top = 40 + label_w  # room for the rotated column labels and the title
    left = label_w + 24
    width, height = left + n * cell + 16, top + n * cell + 40
    img = np.full((height, width, 3), 255, np.uint8)
    rows = m.sum(axis=1, keepdims=True)
    share = np.divide(m, np.maximum(rows, 1))
    for i in range(n):
        for j in range(n):
            x0, y0 = left + j * cell, top + i * cell
            shade = int(255 - 200 * share[i, j])
            colour = (shade, shade, 255) if i != j else (shade, 255, shade)
            if m[i, j] == 0:
                colour = (250, 250, 250)
            cv2.rectangle(img, (x0, y0), (x0 + cell, y0 + cell), colour, thickness=cv2.FILLED)
            cv2.rectangle(img, (x0, y0), (x0 + cell, y0 + cell), (200, 200, 200), 1)
            if m[i, j]:
                text = str(int(m[i, j]))
                (tw, th), _ = cv2.getTextSize(text, font, scale, 1)
                cv2.putText(
                    img,
                    text,
                    (x0 + (cell - tw) // 2, y0 + (cell + th) // 2),
                    font,
                    scale,
                    (0, 0, 0),
                    1,
                    cv2.LINE_AA,
                )
    for i, name in enumerate(labels):
        (tw, th), _ = cv2.getTextSize(name, font, scale, 1)
        cv2.putText(
            img,
            name,
            (left - tw - 8, top + i * cell + (cell + th) // 2),
            font,
            scale,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
        # Column labels: drawn horizontally on a strip, then turned upright.
        strip = np.full((cell, label_w, 3), 255, np.uint8)
        cv2.putText(strip, name, (4, (cell + th) // 2), font, scale, (0, 0, 0), 1, cv2.LINE_AA)
        upright = cv2.rotate(strip, cv2.ROTATE_90_COUNTERCLOCKWISE)
        img[top - label_w - 4 : top - 4, left + i * cell : left + (i + 1) * cell] = upright
    caption = title or "confusion matrix"
    cv2.putText(
        img, f"{caption}  (rows: true, columns: predicted)", (8, 22), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA
    )
    if not footer:
        total = evaluation.total
        footer = f"accuracy {100 * evaluation.accuracy:.1f}% of {total} frames" if total else "no frames"
    cv2.putText(img, footer, (8, height - 14), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return img
