"""Labelled frames from a data folder, and the missing-trial lines for a person."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from bt_gripper.inputs import printable

if TYPE_CHECKING:
    from bt_gripper.classify.dataset import Sample


def folder_triples(
    root: Path,
    names: list[str],
    command: str,
) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """``(label, frame, reference)`` of a data folder, read one frame at a time; appends each
    frame's path to names. The folder is scanned now (DatasetError if it does not follow the
    layout), the frames are read as the result is iterated."""
    from bt_gripper.classify.dataset import scan

    samples = scan(root)
    print(f"{command}: {len(samples)} frames in {printable(str(root))}")
    return _read(samples, names)


def _read(samples: list[Sample], names: list[str]) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    from bt_gripper.classify.dataset import ImageCache

    cache = ImageCache()
    for sample in samples:
        names.append(str(sample.frame_path))
        frame, reference = cache.load(sample)
        yield sample.label, frame, reference


def print_missing(missing: Iterable[tuple[str, str]], limit: int = 10) -> None:
    """The trials that gave no frame, for a person."""
    items = list(missing)
    if not items:
        return
    print(f"  {len(items)} trial(s) did not hold the object up to classify (no frame):")
    for name, why in items[:limit]:
        print(f"    {printable(name)}: {printable(why, 300)}")
    if len(items) > limit:
        print(f"    ... {len(items) - limit} more")
