"""The confusion matrix of classified trials: counts, CSV text and a labelled PNG (OpenCV)."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

NO_LABEL = "(none)"  # the trial held the object but wrote no label


@dataclass(frozen=True)
class Confusion:
    """``counts[i, j]``: trials of true object ``rows[i]`` labelled ``cols[j]``."""

    rows: tuple[str, ...]
    cols: tuple[str, ...]
    counts: np.ndarray

    @property
    def total(self) -> int:
        return int(self.counts.sum())

    @property
    def correct(self) -> int:
        return sum(int(self.counts[i, self.cols.index(r)]) for i, r in enumerate(self.rows) if r in self.cols)


def confusion(pairs: Iterable[tuple[str, str | None]], objects: Sequence[str]) -> Confusion:
    """Count (true object, predicted label) pairs; columns are ``objects`` then any other labels."""
    pairs = [(t, NO_LABEL if p is None else p) for t, p in pairs]
    extra = sorted({p for _, p in pairs if p not in objects} - {NO_LABEL})
    no_label = [NO_LABEL] if any(p == NO_LABEL for _, p in pairs) else []
    rows = tuple(objects)
    cols = (*objects, *extra, *no_label)
    counts = np.zeros((len(rows), len(cols)), dtype=np.int64)
    for true, pred in pairs:
        if true in rows:
            counts[rows.index(true), cols.index(pred)] += 1
    return Confusion(rows, cols, counts)


def to_csv(cm: Confusion) -> str:
    """Rows true objects, columns predicted labels; the corner cell says so."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["true \\ predicted", *cm.cols])
    for name, row in zip(cm.rows, cm.counts, strict=True):
        writer.writerow([name, *(int(v) for v in row)])
    return buf.getvalue()


def render_png(cm: Confusion, title: str, *, cell_px: int = 46) -> np.ndarray:
    """A BGR image: counts in cells shaded by the row's share, true objects down, labels across."""
    import cv2

    font = cv2.FONT_HERSHEY_SIMPLEX
    scale, thick = 0.45, 1

    def text_w(s: str) -> int:
        return cv2.getTextSize(s, font, scale, thick)[0][0]

    n_rows, n_cols = len(cm.rows), len(cm.cols)
    left = max([text_w(r) for r in cm.rows] + [40]) + 40
    top = max([text_w(c) for c in cm.cols] + [40]) + 70
    title_w = cv2.getTextSize(title, font, 0.55, 1)[0][0]
    width = max(left + n_cols * cell_px + 20, title_w + 20)
    height = top + max(n_rows, 1) * cell_px + 20
    img = np.full((height, width, 3), 255, np.uint8)
    cv2.putText(img, title, (10, 22), font, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "predicted label", (left, 44), font, scale, (80, 80, 80), 1, cv2.LINE_AA)
    # Column labels are drawn horizontally on a strip that is then turned upright.
    for j, name in enumerate(cm.cols):
        strip = np.full((cell_px, top - 52), 255, np.uint8)
        cv2.putText(strip, name, (4, cell_px // 2 + 5), font, scale, 0, thick, cv2.LINE_AA)
        upright = cv2.rotate(strip, cv2.ROTATE_90_COUNTERCLOCKWISE)
        x0 = left + j * cell_px
        img[52:top, x0 : x0 + cell_px][upright < 128] = 0
    row_sums = cm.counts.sum(axis=1, keepdims=True).astype(float)
    share = np.divide(cm.counts, row_sums, out=np.zeros(cm.counts.shape), where=row_sums > 0)
    for i, name in enumerate(cm.rows):
        y0 = top + i * cell_px
        cv2.putText(img, name, (8, y0 + cell_px // 2 + 5), font, scale, (0, 0, 0), thick, cv2.LINE_AA)
        for j in range(n_cols):
            x0 = left + j * cell_px
            level = int(255 - 200 * share[i, j])
            # Correct cells shade blue, confusions red, so a mistake stands out at a glance.
            colour = (255, level, level) if cm.cols[j] == name else (level, level, 255)
            cv2.rectangle(img, (x0, y0), (x0 + cell_px - 1, y0 + cell_px - 1), colour, -1)
            cv2.rectangle(img, (x0, y0), (x0 + cell_px - 1, y0 + cell_px - 1), (200, 200, 200), 1)
            value = int(cm.counts[i, j])
            if value:
                label = str(value)
                ink = (255, 255, 255) if share[i, j] > 0.6 else (0, 0, 0)
                org = (x0 + (cell_px - text_w(label)) // 2, y0 + cell_px // 2 + 5)
                cv2.putText(img, label, org, font, scale, ink, thick, cv2.LINE_AA)
    cv2.putText(img, "true object", (8, top - 8), font, scale, (80, 80, 80), 1, cv2.LINE_AA)
    return img


def write_png(path: str, image: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(path, image):
        raise OSError(f"could not write {path}")
