"""Image processing of raw GelSight Mini frames (pure OpenCV/numpy)."""

from __future__ import annotations

import cv2
import numpy as np


def crop_and_resize(image: np.ndarray, *, border_fraction: float, size_px: tuple[int, int],
                    extra_top_px: int = 0) -> np.ndarray:
    """Removes ``border_fraction`` of the height at top and bottom and of the width at left and
    right (plus ``extra_top_px`` rows at the top), then resizes to ``size_px`` = (width, height).

    The Mini's optics vignette and show the gel's frame at the borders: gsrobotics crops 15 %,
    its older ``gsdevice`` 1/7 plus two rows. Returns a new contiguous BGR uint8 image.
    """
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an H x W x 3 image, got shape {image.shape}")
    if not 0.0 <= border_fraction < 0.5:
        raise ValueError(f"border_fraction must be in [0, 0.5), got {border_fraction}")
    height, width = image.shape[:2]
    dy = round(height * border_fraction)
    dx = round(width * border_fraction)
    top = dy + extra_top_px
    if top >= height - dy or dx >= width - dx:
        raise ValueError(f"cropping {border_fraction} (+{extra_top_px} rows) leaves nothing of a "
                         f"{width}x{height} image")
    cropped = image[top : height - dy, dx : width - dx]
    out = cv2.resize(cropped, size_px, interpolation=cv2.INTER_AREA)
    if out.dtype != np.uint8:
        out = np.clip(out, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(out)
