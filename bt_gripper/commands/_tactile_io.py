"""Files of the tactile perception: images, calibration tables, and the configured detector.

The perception package is pure (no I/O); this module reads what it needs from disk: the
``.npz`` colour-to-slope tables that ``calibrate-tactile`` writes, and the contact detector the
``tactile:`` configuration asks for (``method: depth`` loads its ``calibration:``).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import cv2
import numpy as np

from bt_gripper.perception.config import ContactParams
from bt_gripper.perception.contact import ContactDetector
from bt_gripper.perception.depth import DepthCalibration
from bt_gripper.perception.reference import Reference

SCALE_TOLERANCE = 0.01  # a calibration's mm/px may differ from the configured one by this share
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}
_SHIPPED = Path(__file__).resolve().parents[1] / "perception" / "calibrations"
DEFAULT_CALIBRATION = _SHIPPED / "gelsight_mini.npz"
SIM_CALIBRATION = _SHIPPED / "sim_gelsight.npz"
# The shipped tables by name: the real GelSight Mini's, and the simulated sensor's (whose
# lights shade slopes differently: each reads the other's frames wrong).
SHIPPED_CALIBRATIONS = {"default": DEFAULT_CALIBRATION, "sim": SIM_CALIBRATION}


def calibration_path(name: str) -> Path:
    """The file of a ``calibration:`` value (``default``: the shipped GelSight Mini table;
    ``sim``: the simulated sensor's; anything else: a path)."""
    return SHIPPED_CALIBRATIONS.get(name, Path(name))


def read_calibration(name: str) -> DepthCalibration:
    """The calibration at ``name``; ValueError (with the path) if it cannot be read."""
    path = calibration_path(name)
    if not path.is_file():
        raise ValueError(f"{path}: no such calibration file (make one with calibrate-tactile, "
                         "or use a shipped one: 'default' for the GelSight Mini, 'sim' in the sim)")
    not_npz = "not the .npz archive calibrate-tactile writes"
    try:
        # allow_pickle stays off: a calibration holds arrays only, and a pickle can run code.
        loaded = np.load(path, allow_pickle=False)
    except (ValueError, zipfile.BadZipFile, EOFError) as exc:  # not .npy/.npz, or cut short
        raise ValueError(f"{path}: not a readable tactile calibration ({not_npz})") from exc
    except OSError as exc:
        raise ValueError(f"{path}: not a readable tactile calibration ({exc})") from exc
    if not isinstance(loaded, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: not a readable tactile calibration ({not_npz})")
    try:
        with loaded as data:
            return DepthCalibration.from_arrays({k: data[k] for k in data.files})
    except (ValueError, KeyError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: not a readable tactile calibration ({exc})") from exc


def check_calibration(name: str, mm_per_px: float) -> DepthCalibration:
    """The calibration at ``name`` if it was made at ``mm_per_px``; ValueError (with the path)
    if it cannot be read or was made at another scale."""
    calibration = read_calibration(name)
    # The table's slopes were paired with a sphere drawn at the calibration's scale.
    if abs(calibration.mm_per_px / mm_per_px - 1.0) > SCALE_TOLERANCE:
        raise ValueError(f"{calibration_path(name)}: made at {calibration.mm_per_px:g} mm/px, but "
                         f"tactile.mm_per_px is {mm_per_px:g}: calibrate again at this scale "
                         "(docs/tactile.md)")
    return calibration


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
        calibration = check_calibration(params.calibration, mm_per_px)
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
