"""Tactile features of a grasped object: contact shape, indentation profile and surface texture.

Everything is computed from the *difference* of a frame against its no-contact reference, so
the sensor's own illumination pattern (and a real gel's markers, which do not move much)
cancels out, and the same features work on rendered and on real GelSight Mini frames.

Pipeline (feature version :data:`FEATURE_VERSION`):

1. **Working size.** Frame and reference (HxWx3 BGR; the reference uint8 or float, e.g. the
   float32 average that ``capture_reference`` stores) are resized to 320x240 (the GelSight
   Mini's delivered size) if they have another size. Sizes below are pixels of that image.
2. **Difference.** ``frame - reference`` per channel, minus the uniform per-channel drift
   (the trimmed mean of the change over a sparse grid of quiet pixels, as the LEDs warm up).
   The magnitude (for the features) is the sum over B, G, R of the absolute change,
   Gaussian-smoothed over ``smoothing_sigma_px``.
3. **Contact mask** (:func:`contact_mask`): the signed change is smoothed over
   ``mask_sigma_px`` first (sensor noise of 1.2 grey levels per channel then stays below 2 in
   the sum of absolute values, so that the faint, flat press of a soft foam ball still shows),
   and that magnitude must exceed both ``threshold_grey`` and ``relative_threshold`` times its
   99.9th percentile; then an opening, a closing (joining a press's rim to its flatter top),
   outer contours filled; blobs smaller than ``min_blob_fraction`` of the largest are dropped.
   No contact is visible (:class:`NoContactError`) when the mask has fewer than
   ``min_contact_px`` pixels, or covers more than ``max_contact_fraction`` of the image (a
   dark frame or changed lighting, not a press).
4. **Features** (:func:`feature_names` lists them in order):

   - shape: area fraction of the image, blob count, ellipse axes from second moments (in
     fractions of the image height), their ratio, solidity, circularity, log Hu moments 1-4;
   - intensity: magnitude percentiles inside the contact, the mean magnitude of a ring just
     outside it (a soft object's gel sags far out) and its ratio to the inside, the mean signed
     B, G, R change inside relative to the mean magnitude (overall brightening = depth);
   - profile: the mean magnitude in five bands of distance from the contact edge (normalised
     by the deepest point's distance) relative to the contact's mean (rim-heavy for a rigid
     ball, flat for a soft one, rising for a pointed one);
   - texture: band-pass energies (differences of Gaussians at 1.5, 3 and 6 px) inside the
     eroded contact relative to its mean magnitude; rotation-invariant uniform local binary
     pattern histograms (8 neighbours at radius 2 and at radius 4, 10 bins each); the share of
     the band-passed contact's power spectrum in five octave bands from 1/64 to 1/2 cycles per
     pixel (dimples, printed layers, grains); the coherence of the structure tensor at two
     scales (1 for parallel ridges or layer lines, 0 for isotropic bumps); and the skewness
     and excess kurtosis of the band-passed *brightness* (sum of the signed B, G, R change,
     which grows with the indentation: raised bumps skew it one way, recessed pits the other)
     at two scales.

No feature depends on where the contact lies in the image or on its in-plane angle, since a
grasped object lands wherever the grasp puts it and rolls during the rub.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass
from typing import Any

import cv2
import numpy as np

from bt_gripper.errors import ConfigFieldError

FEATURE_VERSION = 1
"""Bumped whenever a feature's definition changes; models record the version they were fit on."""

WORK_SIZE_PX: tuple[int, int] = (320, 240)
"""(width, height) at which features are computed."""

_DRIFT_STEP_PX = 16
_DRIFT_TRIM_GREY = 12.0
_RING_PX = 15
_PROFILE_BANDS = 5
_DOG_SIGMAS_PX = (1.5, 3.0, 6.0)
_LBP_RADII_PX = (2, 4)
_TENSOR_SIGMAS_PX = (2.0, 5.0)
_BRIGHTNESS_SIGMAS_PX = ((1.0, 4.0), (3.0, 10.0))
_LBP_BINS = 10  # riu2 codes 0..8 for uniform patterns, 9 for all others
_SPECTRUM_EDGES = (1 / 64, 1 / 32, 1 / 16, 1 / 8, 1 / 4, 1 / 2)
_EPS = 1e-6


class NoContactError(ValueError):
    """Nothing visibly touches the gel in the frame (the message says how much changed)."""


