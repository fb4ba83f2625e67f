"""Fitting the colour-to-slope table of a GelSight sensor from presses of a ball (pure).

The standard GelSight calibration: a steel ball of known diameter is pressed into the gel at
many places. Inside the *contact circle* the gel takes the ball's shape, so every pixel there
has a known slope: at offset ``(x, y)`` from the circle's centre, on a sphere of radius R,
``dz/dx = -x / sqrt(R^2 - r^2)`` (z the indentation). Pairing those slopes with the colour
change the pixel shows gives samples of the sensor's colour-to-slope function.

Here every step is automatic:

1. each press is found with the default (difference) contact method (:func:`find_press`);
   presses whose region leaves the frame (partly off the gel) are skipped;
2. its contact circle is measured on the raw frame (:func:`contact_circle`): the slope, and
   with it the colour change, grows towards the circle's edge and falls steeply just outside
   it, where the gel leaves the ball; the radius of that steepest fall, per direction, is
   fitted with a circle. (The difference method's region is larger: it takes in the gel's
   sag around the ball, whose slopes are *not* the sphere's.)
3. the colour change inside the circle shrunk by ``shrink_px`` (markers filled, drift
   removed, at the detector's working size) is paired with the sphere's slopes; pixels far
   outside the circle are samples of zero slope; the sag ring between them is left out, so
   its slopes come from the table like any other pixel's;
4. a k-nearest-neighbour regressor (scikit-learn) is fitted on those samples and tabulated
   onto the table's bins (:class:`~bt_gripper.perception.depth.DepthCalibration`), so that
   run time is one lookup per pixel.

5. the *slope gain* (see :mod:`~bt_gripper.perception.depth`): the same slope shows a weaker
   colour change towards the gel's rim, so the check of each press, :func:`cap_drop_ratio`,
   is fitted as a smooth function of the press's place (least squares on its log, a few
   rounds, since the depth follows the gain) and the slopes are multiplied by its inverse.

The check: how far the reconstructed depth falls from the apex to the contact circle, against
the ball's cap over that circle, ``R - sqrt(R^2 - a^2)`` (exact geometry: inside the circle the
gel has the ball's shape). The apex itself lies deeper than that cap by the gel's sag at the
circle's edge, which the reconstruction keeps (the gel around a ball is pulled down with it;
see docs/tactile.md).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from .config import ContactParams
from .contact import WORK_SCALE, ContactDetector
from .depth import GAIN_TERMS, DepthCalibration, DepthReconstructor, gain_design
from .reference import Reference

BIN_GREY = 4.0
RANGE_GREY = 96.0
_NEIGHBOURS = 6
_BORDER_MARGIN_PX = 4  # a circle this close to the frame's edge is partly off the gel
_FAR_FACTOR = 2.2  # pixels beyond this many contact radii from the centre are flat gel
_FAR_SAMPLES = 400  # zero-slope samples per press
_MIN_RADIUS_PX = 8
_EDGE_ANGLES = 180  # directions in which the contact circle's edge is looked for
_EDGE_STEP_PX = 0.5  # radial sampling step of that search
_EDGE_RESIDUAL_PX = 2.0  # edge points this far off the fitted circle (or 3 sigma) are dropped
_RING_ANGLES = 90  # samples of the depth along the contact circle
_GAIN_ROUNDS = 3  # fits of the slope gain
_MIN_GAIN_PRESSES = 6  # fewer presses fit one scale, not a shape across the frame
# A ball's contact circle stays well inside the ball's own radius (about 0.5-0.7 of it on the
# Mini at a millimetre's depth); a wider one is not a press of that ball: another object, a
# reference of another sensor or session, or a wrong --diameter-mm.
_MAX_CONTACT_SHARE = 0.85


@dataclass(frozen=True)
class PressCircle:
    """A ball press found in a frame: centre and radius in px of the full frame."""

    index: int
    center_px: tuple[float, float]
    radius_px: float
    on_gel: bool


@dataclass(frozen=True)
class CalibrationResult:
    """The fitted table and what it was fitted from.

    Attributes:
        calibration: the table.
        circles: every press's region found by the difference method (``on_gel`` False:
            skipped).
        contacts: per used press, its contact circle (:func:`contact_circle`).
        depth_ratio: per used press, :func:`cap_drop_ratio` of its reconstructed depth
            (1.0 is perfect).
        max_depth_mm: per used press, its reconstructed deepest point.
        rejected: presses on the gel left out, with why (index into the presses, reason).
    """

    calibration: DepthCalibration
    circles: tuple[PressCircle, ...]
    contacts: tuple[PressCircle, ...]
    depth_ratio: tuple[float, ...]
    max_depth_mm: tuple[float, ...]
    rejected: tuple[tuple[int, str], ...] = ()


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
    return PressCircle(index, (cx, cy), radius, _inside(cx, cy, radius, w, h))


def _inside(cx: float, cy: float, radius: float, w: int, h: int) -> bool:
    return (radius >= _MIN_RADIUS_PX and cx - radius > _BORDER_MARGIN_PX and cy - radius > _BORDER_MARGIN_PX
            and cx + radius < w - 1 - _BORDER_MARGIN_PX and cy + radius < h - 1 - _BORDER_MARGIN_PX)


def contact_circle(reference: Reference, frame: np.ndarray, press: PressCircle,
                   rounds: int = 2) -> PressCircle:
    """The contact circle of a ball press, measured on the raw frame (full-frame px).

    Starting from ``press`` (:func:`find_press`), the raw colour change (lightly blurred,
    summed over B, G, R) is unrolled around the centre (``cv2.warpPolar``); in each direction
    the edge is where it falls steepest going outward, between 0.4 and 2 radii and inside the
    frame. A circle is fitted to those points by least squares (points far off it dropped,
    then refitted) and the search repeated around the new centre. ``on_gel`` is kept from
    ``press`` and also requires the circle itself to lie inside the frame.
    """
    h, w = frame.shape[:2]
    blurred = cv2.GaussianBlur(frame.astype(np.float32), (0, 0), 1.0)
    background = cv2.GaussianBlur(reference.mean_bgr, (0, 0), 1.0)
    change = cv2.transform(cv2.absdiff(blurred, background), np.ones((1, 3), np.float32))
    angles = np.arange(_EDGE_ANGLES) * (2.0 * math.pi / _EDGE_ANGLES)
    cos, sin = np.cos(angles), np.sin(angles)
    (cx, cy), radius = press.center_px, press.radius_px
    for _ in range(rounds):
        reach_px = 2.0 * radius
        samples = max(8, round(reach_px / _EDGE_STEP_PX))
        polar = cv2.warpPolar(change, (samples, _EDGE_ANGLES), (cx, cy), reach_px,
                              cv2.WARP_POLAR_LINEAR | cv2.INTER_LINEAR | cv2.WARP_FILL_OUTLIERS)
        polar = cv2.GaussianBlur(polar, (0, 1), sigmaX=1.0, sigmaY=0.0)
        fall = np.gradient(polar, axis=1)
        rho = np.arange(samples) * (reach_px / samples)
        # How far each direction stays inside the frame (the warp is zero beyond it).
        with np.errstate(divide="ignore"):
            to_x = np.where(cos > 0, (w - 1 - cx) / cos, np.where(cos < 0, -cx / cos, np.inf))
            to_y = np.where(sin > 0, (h - 1 - cy) / sin, np.where(sin < 0, -cy / sin, np.inf))
        allowed = (rho[None, :] > 0.4 * radius) & (rho[None, :] < np.minimum(to_x, to_y)[:, None] - 3.0)
        fall = np.where(allowed, fall, np.inf)
        steepest = np.argmin(fall, axis=1)
        found = allowed[np.arange(_EDGE_ANGLES), steepest]
        if found.sum() < 12:
            break
        edge = rho[steepest]
        xs, ys = cx + edge * cos, cy + edge * sin
        keep = found
        for _ in range(2):
            design = np.column_stack([xs[keep], ys[keep], np.ones(int(keep.sum()))])
            solution = np.linalg.lstsq(design, xs[keep] ** 2 + ys[keep] ** 2, rcond=None)[0]
            fx, fy = solution[0] / 2.0, solution[1] / 2.0
            fr = math.sqrt(max(solution[2] + fx * fx + fy * fy, 1.0))
            residual = np.hypot(xs - fx, ys - fy) - fr
            spread = 1.4826 * float(np.median(np.abs(residual[keep])))
            keep = found & (np.abs(residual) < max(_EDGE_RESIDUAL_PX, 3.0 * spread))
        cx, cy, radius = fx, fy, fr
    on_gel = press.on_gel and _inside(cx, cy, radius, w, h)
    return replace(press, center_px=(float(cx), float(cy)), radius_px=float(radius), on_gel=on_gel)


def cap_drop_ratio(depth_mm: np.ndarray, contact: PressCircle, *, ball_radius_mm: float,
                   mm_per_px: float, frame_width_px: int = 320) -> float:
    """How far ``depth_mm`` falls from its apex to the contact circle, over the ball's cap.

    ``depth_mm`` may be at any size (its scale to the frame, ``frame_width_px`` wide at
    ``mm_per_px``, is taken from the widths). Inside the contact the gel has the ball's shape,
    so a correct depth falls by exactly ``R - sqrt(R^2 - a^2)`` from the apex to the circle of
    radius a: 1.0 is right, below 1 the slopes read too shallow.
    """
    scale = depth_mm.shape[1] / frame_width_px
    (cx, cy), a_px = contact.center_px, contact.radius_px
    angles = np.linspace(0.0, 2.0 * math.pi, _RING_ANGLES, endpoint=False)
    map_x = ((cx + 0.5 + a_px * np.cos(angles)) * scale - 0.5).astype(np.float32)[None, :]
    map_y = ((cy + 0.5 + a_px * np.sin(angles)) * scale - 0.5).astype(np.float32)[None, :]
    ring = cv2.remap(depth_mm.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR)
    a_mm = a_px * mm_per_px
    cap = ball_radius_mm - math.sqrt(max(ball_radius_mm**2 - a_mm**2, 0.0))
    return (float(depth_mm.max()) - float(ring.mean())) / max(cap, 1e-9)


def fit_calibration(reference: Reference, presses: Iterable[np.ndarray], *, diameter_mm: float,
                    mm_per_px: float, params: ContactParams | None = None,
                    shrink_px: float = 1.0, seed: int = 0) -> CalibrationResult:
    """Fit the colour-to-slope table from ``presses`` (read once, in order: a generator keeps
    one frame in memory at a time) of a ball of ``diameter_mm``.

    Raises ValueError when fewer than three presses lie fully on the gel, or for a diameter or
    ``shrink_px`` that is not a finite number in range (> 0, >= 0).
    """
    if not (math.isfinite(diameter_mm) and diameter_mm > 0):
        raise ValueError(f"diameter_mm: expected a value > 0, got {diameter_mm!r}")
    if not (math.isfinite(shrink_px) and shrink_px >= 0):
        raise ValueError(f"shrink_px: expected a value >= 0, got {shrink_px!r}")
    base = (params or ContactParams()).model_copy(update={"method": "difference", "calibration": None})
    detector = ContactDetector(reference, base, mm_per_px=mm_per_px)
    rng = np.random.default_rng(seed)
    circles: list[PressCircle] = []
    inputs: list[np.ndarray] = []
    targets: list[np.ndarray] = []
    used: list[tuple[np.ndarray, PressCircle]] = []
    rejected: list[tuple[int, str]] = []
    ball_radius_px = diameter_mm / 2.0 / mm_per_px  # full frame
    radius_ball_px = ball_radius_px / WORK_SCALE  # at the working size
    for index, frame in enumerate(presses):
        circle = find_press(detector, frame, index)
        if circle is None:
            continue
        circles.append(circle)
        if not circle.on_gel:
            continue
        contact = contact_circle(reference, frame, circle)
        if not contact.on_gel:
            continue
        if contact.radius_px > _MAX_CONTACT_SHARE * ball_radius_px:
            a_mm = contact.radius_px * mm_per_px
            rejected.append((index, f"contact circle radius {a_mm:.2f} mm, more than {_MAX_CONTACT_SHARE:g} "
                                    f"x the ball's {diameter_mm / 2.0:g} mm: not a press of this ball "
                                    "(wrong reference or --diameter-mm?)"))
            continue
        if contact.radius_px <= shrink_px:
            rejected.append((index, f"contact circle radius {contact.radius_px:.1f} px is not larger than "
                                    f"shrink_px {shrink_px:g}: no pixel of it is left to fit"))
            continue
        diff = detector.difference(frame) * detector.illumination_gain
        h, w = diff.shape[:2]
        ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
        cx, cy = ((c + 0.5) / WORK_SCALE - 0.5 for c in contact.center_px)
        dx, dy = xs - cx, ys - cy
        r2 = dx * dx + dy * dy
        label = (contact.radius_px - shrink_px) / WORK_SCALE
        inside = r2 < label * label
        root = np.sqrt(np.maximum(radius_ball_px**2 - r2[inside], 1e-6))
        inputs.append(diff[inside])
        targets.append(np.column_stack([-dx[inside] / root, -dy[inside] / root]))
        far = np.flatnonzero((r2 > (_FAR_FACTOR * contact.radius_px / WORK_SCALE) ** 2).ravel())
        if far.size:
            pick = rng.choice(far, size=min(_FAR_SAMPLES, far.size), replace=False)
            inputs.append(diff.reshape(-1, 3)[pick])
            targets.append(np.zeros((pick.size, 2), np.float32))
        used.append((diff, contact))
    if len(used) < 3:
        why = f" ({len(rejected)} more left out: {rejected[0][1]})" if rejected else ""
        raise ValueError(f"only {len(used)} press(es) of the ball lie fully on the gel; at least 3 are "
                         f"needed{why}")
    from sklearn.neighbors import KNeighborsRegressor  # a second to import: only when fitting

    x = np.concatenate(inputs).astype(np.float32)
    y = np.concatenate(targets).astype(np.float32)
    model = KNeighborsRegressor(n_neighbors=_NEIGHBOURS, weights="uniform")
    model.fit(x, y)
    n = round(2 * RANGE_GREY / BIN_GREY)
    centres = -RANGE_GREY + BIN_GREY * (np.arange(n, dtype=np.float32) + 0.5)
    grid = np.stack(np.meshgrid(centres, centres, centres, indexing="ij"), axis=-1).reshape(-1, 3)
    table = model.predict(grid).astype(np.float32).reshape(n, n, n, 2)
    calibration = DepthCalibration(table, BIN_GREY, RANGE_GREY, mm_per_px, float(diameter_mm), len(used))
    frame_h, frame_w = reference.shape[:2]
    changed = []
    for diff, _ in used:
        magnitude = detector._magnitude(diff / detector.illumination_gain)
        changed.append(magnitude > detector._floor(magnitude))
    # The slope gain: the depth's fall to each contact circle against the ball's cap, as a
    # smooth function of where the press lies (a few rounds: the fall follows the gain).
    u = np.array([(c.center_px[0] + 0.5) / frame_w - 0.5 for _, c in used])
    v = np.array([(c.center_px[1] + 0.5) / frame_h - 0.5 for _, c in used])
    design = gain_design(u, v)
    if len(used) < _MIN_GAIN_PRESSES:
        design[:, 1:] = 0.0  # too few presses for a shape across the frame: one scale
    coef = np.zeros(GAIN_TERMS)
    for round_ in range(_GAIN_ROUNDS + 1):
        ratios, deepest = _check(calibration, used, changed, diameter_mm, mm_per_px, frame_w)
        if round_ == _GAIN_ROUNDS:
            break
        step = np.linalg.lstsq(design, -np.log(np.maximum(ratios, 1e-3)), rcond=None)[0]
        coef = coef + step
        at_presses = np.exp(design @ coef)
        calibration = replace(calibration, gain_coef=coef,
                              gain_range=(float(at_presses.min()), float(at_presses.max())))
    return CalibrationResult(calibration, tuple(circles), tuple(c for _, c in used),
                             tuple(float(r) for r in ratios), tuple(deepest), tuple(rejected))


def _check(calibration: DepthCalibration, used: Sequence[tuple[np.ndarray, PressCircle]],
           changed: Sequence[np.ndarray], diameter_mm: float, mm_per_px: float,
           frame_w: int) -> tuple[np.ndarray, list[float]]:
    """Per press: the :func:`cap_drop_ratio` and the deepest point of its depth."""
    half = (used[0][0].shape[1], used[0][0].shape[0])
    reconstructor = DepthReconstructor(calibration, half, mm_per_px * WORK_SCALE)
    ratios, deepest = [], []
    for (diff, contact), moved in zip(used, changed, strict=True):
        depth = reconstructor.depth_mm(diff, moved)
        deepest.append(float(depth.max()))
        ratios.append(cap_drop_ratio(depth, contact, ball_radius_mm=diameter_mm / 2.0, mm_per_px=mm_per_px,
                                     frame_width_px=frame_w))
    return np.asarray(ratios), deepest
