"""Files of the tactile perception: images, calibration tables, and the configured detector.

The perception package is pure (no I/O); this module reads what it needs from disk: the
``.npz`` colour-to-slope tables that ``calibrate-tactile`` writes, what a ``calibration:`` name
means (:func:`calibration_path`: the shipped tables by name, else a path), and the contact
detector the ``tactile:`` configuration asks for (``method: depth`` loads its ``calibration:``).
Below the skills, the commands and the monitor, which all measure contact the same way.

A calibration is checked for what it *means* as well as for its form, when it is written
(:func:`write_calibration`) and when it is loaded (:func:`check_calibration`, which the
configuration check calls): a table that maps every colour change to one slope, slopes no gel
has, or a slope gain that is huge, near zero or not finite would blind the depth detector, so
that a grasp never sees contact.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from bt_gripper import inputs
from bt_gripper.classify.dataset import read_frame
from bt_gripper.errors import InputError
from bt_gripper.perception.config import ContactParams
from bt_gripper.perception.contact import ContactDetector
from bt_gripper.perception.depth import GAIN_TERMS, DepthCalibration
from bt_gripper.perception.reference import Reference

SCALE_TOLERANCE = 0.01  # a calibration's mm/px may differ from the configured one by this share
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}
_SHIPPED = Path(__file__).resolve().parent / "perception" / "calibrations"
DEFAULT_CALIBRATION = _SHIPPED / "gelsight_mini.npz"
SIM_CALIBRATION = _SHIPPED / "sim_gelsight.npz"
# The shipped tables by name: the real GelSight Mini's, and the simulated sensor's (whose
# lights shade slopes differently: each reads the other's frames wrong).
SHIPPED_CALIBRATIONS = {"default": DEFAULT_CALIBRATION, "sim": SIM_CALIBRATION}

# What a calibration may hold to mean something (the shipped tables: slopes up to 1.03, a
# spread of 0.8 or more, slope gains 0.82 to 1.48, coefficients below 2).
_ARRAYS = ("version", "table", "bin_grey", "range_grey", "mm_per_px", "ball_diameter_mm", "presses",
           "gain_coef", "gain_range")
_INTEGERS = ("version", "presses")
_MAX_SLOPE = 10.0  # a gel surface steeper than 84 degrees: no press makes one
_MIN_SLOPE_SPREAD = 1e-3  # slopes that differ less over every colour change: one slope for all
_MAX_BINS = 256  # the lookup's index is 8 bits
_GAIN_LIMITS = (0.1, 10.0)  # the LEDs light the rim less, but not ten times less (or more)
_MAX_GAIN_COEF = 50.0


def error_at(path: Path | str, message: str) -> InputError:
    """An InputError at a file, its name with control characters escaped (one line, always)."""
    return InputError.at(inputs.printable(str(path), 1000), message)


# -- images (read with bt_gripper.classify.dataset.read_frame) ----------------------------------
def image_files(path: Path) -> list[Path]:
    """``path`` itself, or the images in the folder ``path`` (sorted); InputError if none."""
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not found:
            raise error_at(path, f"no images in this folder ({', '.join(sorted(IMAGE_SUFFIXES))})")
        return found
    return [path]


def check_size(path: Path, reference: Reference, size_wh: tuple[int, int] | None = None) -> None:
    """InputError at ``path`` unless the image there (of ``size_wh``, or as its header says)
    fits the reference."""
    if size_wh is None:
        try:
            size_wh = inputs.image_size(path)
        except InputError as exc:  # its place with control characters escaped
            raise error_at(path, exc.diagnostics[0].message) from None
    height, width = reference.shape[:2]
    if size_wh != (width, height):
        raise error_at(path, f"size {size_wh[0]}x{size_wh[1]} differs from the reference's {width}x{height}")


def read_reference(paths: Sequence[Path]) -> Reference:
    """The average of the no-contact frames at ``paths``, read one at a time (at most
    ``inputs.presses`` of them)."""
    inputs.check_count(len(paths), "presses", "reference images", "--reference")
    total: np.ndarray | None = None
    for path in paths:
        frame = read_frame(path, what="reference image")
        if total is None:
            total = np.zeros(frame.shape, np.float32)
        elif frame.shape != total.shape:
            raise error_at(path, f"size {frame.shape[1]}x{frame.shape[0]} differs from the other "
                                 f"reference images' {total.shape[1]}x{total.shape[0]}")
        cv2.accumulate(frame, total)
    if total is None:
        raise InputError.at("--reference", "no reference images")
    total /= np.float32(len(paths))
    total.setflags(write=False)
    return Reference(total, len(paths))


# -- calibrations -------------------------------------------------------------------------------
def calibration_path(name: str) -> Path:
    """The file of a ``calibration:`` value (``default``: the shipped GelSight Mini table;
    ``sim``: the simulated sensor's; anything else: a path)."""
    return SHIPPED_CALIBRATIONS.get(name, Path(name))


def _form_problem(data: Mapping[str, np.ndarray]) -> str | None:
    """What is wrong with the kinds and shapes of a calibration's arrays (before they are used)."""
    for name, array in data.items():
        kinds, want = ("iu", "integers") if name in _INTEGERS else ("iuf", "numbers")
        if name == "table":
            kinds, want = "f", "float16, float32 or float64 slopes"
        if array.dtype.kind not in kinds:
            return f"{name}: expected {want}, got {array.dtype} values"
        if array.dtype.kind == "f" and not np.isfinite(array).all():
            return f"{name}: holds values that are not finite (NaN or inf)"
    for name, shape in (("gain_coef", (GAIN_TERMS,)), ("gain_range", (2,))):
        if name in data and data[name].shape != shape:
            return f"{name}: expected shape {shape}, got {data[name].shape}"
    for name, array in data.items():
        if name not in ("table", "gain_coef", "gain_range") and array.shape != ():
            return f"{name}: expected one number, got an array of shape {array.shape}"
    diameter = data.get("ball_diameter_mm")
    if diameter is not None and not float(diameter) > 0:
        return f"ball_diameter_mm: expected a value > 0, got {float(diameter):g}"
    return None


def calibration_problem(calibration: DepthCalibration) -> str | None:
    """Why ``calibration`` would blind the depth detector, or None if it can work."""
    if not 2 <= calibration.bins <= _MAX_BINS:
        return (f"bin_grey {calibration.bin_grey:g} and range_grey {calibration.range_grey:g} give "
                f"{calibration.bins} bins per colour; expected 2 to {_MAX_BINS}")
    if calibration.presses < 0:
        return f"presses: expected a count >= 0, got {calibration.presses}"
    slopes = calibration.table.reshape(-1, 2)
    steepest = float(np.abs(slopes).max())
    if steepest > _MAX_SLOPE:
        return (f"the table holds slopes up to {steepest:.3g}; a pressed gel is never steeper than "
                f"{_MAX_SLOPE:g}")
    spread = float(np.ptp(slopes, axis=0).max())
    if spread < _MIN_SLOPE_SPREAD:
        gx, gy = (float(v) for v in slopes[0])
        return (f"the table maps every colour change to the same slope ({gx:.3g}, {gy:.3g}): the "
                "depth detector would never see contact")
    coef = np.asarray(calibration.gain_coef, np.float64)
    if not np.isfinite(coef).all() or float(np.abs(coef).max()) > _MAX_GAIN_COEF:
        return (f"the slope gain's coefficients {coef.tolist()} are not finite numbers within "
                f"+-{_MAX_GAIN_COEF:g}")
    low, high = calibration.gain_range
    lo, hi = _GAIN_LIMITS
    if not (math.isfinite(low) and math.isfinite(high) and lo <= low <= high <= hi):
        return (f"the slope gain ranges {low:.3g}..{high:.3g}; a sensor's lies within {lo:g}..{hi:g} "
                "(the shipped tables: 0.82..1.48)")
    return None


#: Calibrations read, by (resolved path, modification time, size): the configuration check and
#: every skill start that measures by depth share one read of a file (a changed file is read again).
_READ: dict[tuple[str, int, int], DepthCalibration] = {}


def read_calibration(name: str) -> DepthCalibration:
    """The calibration at ``name``, checked for form and meaning; ValueError (with the path) if
    it cannot be read or could not work. Its arrays' sizes are checked before they are inflated
    (``inputs.array_mib``), and pickles are never loaded (they can run code). A file is read once
    per version (the table is read-only)."""
    path = calibration_path(name)
    if not path.exists():
        raise ValueError(f"{path}: no such calibration file (make one with calibrate-tactile, "
                         "or use a shipped one: 'default' for the GelSight Mini, 'sim' in the sim)")
    if not path.is_file():  # a folder, a device: nothing calibrate-tactile writes
        kind = "a folder" if path.is_dir() else "not a regular file"
        raise ValueError(f"{path}: not a readable tactile calibration (it is {kind})")
    stat = path.stat()
    key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    if key not in _READ:
        _READ[key] = _read_calibration(path)
    return _READ[key]


def _read_calibration(path: Path) -> DepthCalibration:
    try:
        data = inputs.npz_arrays(path, _ARRAYS, what="calibration")
    except InputError as exc:
        reason = exc.diagnostics[0].message
        if "not an .npz archive" in reason:
            reason = f"not the .npz archive calibrate-tactile writes: {reason}"
        raise ValueError(f"{path}: not a readable tactile calibration ({reason})") from None
    problem = _form_problem(data)
    if problem is not None:
        raise ValueError(f"{path}: not a readable tactile calibration ({problem})")
    try:
        calibration = DepthCalibration.from_arrays(data)
    except (ValueError, KeyError, OverflowError) as exc:
        raise ValueError(f"{path}: not a readable tactile calibration ({exc})") from None
    problem = calibration_problem(calibration)
    if problem is not None:
        raise ValueError(f"{path}: not a usable tactile calibration: {problem}; make it again with "
                         "calibrate-tactile (docs/tactile.md)")
    calibration.table.setflags(write=False)
    return calibration


def check_calibration(name: str, mm_per_px: float) -> DepthCalibration:
    """The calibration at ``name`` if it can work and was made at ``mm_per_px``; ValueError (with
    the path) if it cannot be read, would blind the detector or was made at another scale."""
    calibration = read_calibration(name)
    # The table's slopes were paired with a sphere drawn at the calibration's scale.
    if abs(calibration.mm_per_px / mm_per_px - 1.0) > SCALE_TOLERANCE:
        raise ValueError(f"{calibration_path(name)}: made at {calibration.mm_per_px:g} mm/px, but "
                         f"tactile.mm_per_px is {mm_per_px:g}: calibrate again at this scale "
                         "(docs/tactile.md)")
    return calibration


def write_calibration(path: Path, calibration: DepthCalibration) -> None:
    """Save a calibration (the table as float16: half the size, far below its own error), or,
    if what would be saved could not work, raise InputError at ``path`` and write nothing."""
    arrays = calibration.arrays()
    with np.errstate(over="ignore"):  # slopes beyond float16 become inf: refused just below
        arrays["table"] = arrays["table"].astype(np.float16)
    problem = _form_problem(arrays)
    if problem is None:
        problem = calibration_problem(DepthCalibration.from_arrays(arrays))
    if problem is not None:
        raise error_at(path, f"the fitted calibration could not work: {problem}; nothing written "
                             "(check the presses, --diameter-mm and --shrink-px)")
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    inputs.write_output(path, buffer.getvalue(), "calibration")


def contact_detector(reference: Reference, params: ContactParams, *, mm_per_px: float) -> ContactDetector:
    """The detector of ``params`` (loading the calibration of ``method: depth``)."""
    calibration = None
    if params.method == "depth" and params.calibration:
        calibration = check_calibration(params.calibration, mm_per_px)
    return ContactDetector(reference, params, mm_per_px=mm_per_px, calibration=calibration)