@dataclass(frozen=True)
class FeatureParams:
    """Thresholds of the contact mask (stored in each model, so inference uses its own)."""

    threshold_grey: float = 6.0
    """Least mask magnitude (sum of |dB|, |dG|, |dR| of the smoothed change, grey levels)
    counted as contact; raise it for a noisier sensor."""
    relative_threshold: float = 0.12
    """Least mask magnitude as a fraction of the frame's 99.9th percentile."""
    mask_sigma_px: float = 1.5
    """Gaussian sigma of the signed change before the mask's magnitude."""
    smoothing_sigma_px: float = 1.0
    """Gaussian sigma of the features' magnitude (small: texture lives in the detail)."""
    min_contact_px: int = 150
    """Fewer contact pixels than this: no contact visible (about 0.6 mm2 on the Mini)."""
    min_blob_fraction: float = 0.1
    """Blobs smaller than this fraction of the largest are ignored (specks, loose grains)."""
    max_contact_fraction: float = 0.8
    """A change over more of the image than this is no contact but a dark frame, other lighting
    or a reference from another sensor (a 41 mm ball pressed 1.5 mm deep covers about half)."""

    def __post_init__(self) -> None:
        checks = (
            ("threshold_grey", self.threshold_grey > 0, "> 0"),
            ("relative_threshold", 0 <= self.relative_threshold < 1, "in [0, 1)"),
            ("smoothing_sigma_px", self.smoothing_sigma_px >= 0, ">= 0"),
            ("mask_sigma_px", self.mask_sigma_px >= 0, ">= 0"),
            ("min_contact_px", self.min_contact_px >= 1, ">= 1"),
            ("min_blob_fraction", 0 <= self.min_blob_fraction <= 1, "in [0, 1]"),
            ("max_contact_fraction", 0 < self.max_contact_fraction <= 1, "in (0, 1]"),
        )
        for name, ok, allowed in checks:
            if not ok or not math.isfinite(getattr(self, name)):
                raise ConfigFieldError(f"features.{name}", f"expected {allowed}, got {getattr(self, name)!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], key: str = "features") -> FeatureParams:
        """Parses the mapping stored in a model file (unknown keys are an error)."""
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigFieldError(
                f"{key}.{unknown[0]}", f"unknown feature parameter (known: {', '.join(sorted(known))})"
            )
        values: dict[str, Any] = {}
        for name, value in data.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigFieldError(f"{key}.{name}", f"expected a number, got {value!r}")
            try:
                number = float(value)
            except OverflowError:  # an integer beyond any float
                number = math.inf
            if name == "min_contact_px" and math.isfinite(number) and number != int(number):
                raise ConfigFieldError(f"{key}.{name}", f"expected a whole number of pixels, got {value!r}")
            values[name] = int(number) if name == "min_contact_px" and math.isfinite(number) else number
        return cls(**values)


@dataclass(frozen=True)
class Contact:
    """The difference of one frame and where it shows contact.

    Attributes:
        signed: float32 HxWx3 change against the reference, drift removed.
        magnitude: float32 HxW smoothed sum of absolute changes (grey levels).
        peak_grey: the largest magnitude the mask was thresholded on.
        mask: uint8 HxW, 255 where the gel is in contact.
        area_px: contact pixels.
        blobs: how many separate contact regions.
    """

    signed: np.ndarray
    magnitude: np.ndarray
    mask: np.ndarray
    area_px: int
    blobs: int
    peak_grey: float = 0.0


def as_bgr_image(image: np.ndarray, name: str) -> np.ndarray:
    """``image`` as float32 HxWx3 at the working size; ValueError for anything else."""
    if not isinstance(image, np.ndarray):
        raise ValueError(f"{name}: expected an HxWx3 BGR image array, got {type(image).__name__}")
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 8 or image.shape[1] < 8:
        raise ValueError(f"{name}: expected an HxWx3 BGR image, got an array of shape {image.shape}")
    if not (np.issubdtype(image.dtype, np.integer) or np.issubdtype(image.dtype, np.floating)):
        raise ValueError(f"{name}: expected uint8 or float pixels, got {image.dtype}")
    out = image.astype(np.float32, copy=False)
    if (out.shape[1], out.shape[0]) != WORK_SIZE_PX:
        out = cv2.resize(out, WORK_SIZE_PX, interpolation=cv2.INTER_AREA)
    return out


def difference(frame: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``frame - reference`` (float32 HxWx3 at the working size) minus uniform drift."""
    f = as_bgr_image(frame, "frame")
    r = as_bgr_image(reference, "reference")
    if frame.shape != reference.shape:
        raise ValueError(f"frame and reference differ in size: {frame.shape} vs {reference.shape}")
    diff = f - r
    grid = diff[::_DRIFT_STEP_PX, ::_DRIFT_STEP_PX].reshape(-1, 3)
    quiet = np.all(np.abs(grid) < _DRIFT_TRIM_GREY, axis=1)
    if np.any(quiet):
        diff -= grid[quiet].mean(axis=0).astype(np.float32)
    return diff


def contact_mask(frame: np.ndarray, reference: np.ndarray, params: FeatureParams | None = None) -> Contact:
    """The contact of ``frame`` against ``reference`` (see the module docstring, steps 1-3).

    Returns the contact even when it is too small to count; :func:`require_contact` raises.
    """
    p = params or FeatureParams()
    signed = difference(frame, reference)
    mag = np.abs(signed).sum(axis=2)
    if p.smoothing_sigma_px > 0:
        mag = cv2.GaussianBlur(mag, (0, 0), p.smoothing_sigma_px)
    smooth = cv2.GaussianBlur(signed, (0, 0), p.mask_sigma_px) if p.mask_sigma_px > 0 else signed
    mask_mag = np.abs(smooth).sum(axis=2)
    peak = float(np.percentile(mask_mag, 99.9))
    raw = (mask_mag > max(p.threshold_grey, p.relative_threshold * peak)).astype(np.uint8) * 255
    raw = cv2.morphologyEx(raw, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3)))
    raw = cv2.morphologyEx(raw, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9)))
    contours, _ = cv2.findContours(raw, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    mask = np.zeros(mag.shape, np.uint8)
    blobs = 0
    if contours:
        areas = [cv2.contourArea(c) for c in contours]
        largest = max(areas)
        keep = [
            c for c, a in zip(contours, areas, strict=True) if a >= p.min_blob_fraction * largest and a > 0
        ]
        cv2.drawContours(mask, keep, -1, 255, thickness=cv2.FILLED)
        blobs = len(keep)
    return Contact(signed, mag, mask, int(np.count_nonzero(mask)), blobs, float(mask_mag.max()))


def require_contact(contact: Contact, params: FeatureParams | None = None) -> None:
    """Raises :class:`NoContactError` unless ``contact`` is large enough to classify."""
    p = params or FeatureParams()
    share = contact.area_px / contact.mask.size
    if share > p.max_contact_fraction:
        raise NoContactError(
            f"no contact visible in the tactile frame: {100 * share:.0f}% of the image changed "
            f"(more than {100 * p.max_contact_fraction:.0f}%): a dark frame, changed lighting or "
            f"a reference of another sensor, not a contact"
        )
    if contact.area_px < p.min_contact_px:
        peak = contact.peak_grey
        raise NoContactError(
            f"no contact visible in the tactile frame: {contact.area_px} contact px "
            f"(need {p.min_contact_px}), largest change {peak:.0f} grey levels "
            f"(contact threshold {p.threshold_grey:g})"
        )


def feature_names() -> list[str]:
    """Names of the features of :func:`extract_features`, in order."""
    names = [
        "area_frac",
        "blobs",
        "major_frac",
        "minor_frac",
        "axis_ratio",
        "solidity",
        "circularity",
        "hu1",
        "hu2",
        "hu3",
        "hu4",
    ]
    names += [
        "mag_p10",
        "mag_p50",
        "mag_p90",
        "mag_p99",
        "mag_std",
        "ring_mean",
        "ring_ratio",
        "signed_b",
        "signed_g",
        "signed_r",
    ]
    names += [f"profile_{i}" for i in range(_PROFILE_BANDS)]
    names += [f"dog_{s:g}" for s in _DOG_SIGMAS_PX]
    names += [f"lbp{r}_{i}" for r in _LBP_RADII_PX for i in range(_LBP_BINS)]
    names += [f"spectrum_{i}" for i in range(len(_SPECTRUM_EDGES) - 1)]
    names += [f"coherence_{s:g}" for s in _TENSOR_SIGMAS_PX]
    for lo, _ in _BRIGHTNESS_SIGMAS_PX:
        names += [f"bright_skew_{lo:g}", f"bright_kurt_{lo:g}"]
    return names


def extract_features(
    frame: np.ndarray, reference: np.ndarray, params: FeatureParams | None = None
) -> np.ndarray:
    """The float64 feature vector of a frame (see :func:`feature_names`).

    Raises:
        NoContactError: nothing visibly touches the gel.
        ValueError: frame or reference is not an HxWx3 image.
    """
    p = params or FeatureParams()
    contact = contact_mask(frame, reference, p)
    require_contact(contact, p)
    return features_of(contact)


def features_of(contact: Contact) -> np.ndarray:
    """The feature vector of an (already checked) contact."""
    mask = contact.mask > 0
    mag = contact.magnitude
    parts = [
        _shape(contact),
        _intensity(contact, mask),
        _profile(mag, contact.mask),
        _texture(mag, contact.mask, contact.signed),
    ]
    out = np.concatenate(parts).astype(np.float64)
    return np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)


def _shape(contact: Contact) -> np.ndarray:
    h, w = contact.mask.shape
    m = cv2.moments(contact.mask, binaryImage=True)
    area = max(m["m00"], 1.0)
    mu20, mu02, mu11 = m["mu20"] / area, m["mu02"] / area, m["mu11"] / area
    common = np.sqrt(max((mu20 - mu02) ** 2 + 4 * mu11**2, 0.0))
    major = 4.0 * np.sqrt(max((mu20 + mu02 + common) / 2, 0.0))  # full axis of the equal-moment ellipse
    minor = 4.0 * np.sqrt(max((mu20 + mu02 - common) / 2, 0.0))
    contours, _ = cv2.findContours(contact.mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    points = np.concatenate(contours) if contours else np.zeros((1, 1, 2), np.int32)
    hull_area = max(cv2.contourArea(cv2.convexHull(points)), 1.0)
    perimeter = max(sum(cv2.arcLength(c, True) for c in contours), 1.0)
    hu = cv2.HuMoments(m).ravel()[:4]
    log_hu = -np.sign(hu) * np.log10(np.abs(hu) + 1e-30)
    return np.array(
        [
            contact.area_px / (h * w),
            np.log1p(contact.blobs),
            major / h,
            minor / h,
            minor / max(major, _EPS),
            min(contact.area_px / hull_area, 1.0),
            min(4 * np.pi * contact.area_px / perimeter**2, 1.5),
            *np.clip(log_hu, 0.0, 30.0),
        ]
    )


def _intensity(contact: Contact, mask: np.ndarray) -> np.ndarray:
    mag = contact.magnitude
    inside = mag[mask]
    p10, p50, p90, p99 = np.percentile(inside, (10, 50, 90, 99))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * _RING_PX + 1, 2 * _RING_PX + 1))
    ring = (cv2.dilate(contact.mask, kernel) > 0) & ~mask
    ring_mean = float(mag[ring].mean()) if np.any(ring) else 0.0
    mean = float(inside.mean()) + _EPS
    signed = contact.signed[mask].mean(axis=0) / mean
    return np.array([p10, p50, p90, p99, inside.std(), ring_mean, ring_mean / mean, *signed])


def _profile(mag: np.ndarray, mask: np.ndarray) -> np.ndarray:
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, 3)
    inside = mask > 0
    rel = dist[inside] / max(float(dist.max()), _EPS)
    values = mag[inside]
    band = np.minimum((rel * _PROFILE_BANDS).astype(int), _PROFILE_BANDS - 1)
    sums = np.bincount(band, weights=values, minlength=_PROFILE_BANDS)
    counts = np.bincount(band, minlength=_PROFILE_BANDS)
    means = np.where(counts > 0, sums / np.maximum(counts, 1), 0.0)
    return means / (float(values.mean()) + _EPS)


def _texture(mag: np.ndarray, mask: np.ndarray, signed: np.ndarray) -> np.ndarray:
    core = cv2.erode(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7)))
    if np.count_nonzero(core) < 16:
        core = mask
    inside = core > 0
    mean = float(mag[inside].mean()) + _EPS
    blurred = [mag] + [cv2.GaussianBlur(mag, (0, 0), s) for s in _DOG_SIGMAS_PX]
    dog = [float(np.abs(a - b)[inside].mean()) / mean for a, b in itertools.pairwise(blurred)]
    band = blurred[1] - blurred[-1]
    lbp = [_lbp_histogram(blurred[1], inside, r) for r in _LBP_RADII_PX]
    coherence = [_coherence(blurred[1], inside, s) for s in _TENSOR_SIGMAS_PX]
    brightness = signed.sum(axis=2)
    moments = [_shape_moments(_band_pass(brightness, lo, hi), inside) for lo, hi in _BRIGHTNESS_SIGMAS_PX]
    return np.concatenate([dog, *lbp, _spectrum(band, core), coherence, *moments])


def _band_pass(image: np.ndarray, lo_px: float, hi_px: float) -> np.ndarray:
    return cv2.GaussianBlur(image, (0, 0), lo_px) - cv2.GaussianBlur(image, (0, 0), hi_px)


def _coherence(image: np.ndarray, inside: np.ndarray, sigma_px: float) -> float:
    """Mean structure-tensor coherence ``(l1 - l2) / (l1 + l2)`` over ``inside``, energy-weighted."""
    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=3)
    jxx = cv2.GaussianBlur(gx * gx, (0, 0), sigma_px)[inside]
    jyy = cv2.GaussianBlur(gy * gy, (0, 0), sigma_px)[inside]
    jxy = cv2.GaussianBlur(gx * gy, (0, 0), sigma_px)[inside]
    trace = jxx + jyy
    diff = np.sqrt((jxx - jyy) ** 2 + 4 * jxy * jxy)
    return float(diff.sum() / max(float(trace.sum()), _EPS))


def _shape_moments(values: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Skewness and excess kurtosis of ``values`` over ``inside`` (0 for a flat region)."""
    v = values[inside].astype(np.float64)
    v = v - v.mean()
    sd = float(np.sqrt(np.mean(v * v)))
    if sd < 1e-3:
        return np.zeros(2)
    z = v / sd
    return np.array([np.mean(z**3), np.mean(z**4) - 3.0])


def _lbp_histogram(image: np.ndarray, inside: np.ndarray, r: int) -> np.ndarray:
    """Rotation-invariant uniform LBP (riu2) histogram of ``image`` over ``inside`` at radius ``r``."""
    padded = cv2.copyMakeBorder(image, r, r, r, r, cv2.BORDER_REFLECT)
    h, w = image.shape
    bits = []
    for k in range(8):
        a = 2 * np.pi * k / 8
        dy, dx = -r * np.sin(a), r * np.cos(a)
        # Sub-pixel neighbours by remapping (bilinear), as the diagonal ones fall between pixels.
        map_x = (np.arange(w, dtype=np.float32) + r + np.float32(dx))[None, :].repeat(h, 0)
        map_y = (np.arange(h, dtype=np.float32) + r + np.float32(dy))[:, None].repeat(w, 1)
        neighbour = cv2.remap(padded, map_x, map_y, cv2.INTER_LINEAR)
        bits.append(neighbour >= image)
    stack = np.stack(bits).astype(np.int8)
    ones = stack.sum(axis=0)
    transitions = np.abs(np.diff(np.concatenate([stack, stack[:1]]), axis=0)).sum(axis=0)
    code = np.where(transitions <= 2, ones, 9)
    hist = np.bincount(code[inside], minlength=_LBP_BINS).astype(np.float64)
    return hist / max(hist.sum(), 1.0)


def _spectrum(band: np.ndarray, core: np.ndarray) -> np.ndarray:
    """Share of the band-passed contact's power in octave bands of spatial frequency."""
    ys, xs = np.nonzero(core)
    crop = band[ys.min() : ys.max() + 1, xs.min() : xs.max() + 1] * (
        core[ys.min() : ys.max() + 1, xs.min() : xs.max() + 1] > 0
    )
    crop = crop - crop.mean()
    size = 256
    padded = np.zeros((size, size), np.float32)
    ch, cw = min(crop.shape[0], size), min(crop.shape[1], size)
    padded[:ch, :cw] = crop[:ch, :cw]
    power = np.abs(np.fft.rfft2(padded)) ** 2
    fy = np.fft.fftfreq(size)[:, None]
    fx = np.fft.rfftfreq(size)[None, :]
    freq = np.sqrt(fx * fx + fy * fy)
    edges = np.asarray(_SPECTRUM_EDGES)
    shares = np.array([power[(freq >= lo) & (freq < hi)].sum() for lo, hi in itertools.pairwise(edges)])
    return shares / max(float(shares.sum()), _EPS)
