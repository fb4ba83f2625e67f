"""Folders of labelled tactile images: the layout, reading it, and writing samples into it.

Layout (the same for rendered and for real GelSight Mini frames)::

    DIR/
      reference.png              optional: the no-contact frame for every image below
      almond/                    one folder per label (the folder name is the label)
        reference.png            optional: the no-contact frame for this label's images
        0001.png                 a frame with the object held against the gel
        0002.png
        0002.reference.png       optional: the no-contact frame of 0002.png alone
        session_3/               optional sub-folders (e.g. one per session), any depth
          reference.png
          0001.jpg
      golf_ball/
        ...

Frames are PNG or JPEG (``.png``, ``.jpg``, ``.jpeg``), colour BGR as OpenCV reads them, any
size (features are computed at 320x240). The reference of a frame ``X.png`` is ``X.reference.png``
(or ``.jpg``) beside it if present, else the nearest ``reference.png`` (or ``.jpg``) in its
folder or a folder above it, up to ``DIR``. Files named ``reference.*`` or ``*.reference.*``
are references, never frames; hidden files and folders (``.name``) are ignored.

On the real cell a session is saved with the ``classify`` skill's ``save_dir`` parameter (each
classified frame with the reference of that grasp, under the label given by ``save_label``),
or by hand: capture one frame with nothing touching the gel as ``reference.png`` and then one
frame per grasp, e.g. with the GelSight SDK's viewer, into the label's folder.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
REFERENCE_STEM = "reference"


class DatasetError(ValueError):
    """The folder does not follow the layout (the message names the folder or file)."""


@dataclass(frozen=True)
class Sample:
    """One labelled frame on disk and the reference it is compared with."""

    label: str
    frame_path: Path
    reference_path: Path


def _is_reference(path: Path) -> bool:
    stem = path.stem.lower()
    return stem == REFERENCE_STEM or stem.endswith("." + REFERENCE_STEM)


def _images(folder: Path) -> Iterator[Path]:
    for path in sorted(folder.iterdir()):
        if path.name.startswith("."):
            continue
        if path.is_dir():
            yield from _images(path)
        elif path.suffix.lower() in IMAGE_SUFFIXES and not _is_reference(path):
            yield path


def _reference_for(frame: Path, root: Path) -> Path | None:
    for suffix in IMAGE_SUFFIXES:
        own = frame.with_name(f"{frame.stem}.{REFERENCE_STEM}{suffix}")
        if own.is_file():
            return own
    folder = frame.parent
    while True:
        for suffix in IMAGE_SUFFIXES:
            shared = folder / f"{REFERENCE_STEM}{suffix}"
            if shared.is_file():
                return shared
        if folder == root or folder.parent == folder:
            return None
        folder = folder.parent


def scan(root: str | Path) -> list[Sample]:
    """Every labelled frame under ``root`` (sorted by label, then path).

    Raises:
        DatasetError: ``root`` is not a folder, has no label folders, a label folder has no
            frames, or a frame has no reference.
    """
    base = Path(root)
    if not base.is_dir():
        raise DatasetError(f"{base}: not a folder (expected one sub-folder per label)")
    labels = [p for p in sorted(base.iterdir()) if p.is_dir() and not p.name.startswith(".")]
    if not labels:
        raise DatasetError(
            f"{base}: no label folders (expected one sub-folder per label, e.g. {base / 'almond'})"
        )
    samples: list[Sample] = []
    for folder in labels:
        frames = list(_images(folder))
        if not frames:
            raise DatasetError(f"{folder}: no frames (.png, .jpg or .jpeg other than reference.*)")
        for frame in frames:
            ref = _reference_for(frame, base)
            if ref is None:
                raise DatasetError(
                    f"{frame}: no reference image: put a no-contact frame as "
                    f"{frame.parent / 'reference.png'} (or in a folder above, up to {base})"
                )
            samples.append(Sample(folder.name, frame, ref))
    return samples


def read_image(path: str | Path) -> np.ndarray:
    """A BGR uint8 image from disk; DatasetError if it cannot be read."""
    p = Path(path)
    data = np.fromfile(p, np.uint8) if p.is_file() else None
    image = cv2.imdecode(data, cv2.IMREAD_COLOR) if data is not None and data.size else None
    if image is None:
        raise DatasetError(f"{p}: cannot read the image (missing, empty or not PNG/JPEG)")
    return image


class ImageCache:
    """Reads frames and references, keeping references (shared by many frames) in memory."""

    def __init__(self) -> None:
        self._references: dict[Path, np.ndarray] = {}

    def load(self, sample: Sample) -> tuple[np.ndarray, np.ndarray]:
        ref = self._references.get(sample.reference_path)
        if ref is None:
            ref = self._references[sample.reference_path] = read_image(sample.reference_path)
        return read_image(sample.frame_path), ref


def write_image(path: str | Path, image: np.ndarray) -> None:
    """Writes a BGR image (uint8, or float rounded to uint8) as PNG or JPEG by its suffix."""
    p = Path(path)
    if image.dtype != np.uint8:
        image = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    ok, data = cv2.imencode(p.suffix.lower() or ".png", image)
    if not ok:
        raise DatasetError(f"{p}: cannot encode the image")
    p.parent.mkdir(parents=True, exist_ok=True)
    data.tofile(p)


def save_sample(root: str | Path, label: str, name: str, frame: np.ndarray, reference: np.ndarray) -> Path:
    """Writes ``root/label/name.png`` and its own ``name.reference.png``; returns the frame's path."""
    if not label or "/" in label or "\\" in label or label.startswith("."):
        raise DatasetError(f"label {label!r}: expected a plain folder name")
    folder = Path(root) / label
    frame_path = folder / f"{name}.png"
    write_image(frame_path, frame)
    write_image(folder / f"{name}.{REFERENCE_STEM}.png", reference)
    return frame_path
