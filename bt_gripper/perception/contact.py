"""Contact mask, area, centroid and ellipse of a GelSight frame against its reference.

**What the contact area is measured from.** A GelSight image changes where the gel surface is
tilted: each coloured LED brightens the slopes that face it, so the colour change against the
no-contact reference (:mod:`bt_gripper.perception.difference`: the sum over B, G, R of the
absolute change, in grey levels) is, to first order, proportional to the surface slope. Where
an object presses in, the gel follows the object up to the contact edge, where its slope is
steepest; outside, the gel sags back to flat with a gentler slope (the "skirt"). The contact
region is therefore taken as the region *enclosed by the steep rim*:

1. the colour-change magnitude, with uniform illumination drift removed, optionally
   box-smoothed over ``smoothing_px`` (sensor noise of sigma 1.5 grey levels per channel gives
   a magnitude of about 3.6, far below ``threshold_grey``);
2. optionally the gel's dark markers (grey <= ``marker_max_grey`` in the reference, dilated by
   ``marker_dilate_px`` to cover their shift under load: moving dots change the image by ~100
   grey levels) are replaced by the largest marker-free magnitude around them;
3. pixels above both ``threshold_grey`` and ``relative_threshold`` times the largest magnitude
   within ``local_max_px`` (this drops the skirt next to a steep rim, whatever the press depth);
4. every outer contour enclosing at least ``min_blob_px`` is filled (the flat top of a press
   shows little change but is in contact; smaller specks are noise), optionally after an
   opening over ``open_px`` and before an erosion by ``boundary_erode_px``.

On rendered presses with known ground truth this is within a few per cent of the true area for
spheres and ellipsoids (the rim's crest lies inside their contact edge, the relative threshold
crossing close to it); for flat faces with sharp edges the rim is a narrow peak centred on the
edge, so the mask runs one to two pixels past it (+5 % on a 12x8 mm face, +7 % on a 6x4 mm
face with 0.5 mm rounded edges, +15 % on a sharp 5x3 mm face).
No depth is reconstructed (that needs a per-sensor colour-to-slope calibration); the area is
the pixel count of the mask, in pixels of the frame and in mm^2 via ``mm_per_px``.
Centroid and ellipse come from the mask's first and second moments: a filled ellipse with
semi-axes a, b has second central moments a^2/4 and b^2/4, so the axes are exact for
elliptic contacts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .config import ContactParams
from .difference import DifferenceImage
from .reference import Reference


@dataclass(frozen=True)
class Ellipse:
    """An ellipse in pixel coordinates (x right, y down).

    Attributes:
        center_px: ``(x, y)``.
        axes_px: full lengths ``(major, minor)``.
        angle_deg: direction of the major axis, from +x toward +y (clockwise on screen),
            in ``(-90, 90]``.
    """

    center_px: tuple[float, float]
    axes_px: tuple[float, float]
    angle_deg: float


@dataclass(frozen=True)
class ContactMeasurement:
    """The contact found in one frame.

    Attributes:
        mask: uint8 HxW, 255 in contact.
        area_px: pixels in contact.
        area_mm2: the same on the gel.
        centroid_px: ``(x, y)`` of the contact, None without contact.
        ellipse: the moment ellipse of the contact, None without contact.
        blobs: how many separate contact regions were kept.
        peak_grey: the largest colour-change magnitude (grey levels).
    """

    mask: np.ndarray
    area_px: int
    area_mm2: float
    centroid_px: tuple[float, float] | None
    ellipse: Ellipse | None
    blobs: int
    peak_grey: float


def _square(size_px: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_RECT, (size_px, size_px))


class ContactDetector:
    """Measures contact in frames of one sensor against a fixed reference.

    Holds work buffers reused by every call: one detector per thread.
    """

    def __init__(self, reference: Reference, params: ContactParams, *, mm_per_px: float) -> None:
        if not mm_per_px > 0:
            raise ValueError(f"mm_per_px: expected a value > 0, got {mm_per_px!r}")
        self.reference = reference
        self.params = params
        self.mm_per_px = mm_per_px
        dark = cv2.compare(reference.grey, params.marker_max_grey, cv2.CMP_LE)
        dark = cv2.dilate(dark, _square(params.marker_dilate_px))
        self._markers = dark if params.markers and cv2.countNonZero(dark) else None
        self._marker_fill = np.empty(dark.shape, np.uint8)
        self._local_max_kernel = _square(params.local_max_px)
        self._open_kernel = _square(params.open_px)
        # Wide enough to reach the middle of a dilated marker from its rim.
        self._fill_kernel = _square(3 * params.marker_dilate_px)
        self._erode_kernel = _square(3)
        self.difference = DifferenceImage(reference, drift_compensation=params.drift_compensation)
        h, w, _ = reference.shape
        self._local_max, self._relative, self._mask, self._opened = (
            np.empty((h, w), np.uint8) for _ in range(4))
        floor = math.floor(params.threshold_grey) + 1   # "> threshold" on integer levels
        self._threshold_lut = np.array(
            [min(255, max(floor, math.ceil(level * params.relative_threshold)))
             for level in range(256)], np.uint8)

    def magnitude(self, frame: np.ndarray) -> np.ndarray:
        """The (smoothed) colour-change magnitude in grey levels (a new uint8 HxW array)."""
        return self._magnitude(frame).copy()

    def _magnitude(self, frame: np.ndarray) -> np.ndarray:
        magnitude = self.difference.magnitude(frame)
        if self.params.smoothing_px > 1:
            size = self.params.smoothing_px
            magnitude = cv2.blur(magnitude, (size, size), dst=magnitude)
        return magnitude

    def measure(self, frame: np.ndarray) -> ContactMeasurement:
        """The contact in ``frame`` (HxWx3 uint8 BGR of the reference's shape)."""
        params = self.params
        magnitude = self._without_markers(self._magnitude(frame))
        local_max = cv2.dilate(magnitude, self._local_max_kernel, dst=self._local_max)
        # One table holds both thresholds: max(relative * local peak, absolute floor).
        threshold = cv2.LUT(local_max, self._threshold_lut, dst=self._relative)
        mask = cv2.compare(magnitude, threshold, cv2.CMP_GE, dst=self._mask)
        if params.open_px > 1:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._open_kernel, dst=self._opened)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        kept = [c for c in contours if cv2.contourArea(c) >= params.min_blob_px]
        filled = np.zeros(mask.shape, np.uint8)
        if kept:
            cv2.drawContours(filled, kept, -1, 255, thickness=cv2.FILLED)
            if params.boundary_erode_px > 0:
                filled = cv2.erode(filled, self._erode_kernel, iterations=params.boundary_erode_px)
        area_px = cv2.countNonZero(filled)
        centroid, ellipse = _moment_ellipse(kept) if area_px > 0 else (None, None)
        return ContactMeasurement(
            mask=filled,
            area_px=int(area_px),
            area_mm2=float(area_px) * self.mm_per_px * self.mm_per_px,
            centroid_px=centroid,
            ellipse=ellipse,
            blobs=len(kept),
            peak_grey=float(cv2.minMaxLoc(magnitude)[1]),
        )

    def _without_markers(self, magnitude: np.ndarray) -> np.ndarray:
        """Replace the magnitude on and around the markers by the largest one nearby.

        Markers are the reference's dark dots, dilated to cover their shift under load (a
        dark pixel in the frame itself may be a steep slope facing away from the LEDs).
        Filling with the local maximum keeps a contact rim closed where a marker sits on it.
        """
        if self._markers is None:
            return magnitude
        cv2.subtract(magnitude, self._markers, dst=magnitude)  # saturates to 0 on markers
        filled = cv2.dilate(magnitude, self._fill_kernel, dst=self._marker_fill)
        cv2.copyTo(filled, self._markers, magnitude)
        return magnitude


def _moment_ellipse(contours: list[np.ndarray]) -> tuple[tuple[float, float] | None, Ellipse | None]:
    """Centroid and moment ellipse of the union of filled contours."""
    m00 = m10 = m01 = m20 = m02 = m11 = 0.0
    for contour in contours:
        m = cv2.moments(contour)
        m00 += m["m00"]
        m10 += m["m10"]
        m01 += m["m01"]
        m20 += m["m20"]
        m02 += m["m02"]
        m11 += m["m11"]
    if m00 <= 0.0:
        return None, None
    cx, cy = m10 / m00, m01 / m00
    mu20 = m20 / m00 - cx * cx
    mu02 = m02 / m00 - cy * cy
    mu11 = m11 / m00 - cx * cy
    spread = math.hypot(mu20 - mu02, 2.0 * mu11)
    major = 4.0 * math.sqrt(max(0.5 * (mu20 + mu02 + spread), 0.0))
    minor = 4.0 * math.sqrt(max(0.5 * (mu20 + mu02 - spread), 0.0))
    angle = 0.5 * math.degrees(math.atan2(2.0 * mu11, mu20 - mu02))
    if angle <= -90.0:
        angle += 180.0
    return (cx, cy), Ellipse((cx, cy), (major, minor), angle)
