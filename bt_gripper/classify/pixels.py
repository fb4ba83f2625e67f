"""Pixel features of the difference image, and the augmentations that train them for a new session.

The default classifier learns from the difference image itself, not from a contact mask: where
a faint or split press leaves no clean mask, its pixels are still there. Pipeline (pixel
version :data:`PIXEL_VERSION`):

1. **Half size.** Frame and reference (any size, uint8 or float BGR) are shrunk to 160x120
   (area averaging, which also averages the sensor's noise), subtracted, and the uniform drift
   (the mean change of quiet pixels on a sparse grid, as the LEDs warm up) removed. The
   magnitude is the sum over B, G, R of the absolute change, Gaussian-smoothed (sigma 1 px).
2. **How much changed** (9 numbers): ``log1p`` of the magnitude's 50th, 90th, 99th and 99.9th
   percentiles and the share of the image above 3, 6, 12, 24 and 48 grey levels. These tell a
   press from no press and a deep one from a shallow one, wherever it lies.
3. **Centred on the press.** The image is shifted so that the magnitude-weighted centre of
   the change (above a quarter of its 99.9th percentile) lies in the middle: a grasped object
   lands wherever the grasp puts it, and what it is does not depend on where.
4. **Pixels** (2,304): the centred signed difference at 32x24 x 3 channels, compressed as
   ``sign(x) sqrt(|x|)`` so that a saturated core does not drown a faint rim.
5. **Gradients** (384): histograms of the centred brightness gradient's direction (8 bins,
   magnitude-weighted, square-rooted) over 8x6 cells of 8x8 px at 64x48, HOG-like: edges,
   ridges, printed layers, dimples.
6. **Radial profiles** (80): the mean magnitude and the mean signed B, G, R change in 20 rings
   around the centre, 4 px wide: a ball's dome, a flat top's plateau, a soft object's sag,
   whatever the object's in-plane angle.

A linear model over these (standardised, then PCA and logistic regression in training, folded
into one matrix: :mod:`.pixel_model`) runs in about a millisecond a frame with numpy and OpenCV.

:func:`augment` draws what changes between sessions, so that a model trained on one session
holds on the next: the LEDs' level and a gain ramp across the gel (a reference captured at
another moment), the press shifted and turned in the image, and markers that moved by a pixel
between the reference and the frame.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from .features import as_bgr_image

PIXEL_VERSION = 1
"""Bumped whenever a pixel feature's definition changes; models record the version they use."""

HALF_WH = (160, 120)
_PIXELS_WH = (32, 24)
_GRADIENT_WH = (64, 48)
_CELL_PX = 8
_ORIENTATIONS = 8
_RINGS = 20
_RING_PX = 4.0
_PERCENTILES = (50.0, 90.0, 99.0, 99.9)
_LEVELS_GREY = (3.0, 6.0, 12.0, 24.0, 48.0)
_CENTRE_FLOOR_GREY = 3.0
_DOG_SIGMAS_PX = (0.75, 1.5, 3.0)
_LBP_RADII_PX = (1, 2)
_LBP_BINS = 10  # riu2 codes 0..8 for uniform patterns, 9 for all others
_SPECTRUM_EDGES = (1 / 32, 1 / 16, 1 / 8, 1 / 4, 1 / 2, 0.75)  # cycles per half-size pixel
_DRIFT_STEP_PX = 8
_DRIFT_TRIM_GREY = 12.0


GLOBAL_COUNT = (len(_PERCENTILES) + len(_LEVELS_GREY) + 4 * _RINGS + len(_DOG_SIGMAS_PX)
                + len(_SPECTRUM_EDGES) - 1 + _LBP_BINS * len(_LBP_RADII_PX))
"""The summary block at the start of :func:`pixel_vector` (levels, rings, texture): few numbers
that training keeps whole, while the image block after them is projected on its principal
components."""


