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
are references, never frames; hidden files and folders (``.name``) are ignored. A symbolic link
may lead outside the folder, but not back into it (a loop, or a second path to the same frames:
they would count twice, maybe under another label's name).

On the real cell a session is saved with the ``classify`` skill's ``save_dir`` parameter (each
classified frame with the reference of that grasp, under the label given by ``save_label``),
or by hand: capture one frame with nothing touching the gel as ``reference.png`` and then one
frame per grasp, e.g. with the GelSight SDK's viewer, into the label's folder.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from bt_gripper import inputs
from bt_gripper.errors import InputError

from .errors import LocatedError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
REFERENCE_STEM = "reference"
MAX_LABELS = 1000
"""Label folders a data folder may have (as many as a model may have classes)."""
MIN_SIDE_PX = 8
"""The smallest frame side read: the features need 8 px (:func:`~.features.as_bgr_image`); the
contact detector works at half size and below 4 px its drift blocks are empty."""
_CACHED_REFERENCES = 8  # frames sharing a reference come together (sorted by label and folder)


class DatasetError(LocatedError):
    """The folder does not follow the layout: ``DatasetError(folder or file, message)``."""


@dataclass(frozen=True)
class Sample:
    """One labelled frame on disk and the reference it is compared with."""

    label: str
    frame_path: Path
    reference_path: Path


def _is_reference(path: Path) -> bool:
    stem = path.stem.lower()
    return stem == REFERENCE_STEM or stem.endswith("." + REFERENCE_STEM)


def _frames_by_label(base: Path) -> dict[str, list[Path]]:
    """The frames below each label folder of ``base``, one walk of the whole folder, so that a
    symbolic link from one label's folder into another's (or back up) is refused, not counted
    under both labels."""
    frames: dict[str, list[Path]] = {}
    try:
        for path in inputs.real_files(base):
            parts = path.relative_to(base).parts
            if len(parts) < 2 or any(part.startswith(".") for part in parts):
                continue  # the top-level reference, hidden files and folders
            if path.suffix.lower() in IMAGE_SUFFIXES and not _is_reference(path):
                frames.setdefault(parts[0], []).append(path)
    except InputError as exc:
        raise DatasetError.from_input(exc) from None
    return frames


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
    """Every labelled frame under ``root`` (by label, then as the folders are walked: each
    folder's files by name, then its sub-folders).

    Raises:
        DatasetError: ``root`` is not a folder, has no label folders or more than
            :data:`MAX_LABELS`, a label folder has no frames, a frame has no reference, or a
            symbolic link leads back into a folder already read.
    """
    base = Path(root)
    if not base.is_dir():
        raise DatasetError(str(base), "not a folder (expected one sub-folder per label)")
    labels = [p for p in sorted(base.iterdir()) if p.is_dir() and not p.name.startswith(".")]
    if not labels:
        raise DatasetError(str(base), f"no label folders (expected one sub-folder per label, e.g. "
                                      f"{inputs.printable(str(base / 'almond'))})")
    if len(labels) > MAX_LABELS:
        raise DatasetError(str(base), f"{len(labels)} label folders; at most {MAX_LABELS} are read")
    frames = _frames_by_label(base)
    samples: list[Sample] = []
    for folder in labels:
        if not frames.get(folder.name):
            raise DatasetError(str(folder), "no frames (.png, .jpg or .jpeg other than reference.*)")
        for frame in frames[folder.name]:
            ref = _reference_for(frame, base)
            if ref is None:
                raise DatasetError(str(frame), f"no reference image: put a no-contact frame as "
                                               f"{inputs.printable(str(frame.parent / 'reference.png'))} "
                                               f"(or in a folder above, up to {inputs.printable(str(base))})")
            samples.append(Sample(folder.name, frame, ref))
    return samples


def read_frame(path: str | Path, *, what: str = "image") -> np.ndarray:
    """A tactile frame (BGR uint8) through :func:`inputs.read_image`: its header checked before
    decoding (within ``inputs.image_pixels``, at least :data:`MIN_SIDE_PX` a side), a file cut
    short or damaged refused. InputError if it cannot be read."""
    return inputs.read_image(path, cv2.IMREAD_COLOR, what=what, min_side_px=MIN_SIDE_PX)


def read_image(path: str | Path) -> np.ndarray:
    """A frame of a data folder (:func:`read_frame`); DatasetError if it cannot be read."""
    try:
        return read_frame(path)
    except InputError as exc:
        raise DatasetError.from_input(exc) from None


class ImageCache:
    """Reads frames and references, keeping the last few references (shared by many frames) in
    memory."""

    def __init__(self) -> None:
        self._references: OrderedDict[Path, np.ndarray] = OrderedDict()

    def load(self, sample: Sample) -> tuple[np.ndarray, np.ndarray]:
        ref = self._references.get(sample.reference_path)
        if ref is None:
            ref = self._references[sample.reference_path] = read_image(sample.reference_path)
            if len(self._references) > _CACHED_REFERENCES:
                self._references.popitem(last=False)
        self._references.move_to_end(sample.reference_path)
        return read_image(sample.frame_path), ref


def write_image(path: str | Path, image: np.ndarray) -> None:
    """Writes a BGR image (uint8, or float rounded to uint8) as PNG or JPEG by its suffix, its
    folder made if needed; DatasetError naming the path if it cannot be written."""
    p = Path(path)
    if image.dtype != np.uint8:
        image = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    ok, data = cv2.imencode(p.suffix.lower() or ".png", image)
    if not ok:
        raise DatasetError(str(p), "cannot encode the image")
    try:
        inputs.make_folder(p.parent, "folder")
        inputs.write_output(p, data.tobytes(), "image")
    except InputError as exc:
        raise DatasetError.from_input(exc) from None


def save_sample(root: str | Path, label: str, name: str, frame: np.ndarray, reference: np.ndarray) -> Path:
    """Writes ``root/label/name.png`` and its own ``name.reference.png``; returns the frame's path."""
    if (not label or "/" in label or "\\" in label or label.startswith(".")
            or not all(ch.isprintable() for ch in label)):
        raise DatasetError("label", f"{inputs.printable(repr(label))}: expected a plain folder name")
    folder = Path(root) / label
    frame_path = folder / f"{name}.png"
    write_image(frame_path, frame)
    write_image(folder / f"{name}.{REFERENCE_STEM}.png", reference)
    return frame_path
