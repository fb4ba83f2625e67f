"""Files of the tactile perception: images, calibration tables, and the configured detector.

The perception package is pure (no I/O); this module reads what it needs from disk: the
``.npz`` colour-to-slope tables that ``calibrate-tactile`` writes, and the contact detector the
``tactile:`` configuration asks for (``method: depth`` loads its ``calibration:``).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from bt_gripper.perception.config import ContactParams
from bt_gripper.perception.contact import ContactDetector
from bt_gripper.perception.depth import DepthCalibration
from bt_gripper.perception.reference import Reference

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}
DEFAULT_CALIBRATION = (Path(__file__).resolve().parents[1] / "perception" / "calibrations"
                       / "gelsight_mini.npz")


def calibration_path(name: str) -> Path:
    """The file of a ``calibration:`` value (``default`` is the shipped GelSight Mini table)."""
    return DEFAULT_CALIBRATION if name == "default" else Path(name)


def read_calibration(name: str) -> DepthCalibration:
    """The calibration at ``name``; ValueError (with the path) if it cannot be read."""
    path = calibration_path(name)
    try:
        with np.load(path) as data:
            return DepthCalibration.from_arrays({k: data[k] for k in data.files})
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{path}: not a readable tactile calibration ({exc})") from exc


def write_calibration(path: Path, calibration: DepthCalibration) -> None:
    """Save a calibration (the table as float16: half the size, far below its own error)."""
    arrays = calibration.arrays()
    arrays["table"] = arrays["table"].astype(np.float16)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as handle:
        np.savez_compressed(handle, **arrays)


def contact_detector(reference: Reference, params: ContactParams, *, mm_per_px: float) -> ContactDetector:
    """The detector of ``params`` (loading the calibration of ``method: depth``)."""
    calibration = None
    if params.method == "depth" and params.calibration:
        calibration = read_calibration(params.calibration)
    return ContactDetector(reference, params, mm_per_px=mm_per_px, calibration=calibration)


def read_image(path: Path) -> np.ndarray:
    """A BGR uint8 image; ValueError naming the file if it is missing or unreadable."""
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f"{path}: not an image OpenCV can read")
    return image


def image_files(path: Path) -> list[Path]:
    """``path`` itself, or the images in the folder ``path`` (sorted); ValueError if none."""
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not found:
            raise ValueError(f"{path}: no images in this folder")
        return found
    return [path]