def feature_count() -> int:
    """The length of :func:`pixel_vector`."""
    cells = (_GRADIENT_WH[0] // _CELL_PX) * (_GRADIENT_WH[1] // _CELL_PX)
    return GLOBAL_COUNT + _PIXELS_WH[0] * _PIXELS_WH[1] * 3 + cells * _ORIENTATIONS


def _rings() -> tuple[np.ndarray, np.ndarray]:
    """Ring index of every half-size pixel around the image's middle, and pixels per ring."""
    w, h = HALF_WH
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    radius = np.hypot(xs - (w - 1) / 2, ys - (h - 1) / 2)
    index = np.minimum((radius / _RING_PX).astype(np.int64), _RINGS).ravel()  # _RINGS: beyond the last
    counts = np.bincount(index, minlength=_RINGS + 1)[:_RINGS].astype(np.float64)
    return index, counts


_RING_INDEX, _RING_COUNTS = _rings()


def half_difference(frame: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``frame - reference`` at 160x120 (float32 HxWx3), uniform drift removed: both images are
    shrunk first (area averaging), which also averages the sensor's noise away."""
    f = _half(frame, "frame")
    r = _half(reference, "reference")
    if frame.shape != reference.shape:
        raise ValueError(f"frame and reference differ in size: {frame.shape} vs {reference.shape}")
    return remove_drift(f - r)


def _half(image: np.ndarray, name: str) -> np.ndarray:
    fine = (isinstance(image, np.ndarray) and image.ndim == 3 and image.shape[2] == 3
            and min(image.shape[:2]) >= 8 and image.dtype.kind in "uif")
    if not fine:
        as_bgr_image(image, name)  # raises the ValueError that says what is wrong with it
    out = image if image.dtype in (np.uint8, np.float32) else image.astype(np.float32)
    if (out.shape[1], out.shape[0]) != HALF_WH:
        out = cv2.resize(out, HALF_WH, interpolation=cv2.INTER_AREA)
    return out.astype(np.float32, copy=False)


def remove_drift(diff: np.ndarray) -> np.ndarray:
    """``diff`` minus the mean change of its quiet pixels on a sparse grid (LEDs warming up)."""
    grid = diff[::_DRIFT_STEP_PX, ::_DRIFT_STEP_PX].reshape(-1, 3)
    quiet = np.all(np.abs(grid) < _DRIFT_TRIM_GREY, axis=1)
    if np.any(quiet):
        diff = diff - grid[quiet].mean(axis=0).astype(np.float32)
    return diff


def pixel_features(frame: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The float32 pixel feature vector of ``frame`` against ``reference`` (module docstring).

    Raises:
        ValueError: frame or reference is not an HxWx3 image, or they differ in size.
    """
    return pixel_vector(half_difference(frame, reference))


def magnitude_of(half: np.ndarray) -> np.ndarray:
    """The smoothed sum over B, G, R of the absolute change of a half-size difference."""
    return cv2.GaussianBlur(np.abs(half).sum(axis=2), (0, 0), 1.0)


def pixel_vector(half: np.ndarray, magnitude: np.ndarray | None = None) -> np.ndarray:
    """The feature vector of a signed half-size difference image (float32 120x160x3) and its
    :func:`magnitude_of` (computed if not given)."""
    magnitude = magnitude_of(half) if magnitude is None else magnitude
    levels = np.percentile(magnitude, _PERCENTILES)
    shares = [float(np.count_nonzero(magnitude > g)) / magnitude.size for g in _LEVELS_GREY]
    shift = _centring(magnitude, float(levels[-1]))
    stacked = np.dstack([half, magnitude])
    centred = cv2.warpAffine(stacked, shift, HALF_WH, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    signed, centred_mag = centred[:, :, :3], centred[:, :, 3]
    small = cv2.resize(signed, _PIXELS_WH, interpolation=cv2.INTER_AREA)
    brightness = signed.sum(axis=2)
    parts = [  # the summary block first (GLOBAL_COUNT numbers), then the image block
        np.log1p(levels),
        np.sqrt(shares),
        _profiles(centred_mag, signed),
        _texture(brightness, centred_mag, float(levels[-1])),
        (np.sign(small) * np.sqrt(np.abs(small))).ravel(),
        _gradients(brightness),
    ]
    return np.concatenate([np.asarray(p, np.float32).ravel() for p in parts])


def _centring(magnitude: np.ndarray, peak: float) -> np.ndarray:
    """The 2x3 shift that moves the change's weighted centre to the image's middle."""
    weight = np.maximum(magnitude - max(_CENTRE_FLOOR_GREY, 0.25 * peak), 0.0)
    m = cv2.moments(weight)
    w, h = HALF_WH
    if m["m00"] <= 1e-6:
        return np.float32([[1, 0, 0], [0, 1, 0]])
    cx, cy = m["m10"] / m["m00"], m["m01"] / m["m00"]
    return np.float32([[1, 0, (w - 1) / 2 - cx], [0, 1, (h - 1) / 2 - cy]])


def _texture(brightness: np.ndarray, magnitude: np.ndarray, peak: float) -> np.ndarray:
    """Where the change is, how its brightness varies at fine, middle and coarse scales, and
    the shares of its power spectrum in octave bands (grains, dimples, printed layers)."""
    weight = np.clip(magnitude / max(0.25 * peak, _CENTRE_FLOOR_GREY), 0.0, 1.0)
    total = float(weight.sum()) + 1e-6
    blurred = [brightness] + [cv2.GaussianBlur(brightness, (0, 0), s) for s in _DOG_SIGMAS_PX]
    level = float(np.abs(brightness * weight).sum()) / total + 1e-3
    energies = [float((np.abs(a - b) * weight).sum()) / total / level for a, b in itertools.pairwise(blurred)]
    h, w = brightness.shape
    crop = ((blurred[0] - blurred[-1]) * weight)[h // 2 - 32 : h // 2 + 32, w // 2 - 32 : w // 2 + 32]
    power = np.abs(np.fft.rfft2(crop)) ** 2
    shares = np.bincount(_SPECTRUM_BAND, weights=power.ravel(), minlength=len(_SPECTRUM_EDGES))
    shares = shares[1 : len(_SPECTRUM_EDGES)] / (float(shares[1 : len(_SPECTRUM_EDGES)].sum()) + 1e-6)
    patterns = [_patterns(blurred[1], weight, r) for r in _LBP_RADII_PX]
    return np.concatenate([np.log1p(energies), np.sqrt(shares), *patterns])


def _patterns(image: np.ndarray, weight: np.ndarray, r: int) -> np.ndarray:
    """Rotation-invariant uniform local binary patterns (8 neighbours at radius ``r``, the
    diagonal ones rounded to pixels): a histogram weighted by where the change is."""
    h, w = image.shape
    padded = cv2.copyMakeBorder(image, r, r, r, r, cv2.BORDER_REFLECT)
    bits = []
    for dy, dx in ((0, r), (-r, r), (-r, 0), (-r, -r), (0, -r), (r, -r), (r, 0), (r, r)):
        bits.append(padded[r + dy : r + dy + h, r + dx : r + dx + w] >= image)
    stack = np.stack(bits).astype(np.int8)
    ones = stack.sum(axis=0)
    transitions = np.abs(np.diff(np.concatenate([stack, stack[:1]]), axis=0)).sum(axis=0)
    code = np.where(transitions <= 2, ones, 9).ravel()
    hist = np.bincount(code, weights=weight.ravel(), minlength=_LBP_BINS)
    return np.sqrt(hist / (float(hist.sum()) + 1e-6))


def _spectrum_bands() -> np.ndarray:
    fy = np.fft.fftfreq(64)[:, None]
    fx = np.fft.rfftfreq(64)[None, :]
    freq = np.hypot(fx, fy).ravel()
    return np.searchsorted(np.asarray(_SPECTRUM_EDGES), freq, side="right")  # 0: below the first edge


_SPECTRUM_BAND = _spectrum_bands()


def _gradients(brightness: np.ndarray) -> np.ndarray:
    image = cv2.resize(brightness, _GRADIENT_WH, interpolation=cv2.INTER_AREA)
    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=3)
    strength = np.hypot(gx, gy)
    angle = np.arctan2(gy, gx)  # signed: a raised rim and a recessed pit point opposite ways
    bins = ((angle + math.pi) / (2 * math.pi) * _ORIENTATIONS).astype(np.int64) % _ORIENTATIONS
    w, h = _GRADIENT_WH
    cell = (np.arange(h)[:, None] // _CELL_PX) * (w // _CELL_PX) + np.arange(w)[None, :] // _CELL_PX
    index = (cell * _ORIENTATIONS + bins).ravel()
    cells = (w // _CELL_PX) * (h // _CELL_PX)
    hist = np.bincount(index, weights=strength.ravel(), minlength=cells * _ORIENTATIONS)
    return np.sqrt(hist)


def _profiles(magnitude: np.ndarray, signed: np.ndarray) -> np.ndarray:
    out = []
    for channel in (magnitude, signed[:, :, 0], signed[:, :, 1], signed[:, :, 2]):
        sums = np.bincount(_RING_INDEX, weights=channel.ravel(), minlength=_RINGS + 1)[:_RINGS]
        out.append(sums / _RING_COUNTS)
    return np.concatenate(out)


@dataclass(frozen=True)
class Augmentation:
    """How much of each session change :func:`augment` draws (each uniformly within +-)."""

    level_grey: float = 5.0
    """The reference's LED level, per channel (grey levels)."""
    gain: float = 0.03
    """A gain ramp across the reference, from ``1 - gain`` on one side to ``1 + gain`` on the other."""
    shift_px: float = 12.0
    """The press moved in the image (at 320x240)."""
    turn_deg: float = 15.0
    """The press turned about its centre."""
    marker_px: float = 0.7
    """The reference displaced by up to this before it is subtracted: markers, and the gel's own
    pattern, that moved between the reference and the frame."""


def augment(frame: np.ndarray, reference: np.ndarray, rng: np.random.Generator,
            how: Augmentation = Augmentation()) -> np.ndarray:
    """A half-size signed difference of ``frame`` against ``reference`` as another session might
    give it (see :class:`Augmentation`); feed it to :func:`pixel_vector`."""
    ref = _half(reference, "reference")
    diff = half_difference(frame, reference)
    h, w = diff.shape[:2]
    scale = w / 320.0  # the amounts are pixels at 320x240
    centre = (w / 2 + rng.uniform(-w / 4, w / 4), h / 2 + rng.uniform(-h / 4, h / 4))
    turn = cv2.getRotationMatrix2D(centre, float(rng.uniform(-how.turn_deg, how.turn_deg)), 1.0)
    turn[:, 2] += rng.uniform(-how.shift_px, how.shift_px, 2) * scale
    moved = cv2.warpAffine(diff, turn, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    gain = np.float32(rng.uniform(-how.gain, how.gain))
    ramp = np.linspace(-1.0, 1.0, w, dtype=np.float32)[None, :, None] * gain
    level = rng.uniform(-how.level_grey, how.level_grey, 3).astype(np.float32)
    # A later reference r' = r (1 + ramp) + level: the frame's difference changes by r - r'.
    later = -(ref * ramp + level)
    dx, dy = rng.uniform(-how.marker_px, how.marker_px, 2) * scale
    nudge = np.float32([[1, 0, dx], [0, 1, dy]])
    jitter = ref - cv2.warpAffine(ref, nudge, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return remove_drift((moved + later + jitter).astype(np.float32))
