"""Recorded GelSight frames as a camera source: write frames to an MJPG video or an image folder.

The camera driver replays either through the same ``VideoCapture.read()`` path it uses for the
live Mini (UVC MJPG, decoded to BGR), so a recording is a faithful stand-in for the device.
:func:`synthetic_frames` makes frames shaped like the Mini's raw output: a dark border (the
part the driver must crop away) around a lit, textured gel with a frame counter in it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import cv2
import numpy as np

MINI_RAW_SIZE_PX = (3280, 2464)  # (width, height) of the Mini's only MJPG mode


def synthetic_frames(count: int, *, size_px: tuple[int, int] = (820, 616),
                     border_fraction: float = 0.15, seed: int = 0) -> list[np.ndarray]:
    """``count`` BGR frames of ``size_px``: border pixels are 0, the gel area is bright."""
    rng = np.random.default_rng(seed)
    width, height = size_px
    dy, dx = round(height * border_fraction), round(width * border_fraction)
    yy, xx = np.mgrid[0:height, 0:width]
    base = np.stack([100 + 80 * xx / width, 120 + 60 * yy / height,
                     np.full((height, width), 140.0)], axis=-1)
    frames = []
    for index in range(count):
        noisy = base + rng.normal(0.0, 2.0, base.shape)
        frame = np.clip(noisy, 30, 255).astype(np.uint8)
        frame[:dy], frame[height - dy :], frame[:, :dx], frame[:, width - dx :] = 0, 0, 0, 0
        cv2.putText(frame, str(index), (width // 2 - 40, height // 2), cv2.FONT_HERSHEY_SIMPLEX,
                    2.0, (255, 255, 255), 4)
        frames.append(frame)
    return frames


def write_video(path: str | Path, frames: Sequence[np.ndarray], fps: float = 25.0) -> Path:
    """Writes ``frames`` as an MJPG ``.avi`` (the Mini's own encoding); returns the path."""
    path = Path(path)
    height, width = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (width, height))
    if not writer.isOpened():
        raise OSError(f"OpenCV cannot write MJPG video {path}")
    try:
        for frame in frames:
            writer.write(frame)
    finally:
        writer.release()
    return path


def write_image_folder(folder: str | Path, frames: Iterable[np.ndarray]) -> Path:
    """Writes ``frames`` as numbered PNGs into ``folder`` (created); returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for index, frame in enumerate(frames):
        if not cv2.imwrite(str(folder / f"frame_{index:06d}.png"), frame):
            raise OSError(f"cannot write {folder / f'frame_{index:06d}.png'}")
    return folder
