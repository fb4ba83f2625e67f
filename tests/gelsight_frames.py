"""The real GelSight Mini frames the tests read (tests/data/real_gelsight, see its SOURCES.md)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from bt_gripper.perception.config import ContactParams

DATA = Path(__file__).parent / "data" / "real_gelsight"
MM_PER_PX = 0.0634  # the GelSight Mini at 320x240
DEPTH = ContactParams(method="depth", calibration="default")


def read(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert image is not None, path
    return image


def ball_radius_mm(path: Path) -> float:
    """The ball's radius from a press's file name (``ball_6.310mm_NN.png``)."""
    return float(path.stem.split("_")[1].removesuffix("mm")) / 2.0
