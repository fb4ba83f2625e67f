"""Where GelSight frames come from: a V4L2 device (by-id name, path or index), a video file, or
a folder of images (recorded sessions), or an MJPEG stream over HTTP (a network camera, or the
emulated cell's GelSight on loopback). All are read through the VideoCapture API."""

from __future__ import annotations

import glob
import logging
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

BY_ID_DIR = "/dev/v4l/by-id"
SYSFS_DIR = "/sys/class/video4linux"
STREAM_SCHEMES = ("http://", "https://")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
MIN_FRAME_SIDE_PX = 8  # the crop of the borders and the tactile detectors need a few pixels
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ResolvedSource:
    """``kind`` is "device" (live camera), "stream" (live, over HTTP), "file" (video file) or
    "folder" (images)."""

    kind: str
    target: str | int

    @property
    def is_recording(self) -> bool:
        """True for files and folders (replayed at the nominal frame rate)."""
        return self.kind not in ("device", "stream")


class SourceNotFoundError(LookupError):
    """No video device, file or folder matches the configured source."""


def resolve_source(source: str | int, *, by_id_dir: str = BY_ID_DIR,
                   sysfs_dir: str = SYSFS_DIR) -> ResolvedSource:
    """Finds the capture node or recording for ``source``.

    An int is a device index; an http:// or https:// URL a live MJPEG stream; a path to a
    directory is an image folder; a path to a regular file a video file; a ``/dev/...`` path
    a device. Any other string is matched against the names in ``/dev/v4l/by-id``: each Mini
    creates two nodes (capture and UVC metadata), and only the ``-video-index0`` one streams,
    so that one is chosen; a ``/dev/videoN`` that is a metadata node (sysfs ``index`` != 0) is
    replaced by its device's capture node.
    """
    if isinstance(source, int):
        return ResolvedSource("device", source)
    if source.startswith(STREAM_SCHEMES):
        return ResolvedSource("stream", source)
    path = Path(source)
    if source.startswith("/dev/"):
        return ResolvedSource("device", str(_capture_node(path, Path(sysfs_dir))))
    if path.is_dir():
        return ResolvedSource("folder", str(path))
    if path.is_file():
        return ResolvedSource("file", str(path))
    if os.sep in source:
        raise SourceNotFoundError(f"{source}: no such file, folder or device")
    names = sorted(glob.glob(os.path.join(by_id_dir, "*")))
    matches = [n for n in names if source in os.path.basename(n)]
    if not matches:
        listing = ", ".join(os.path.basename(n) for n in names) or "none"
        raise SourceNotFoundError(f"no video device in {by_id_dir} matches {source!r} "
                                  f"(available: {listing})")
    capture = [m for m in matches if m.endswith("-video-index0")]
    return ResolvedSource("device", capture[0] if capture else matches[0])


def _capture_node(path: Path, sysfs_dir: Path = Path(SYSFS_DIR)) -> Path:
    name = path.name
    if name.endswith("-video-index1"):
        sibling = path.with_name(name[: -len("index1")] + "index0")
        if sibling.exists():
            return sibling
    if re.fullmatch(r"video\d+", name) and _node_index(sysfs_dir / name) not in (None, "0"):
        device = (sysfs_dir / name / "device").resolve()
        for other in sorted(sysfs_dir.glob("video*")):
            if (other / "device").resolve() == device and _node_index(other) == "0":
                return path.with_name(other.name)
    return path


def _node_index(node: Path) -> str | None:
    try:
        return (node / "index").read_text().strip()
    except OSError:
        return None


class ImageFolderCapture:
    """A folder of images (sorted by name) behind the subset of cv2.VideoCapture we use."""

    def __init__(self, folder: str) -> None:
        self._files = sorted(p for p in Path(folder).iterdir()
                             if p.suffix.lower() in IMAGE_SUFFIXES)
        self._index = 0

    def isOpened(self) -> bool:  # noqa: N802 - VideoCapture's name
        """True if the folder holds at least one image."""
        return bool(self._files)

    def read(self) -> tuple[bool, np.ndarray | None]:
        """The next image as BGR, or ``(False, None)`` at the end. An image that cannot be read
        (damaged, too small, or above ``inputs.image_pixels``: its header is read before it is
        decoded) is skipped with a warning, as a camera drops a bad frame."""
        from bt_gripper.errors import InputError
        from bt_gripper.inputs import read_image

        while self._index < len(self._files):
            path = self._files[self._index]
            self._index += 1
            try:
                return True, read_image(path, cv2.IMREAD_COLOR, what="recorded frame",
                                        min_side_px=MIN_FRAME_SIDE_PX)
            except InputError as exc:
                log.warning("%s; skipped", exc)
        return False, None

    def set(self, prop: int, value: float) -> bool:
        """Supports rewinding (CAP_PROP_POS_FRAMES)."""
        if prop == cv2.CAP_PROP_POS_FRAMES:
            self._index = int(value)
            return True
        return False

    def get(self, prop: int) -> float:
        """Only the frame count is known."""
        return float(len(self._files)) if prop == cv2.CAP_PROP_FRAME_COUNT else 0.0

    def release(self) -> None:
        """Nothing to release."""


def open_capture(resolved: ResolvedSource, *, width_px: int | None = None,
                 height_px: int | None = None, fourcc: str | None = None) -> Any:
    """Opens the source; the caller checks ``isOpened()``."""
    if resolved.kind == "folder":
        return ImageFolderCapture(str(resolved.target))
    if resolved.kind == "file":
        return cv2.VideoCapture(str(resolved.target))
    if resolved.kind == "stream":
        return cv2.VideoCapture(str(resolved.target), cv2.CAP_FFMPEG)
    capture = cv2.VideoCapture(resolved.target, cv2.CAP_V4L2)
    if fourcc:
        capture.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*fourcc))
    # The Mini ignores these (it only streams 3280x2464) but other UVC cameras honour them.
    if width_px:
        capture.set(cv2.CAP_PROP_FRAME_WIDTH, width_px)
    if height_px:
        capture.set(cv2.CAP_PROP_FRAME_HEIGHT, height_px)
    return capture
