"""Fitting the colour-to-slope table of a GelSight sensor from presses of a ball (pure).

The standard GelSight calibration: a steel ball of known diameter is pressed into the gel at
many places. Where it touches, the gel takes the ball's shape, so every pixel inside the
contact circle has a known slope: at offset ``(x, y)`` from the circle's centre, on a sphere of
radius R, ``dz/dx = -x / sqrt(R^2 - r^2)`` (z the indentation). Pairing those slopes with the
colour change the pixel shows gives samples of the sensor's colour-to-slope function.

Here every step is automatic:

1. each press's contact circle is found with the default (difference) contact method: its
   centroid and area-equivalent radius; presses whose circle leaves the frame (partly off the
   gel) are skipped; the radius is shrunk by ``shrink_px`` so labels stay on the ball;
2. the colour change inside the circle (markers filled, drift removed, at the detector's
   working size) is paired with the sphere's slopes; pixels far outside the circle are
   samples of zero slope;
3. a k-nearest-neighbour regressor (scikit-learn) is fitted on those samples and tabulated
   onto the table's bins (:class:`~bt_gripper.perception.depth.DepthCalibration`), so that
   run time is one lookup per pixel;
4. the table's scale is corrected once so the reconstructed depth of each press matches the
   spherical cap its circle implies, ``d = R - sqrt(R^2 - a^2)`` (least squares over the
   presses): the Poisson solve spreads the table's slight smoothing into a shallower dome.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from sklearn.neighbors import KNeighborsRegressor

from .config import ContactParams
from .contact import WORK_SCALE, ContactDetector
from .depth import DepthCalibration, DepthReconstructor
from .reference import Reference

BIN_GREY = 4.0
RANGE_GREY = 96.0
_NEIGHBOURS = 12
_BORDER_MARGIN_PX = 4  # a circle this close to the frame's edge is partly off the gel
_FAR_FACTOR = 2.2  # pixels beyond this many radii from the centre are flat gel
_FAR_SAMPLES = 400  # zero-slope samples per press
_MIN_RADIUS_PX = 8


@dataclass(frozen=True)
class PressCircle:
    """A ball press found in a frame: centre and contact radius in px of the full frame."""

    index: int
    center_px: tuple[float, float]
    radius_px: float
    on_gel: bool


@dataclass(frozen=True)
class CalibrationResult:
    """The fitted table and what it was fitted from.

    Attributes:
        calibration: the table.
        circles: every press's circle (``on_gel`` False: skipped).
        depth_ratio: per used press, reconstructed depth over the cap depth, after the
            scale correction (1.0 is perfect).
        scale: the correction applied to the table.
    """

    calibration: DepthCalibration
    circles: tuple[PressCircle, ...]
    depth_ratio: tuple[float, ...]
    scale: float


def find_press(detector: ContactDetector, frame: np.ndarray, index: int = 0) -> PressCircle | None:
    """The largest contact region of ``frame`` as a circle, None without contact."""
    measured = detector.measure(frame)
    if measured.area_px == 0:
        return None
    count, _, stats, centroids = cv2.connectedComponentsWithStats(measured.mask)
    if count < 2:
        return None
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    area = float(stats[best, cv2.CC_STAT_AREA])
    cx, cy = (float(v) for v in centroids[best])
    radius = math.sqrt(area / math.pi)
    h, w = frame.shape[:2]
    on_gel = (radius >= _MIN_RADIUS_PX and cx - radius > _BORDER_MARGIN_PX and cy - radius > _BORDER_MARGIN_PX
              and cx + radius < w - 1 - _BORDER_MARGIN_PX and cy + radius < h - 1 - _BORDER_MARGIN_PX)
    return PressCircle(index, (cx, cy), radius, on_gel)


def fit_calibration(reference: Reference, presses: Sequence[np.ndarray], *, diameter_mm: float,
                    mm_per_px: float, params: ContactParams | None = None,
                    shrink_px: float = 2.0, seed: int = 0) -> CalibrationResult:
    """Fit the colour-to-slope table from ``presses`` of a ball of ``diameter_mm``.

    Raises ValueError when fewer than three presses lie fully on the gel.
    """
    if not diameter_mm > 0:
        raise ValueError(f"diameter_mm: expected a value > 0, got {diameter_mm!r}")
    base = params or ContactParams()
    detector = ContactDetector(reference, ContactParams(**{**base.__dict__, "method": "difference",
                                                           "calibration": None}), mm_per_px=mm_per_px)
    rng = np.random.default_rng(seed)
    radius_ball_px = diameter_mm / 2.0 / mm_per_px / WORK_SCALE  # at the working size
    circles: list[PressCircle] = []
    inputs: list[np.ndarray] = []
    targets: list[np.ndarray] = []
    used: list[tuple[np.ndarray, PressCircle]] = []
    for index, frame in enumerate(presses):
        circle = find_press(detector, frame, index)
        if circle is None:
            continue
        circles.append(circle)
        if not circle.on_gel:
            continue
        diff = detector.difference(frame) * detector.illumination_gain
        h, w = diff.shape[:2]
        ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
        cx, cy = ((c + 0.5) / WORK_SCALE - 0.5 for c in circle.center_px)
        dx, dy = xs - cx, ys - cy
        r2 = dx * dx + dy * dy
        label = (circle.radius_px - shrink_px) / WORK_SCALE
        inside = r2 < label * label
        root = np.sqrt(np.maximum(radius_ball_px**2 - r2[inside], 1e-6))
        inputs.append(diff[inside])
        targets.append(np.column_stack([-dx[inside] / root, -dy[inside] / root]))
        far = np.flatnonzero((r2 > (_FAR_FACTOR * circle.radius_px / WORK_SCALE) ** 2).ravel())
        if far.size:
            pick = rng.choice(far, size=min(_FAR_SAMPLES, far.size), replace=False)
            inputs.append(diff.reshape(-1, 3)[pick])
            targets.append(np.zeros((pick.size, 2), np.float32))
        used.append((diff, circle))
    if len(used) < 3:
        raise ValueError(f"only {len(used)} press(es) lie fully on the gel; at least 3 are needed")
    x = np.concatenate(inputs).astype(np.float32)
    y = np.concatenate(targets).astype(np.float32)
    model = KNeighborsRegressor(n_neighbors=_NEIGHBOURS, weights="distance")
    model.fit(x, y)
    n = round(2 * RANGE_GREY / BIN_GREY)
    centres = -RANGE_GREY + BIN_GREY * (np.arange(n, dtype=np.float32) + 0.5)
    grid = np.stack(np.meshgrid(centres, centres, centres, indexing="ij"), axis=-1).reshape(-1, 3)
    table = model.predict(grid).astype(np.float32).reshape(n, n, n, 2)
    calibration = DepthCalibration(table, BIN_GREY, RANGE_GREY, mm_per_px, float(diameter_mm), len(used))
    # One scale for the whole table: reconstructed cap depth against the circle's.
    half = (used[0][0].shape[1], used[0][0].shape[0])
    reconstructor = DepthReconstructor(calibration, half, mm_per_px * WORK_SCALE)
    radius_mm = diameter_mm / 2.0
    measured, expected = [], []
    for diff, circle in used:
        a_mm = circle.radius_px * mm_per_px
        expected.append(radius_mm - math.sqrt(max(radius_mm**2 - a_mm**2, 0.0)))
        magnitude = detector._magnitude(diff / detector.illumination_gain)
        changed = magnitude > detector._floor(magnitude)
        measured.append(float(reconstructor.depth_mm(diff, changed).max()))
    m, e = np.asarray(measured), np.asarray(expected)
    scale = float((m @ e) / max(m @ m, 1e-12))
    scaled = DepthCalibration(table * np.float32(scale), BIN_GREY, RANGE_GREY, mm_per_px,
                              float(diameter_mm), len(used))
    return CalibrationResult(scaled, tuple(circles), tuple(float(v) for v in m * scale / e), scale)
