"""The gs_sdk-style contact mask: a baseline to compare :mod:`bt_gripper.perception.contact` with.

gs_sdk (joehjhuang/gs_sdk, ``gs_reconstruct.py``, "standard" mode) marks contact where the
Euclidean colour distance to the background exceeds 15 grey levels, then dilates 7x7 and erodes
15x15; it also requires a calibrated height of 0.2 mm, which needs the per-sensor network and is
left out here. Float arithmetic as in the original.
"""

from __future__ import annotations

import cv2
import numpy as np

from .reference import Reference, check_frame


def colour_distance_mask(frame: np.ndarray, reference: Reference, *,
                         threshold_grey: float = 15.0, dilate_px: int = 7,
                         erode_px: int = 15) -> np.ndarray:
    """uint8 HxW mask, 255 where ``||frame - reference||_2 > threshold`` after the morphology."""
    check_frame(frame, "frame", reference.shape)
    diff = frame.astype(np.float32) - reference.mean_bgr
    distance = np.sqrt(np.sum(diff * diff, axis=2))
    mask = (distance > threshold_grey).astype(np.uint8) * 255
    mask = cv2.dilate(mask, np.ones((dilate_px, dilate_px), np.uint8))
    return cv2.erode(mask, np.ones((erode_px, erode_px), np.uint8))
