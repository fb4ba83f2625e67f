"""Evaluation of a classifier: confusion matrix, per-class precision and recall, and a PNG of it.

Rows of the confusion matrix are the true labels, columns the predicted ones, both in the
order of ``labels``. Precision of a class: the share of frames predicted as it that are it;
recall: the share of its frames predicted as it (NaN, printed ``-``, when nothing to divide).
"""

from __future__ import annotations

import io
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bt_gripper.inputs import printable

_TICK_CHARS = 24  # longer class names are shortened (with an ellipsis) on the picture's axes
_CELL_MIN_IN = 0.5  # a cell holds a three-digit count at 10 pt
_CHAR_IN = 0.07  # a character of a tick label at 10 pt, about
_MATRIX_MIN_IN = 3.0
_MATRIX_MAX_IN = 30.0  # 3000 px: many classes shrink the cells instead
_MAX_NUMBERED = 30  # more classes: cells without their counts
_MAX_TICKED = 100  # more classes: no names on the axes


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
        """Per-class precision, recall and support as aligned text (names printable)."""
        names = [printable(name) for name in self.labels]
        width = max([len("label"), *(len(n) for n in names)])
        lines = [f"{'label':<{width}}  precision  recall  frames"]
        support = self.matrix.sum(axis=1)
        for name, p, r, s in zip(names, self.precision(), self.recall(), support, strict=True):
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


def confusion_png(evaluation: Evaluation, title: str = "", footer: str = "") -> bytes:
    """A PNG of the confusion matrix (matplotlib, through scikit-learn's ``ConfusionMatrixDisplay``):
    each cell holds its count and is shaded by its share of the true label's frames (viridis,
    which reads in grey and to colour-blind eyes), with axis titles; sized for the number of
    classes, long names shortened and the column names turned, so that it reads at 100 %.

    ``footer`` replaces the default last line of the title (the accuracy over the matrix's frames).
    matplotlib is imported here only, so that other commands start without it.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from sklearn.metrics import ConfusionMatrixDisplay

    labels = [_tick_label(name) for name in evaluation.labels]
    m = evaluation.matrix
    n = len(labels)
    rows = m.sum(axis=1, keepdims=True)
    share = np.divide(m, np.maximum(rows, 1))
    cell_in = min(max(_MATRIX_MIN_IN / n, _CELL_MIN_IN), _MATRIX_MAX_IN / n)
    side_in = n * cell_in
    figure = Figure(figsize=(side_in + 2.5, side_in + 1.5), dpi=100)
    FigureCanvasAgg(figure)  # drawn by Agg, without pyplot's global figures or a display
    ax = figure.add_subplot()
    display = ConfusionMatrixDisplay(share, display_labels=labels if n <= _MAX_TICKED else None)
    turned = max(len(name) for name in labels) * _CHAR_IN > 0.9 * cell_in  # names wider than their column
    display.plot(ax=ax, cmap="viridis", colorbar=False, include_values=n <= _MAX_NUMBERED,
                 xticks_rotation=45 if turned else "horizontal", im_kw={"vmin": 0.0, "vmax": 1.0})
    if display.text_ is not None:
        for (i, j), text in np.ndenumerate(display.text_):
            text.set_text(str(int(m[i, j])) if m[i, j] else "")
    if turned:
        for tick in ax.get_xticklabels():
            tick.set_horizontalalignment("right")
            tick.set_rotation_mode("anchor")
    if n > _MAX_TICKED:
        ax.set_xticks([])
        ax.set_yticks([])
    ax.set_xlabel("predicted label")
    ax.set_ylabel("true label")
    bar = figure.colorbar(display.im_, ax=ax, fraction=0.046, pad=0.04)
    bar.set_label("share of the true label's frames")
    if not footer:
        total = evaluation.total
        footer = f"accuracy {100 * evaluation.accuracy:.1f}% of {total} frames" if total else "no frames"
    width_chars = max(40, round((side_in + 2.5) * 12))
    heading = "\n".join(textwrap.wrap(printable(title or "confusion matrix", 300), width_chars)
                        + textwrap.wrap(footer, width_chars))
    ax.set_title(heading, fontsize=10, loc="left")
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", bbox_inches="tight", pad_inches=0.15)
    return buffer.getvalue()


def _tick_label(name: str) -> str:
    return printable(name, _TICK_CHARS)
