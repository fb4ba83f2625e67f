"""Labelled frames from a data folder or from recorded runs, and the missing-trial lines for a person."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from bt_gripper.inputs import printable

if TYPE_CHECKING:
    from bt_gripper.classify.dataset import Sample
    from bt_gripper.engine.records import RunRecord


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


KEPT_FRAMES = "tactile"  # skills.classify's KEPT_FRAMES: where a run record keeps its frames


def run_triples(
    folders: list[Path],
    names: list[str],
    command: str,
) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """``(label, frame, reference)`` of the frames that recorded runs kept (``tactile/`` in each
    run folder, with ``skills.classify.keep_frames``), labelled by the run's object; appends
    each frame's path to names. Every folder is checked now (an InputError naming it), the
    frames are read as the result is iterated."""
    samples = run_samples(folders)
    print(f"{command}: {len(samples)} kept frames in {len(folders)} run folder(s)")
    return _read(samples, names)


def run_samples(folders: list[Path]) -> list[Sample]:
    """The kept frames of each run folder, labelled by :func:`run_label`.

    Raises:
        InputError: a folder is no run record, its object is unknown, a frame has no
            reference, or no folder kept any frame.
    """
    from bt_gripper import inputs
    from bt_gripper.classify.dataset import IMAGE_SUFFIXES, DatasetError, Sample
    from bt_gripper.engine.records import read_record
    from bt_gripper.errors import InputError

    inputs.check_count(len(folders), "trials", "run folders", "--from-runs")
    samples: list[Sample] = []
    without: list[Path] = []
    for folder in folders:
        record = read_record(folder)  # InputError unless a run record
        kept = folder / KEPT_FRAMES
        if not kept.is_dir():
            without.append(folder)
            continue
        label = run_label(record)
        try:
            frames = sorted(p for p in inputs.real_files(kept) if p.suffix.lower() in IMAGE_SUFFIXES
                            and not p.stem.endswith(".reference"))
        except InputError as exc:
            raise DatasetError.from_input(exc) from None
        for frame in frames:
            reference = frame.with_name(f"{frame.stem}.reference{frame.suffix}")
            if not reference.is_file():
                raise InputError.at(str(frame), f"no reference beside it ({reference.name})")
            samples.append(Sample(label, frame, reference))
    if not samples:
        raise InputError.at(str(folders[0]), f"no run kept a tactile frame ({KEPT_FRAMES}/*.png): run the "
                                             "trees with --set skills.classify.keep_frames=true")
    for folder in without:
        print(f"{printable(str(folder))}: warning: no kept frames ({KEPT_FRAMES}/ is missing: run with "
              "--set skills.classify.keep_frames=true); skipped", file=sys.stderr)
    return samples


def run_label(record: RunRecord) -> str:
    """The object a run held: the simulated object its configuration names, or, for a trial of
    a ``trials`` report on the real cell, the object the operator was asked to put there and
    confirmed holding (``trials.jsonl`` of the report). InputError when neither says."""
    from bt_gripper.errors import InputError

    name = record.object_name
    if name:
        return name
    answer = _operator_answer(record.folder)
    if answer is None:
        raise InputError.at(str(record.folder), "which object this run held is not recorded (not a simulated "
                                                "run, not a trial of a trials report on the real cell)")
    return answer


def _operator_answer(folder: Path) -> str | None:
    """The object of the trial whose record is ``folder`` (``REPORT/records/TREE/OBJECT-NNN``),
    if the operator answered that it was held; None otherwise."""
    from bt_gripper import inputs

    report = folder.parent.parent.parent
    if not (report / "trials.jsonl").is_file():
        return None
    obj, _, index = folder.name.rpartition("-")
    for row in inputs.read_jsonl(report / "trials.jsonl", what="trials report").items:
        operator = row.get("operator")
        if (row.get("tree") == folder.parent.name and row.get("object") == obj
                and str(row.get("index")).zfill(3) == index and isinstance(operator, dict)
                and operator.get("held") is True and isinstance(obj, str) and obj):
            return obj
    return None
