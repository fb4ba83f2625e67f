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
