"""Labelled frames from a data folder, and the missing-trial lines for a person."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np


def folder_triples(
    root: Path,
    names: list[str],
    command: str,
) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """``(label, frame, reference)`` of a data folder; appends each frame's path to names."""
    from bt_gripper.classify.dataset import ImageCache, scan

    samples = scan(root)
    print(f"{command}: {len(samples)} frames in {root}")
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
        print(f"    {name}: {why}")
    if len(items) > limit:
        print(f"    ... {len(items) - limit} more")
