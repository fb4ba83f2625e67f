"""Contact mask, area, centroid and ellipse of a GelSight frame against its reference.

Two methods, chosen by ``tactile.contact.method``:

``difference`` (the default; no calibration). Tuned on real GelSight Mini frames (balls,
an embossed digit, a flat cuboid on a marker gel) and on rendered ones:

1. Frame and reference are shrunk to half size (160x120, area averaging: it halves the
   sensor noise and quarters the work).
2. **Markers** (``markers``): dark dots are found in the reference *and* in the frame, each on
   its own, as small dark blobs (a black top-hat over ``marker_size_px`` above
   ``marker_contrast_grey``: a broad dark slope is no blob), grown by ``marker_dilate_px`` to
   cover their halo, and filled in each image from the colour around them (normalised
   convolution over blocks). Markers thus never count as contact, even when they moved with the
   gel or the reference comes from another session with shifted markers.
3. **Difference** ``frame - reference`` per channel, minus the illumination drift
   (``drift_compensation``): a quadratic surface per channel fitted robustly to a sparse grid
   (samples far off the fit are contact and are dropped, two rounds), which follows LEDs
   warming up, a reference a few grey levels off and a gentle gradient across the gel. It
   starts from the samples that changed little, or, when fewer than half did (a reference of
   another session), from those near the median change: that session's offset, not contact.
4. The signed difference is Gaussian-smoothed over ``smoothing_px`` (noise averages out before
   the magnitude is taken) and the magnitude is the sum of the absolute B, G, R changes.
5. **Threshold**: a pixel is in contact where the magnitude exceeds ``threshold_grey``, the
   frame's own noise floor (the lower quartile of the magnitude plus ``noise_factor`` times its
   spread down to the 5th percentile, so a reference that fits poorly raises the bar instead
   of reading everywhere, while contact over up to three quarters of the frame does not)
   and ``relative_threshold`` times the largest magnitude within ``local_max_px`` (this cuts
   the gel's gentle sag around a small, sharp press at its steep rim).
6. **Texture** (``texture_grey``; only when the noise floor of step 5 rose above
   ``threshold_grey``, i.e. the reference fits the frame poorly): an imprint whose mean colour
   matches another session's shading still shows its fine texture. The mean absolute detail
   finer than one pyramid level (B, G, R summed, markers of both images left out, at quarter
   size) above ``texture_grey`` and 1.8 times the frame's typical texture, in regions wider
   than a contact rim's own band and away from the band around the clear (twice the floor)
   colour change, is contact too.
7. A closing over ``close_px`` joins rim fragments; every outer contour of at least
   ``min_blob_px`` is filled, so the flat, low-contrast top of a press counts with its rim:
   a rigid imprint reads its whole extent. When the reference fits poorly (as in step 6) a
   region must also hold a pixel of twice the floor (or of texture): the weak patches such a
   reference leaves are dropped.

``depth`` (the paper's method): the same marker filling and drift removal, then a per-sensor
colour-to-slope table (:class:`~bt_gripper.perception.depth.DepthCalibration`, made by
``calibrate-tactile`` from presses of a ball of known size) turns the difference into surface
slopes, a DCT Poisson solve integrates them to a depth map in mm, and contact is
``depth > depth_threshold_mm``, filled and cleaned as above.

The area is the pixel count of the full-size (320x240) mask, so it is in pixels of the
delivered frame whatever the working size (``c_desired`` keeps its meaning), and in mm^2 via
``mm_per_px``. Centroid and ellipse come from the mask's first and second moments: a filled
ellipse with semi-axes a, b has second central moments a^2/4 and b^2/4, so the axes are exact
for elliptic contacts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np

from .config import ContactParams
from .depth import DepthCalibration, DepthReconstructor
from .reference import Reference, check_frame

WORK_SCALE = 2  # the frame is processed at 1/2 size
_DRIFT_STEP = 8  # drift samples: means of 8x8 blocks of the half-size image (20x15 of them)
_DRIFT_ROUNDS = 2
_DRIFT_TRIM_FLOOR_GREY = 6.0  # samples off the fit by more than this (or 2.5 MADs) are contact
_DRIFT_START_GREY = 24.0  # first drift round: samples changed less than this (B+G+R)
_INPAINT_SIGMA = 3.0  # px of the half-size image: a little wider than a dilated marker
_MIN_MARKERS = 4  # fewer dark blobs than this in the reference: a gel without markers
_STRONG_FACTOR = 2.0  # a region needs a pixel this many times the contact floor (or texture)
_TEXTURE_GAIN = 1.8  # ... and at least this times the frame's typical (lower-quartile) texture
_TEXTURE_SPREAD = 2.5  # ... plus this times its spread below
_TEXTURE_BAND = 7  # quarter-size px: a rim's own high-pass response reaches this far (diameter)
_TEXTURE_OPEN = 7  # quarter-size px: textured regions narrower than this are left out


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
        working_mask: uint8, 255 in contact, at the working size (a whole fraction of the
            frame's size, ``frame_size_px``).
        frame_size_px: ``(width, height)`` of the frame.
        area_px: pixels in contact, at the frame's size.
        area_mm2: the same on the gel.
        centroid_px: ``(x, y)`` of the contact, None without contact.
        ellipse: the moment ellipse of the contact, None without contact.
        blobs: how many separate contact regions were kept.
        peak_grey: the largest (smoothed) colour-change magnitude, grey levels.
        max_depth_mm: the deepest indentation (``depth`` method only, else None).
    """

    working_mask: np.ndarray = field(repr=False)
    frame_size_px: tuple[int, int]
    area_px: int
    area_mm2: float
    centroid_px: tuple[float, float] | None
    ellipse: Ellipse | None
    blobs: int
    peak_grey: float
    max_depth_mm: float | None = None

    @cached_property
    def mask(self) -> np.ndarray:
        """uint8 HxW (the frame's size), 255 in contact.

        Made on first use (then kept): the nearest-neighbour enlargement of
        ``working_mask``, each working pixel a block of the frame. A control loop that reads
        only the area, centroid or ellipse never pays for it.
        """
        w, h = self.frame_size_px
        if self.working_mask.shape == (h, w):
            return self.working_mask
        if self.area_px == 0:
            return np.zeros((h, w), np.uint8)
        return cv2.resize(self.working_mask, (w, h), interpolation=cv2.INTER_NEAREST)


def _ellipse_kernel(size_px: int) -> np.ndarray:
    size = max(1, int(size_px))
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))


def _half_odd(size_px: int) -> int:
    """A full-size odd kernel size at the working scale (odd, at least 1)."""
    return max(1, (size_px // WORK_SCALE) | 1)


class MarkerFiller:
    """Finds a gel's dark markers in an image shrunk by ``scale`` and fills them from around them."""

    def __init__(self, params: ContactParams, *, scale: int = WORK_SCALE) -> None:
        def size(px: int) -> int:
            return max(1, (px // scale) | 1)

        # A square window (separable, so cheap) finds round dots as well as a disc would.
        n = size(params.marker_size_px)
        self._tophat = cv2.getStructuringElement(cv2.MORPH_RECT, (n, n))
        self._grow = _ellipse_kernel(size(params.marker_dilate_px))
        self._contrast = params.marker_contrast_grey
        self._sigma = _INPAINT_SIGMA * WORK_SCALE / scale

    def mask(self, image_u8: np.ndarray) -> np.ndarray:
        """uint8 mask (255) of the markers in a BGR uint8 image, grown to cover their halo."""
        grey = cv2.cvtColor(image_u8, cv2.COLOR_BGR2GRAY)
        hat = cv2.morphologyEx(grey, cv2.MORPH_BLACKHAT, self._tophat)
        dark = cv2.compare(hat, self._contrast, cv2.CMP_GT)
        return cv2.dilate(dark, self._grow)

    def fill(self, image: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """``image`` (float32 HxWx3) with the masked pixels replaced by the colour around them."""
        return fill_masked(image, mask, self._sigma)

    def fill_u8(self, image_u8: np.ndarray, mask: np.ndarray, out: np.ndarray | None = None,
                scratch: np.ndarray | None = None) -> np.ndarray:
        """:meth:`fill` of ``image_u8.astype(float32)`` (the same values), without its float
        masking pass and copy: the masking is done on the 8-bit image, and the fill goes
        into the converted image. ``out`` and ``scratch`` (float32 HxWx3, optional) are
        work buffers: the result is written into ``out``; ``scratch`` is overwritten."""
        if out is None:
            out = np.empty(image_u8.shape, np.float32)
        if scratch is None:
            scratch = np.empty(image_u8.shape, np.float32)
        valid = cv2.compare(mask, 0, cv2.CMP_EQ)
        # 0/255 masking commutes with the exact uint8 -> float32 conversion.
        # (An unmasked AND with the 3-channel mask: OpenCV's masked variant costs 3-6 times more.)
        np.copyto(scratch, cv2.bitwise_and(image_u8, cv2.cvtColor(valid, cv2.COLOR_GRAY2BGR)))
        np.copyto(out, image_u8)
        cv2.copyTo(_fill_values(scratch, valid, self._sigma, scratch), mask, out)
        return out

    @staticmethod
    def count(mask: np.ndarray) -> int:
        return cv2.connectedComponents(mask)[0] - 1


def fill_masked(image: np.ndarray, mask: np.ndarray, sigma_px: float = _INPAINT_SIGMA) -> np.ndarray:
    """``image`` (float32 HxWx3) with the pixels under ``mask`` filled by the mean colour of the
    unmasked pixels around them (normalised convolution over blocks about 1.3 sigma wide)."""
    valid = cv2.compare(mask, 0, cv2.CMP_EQ)
    out = image.copy()
    cv2.copyTo(_fill_values(cv2.bitwise_and(image, image, mask=valid), valid, sigma_px), mask, out)
    return out


def _fill_values(masked: np.ndarray, valid: np.ndarray, sigma_px: float,
                 out: np.ndarray | None = None) -> np.ndarray:
    """The fill colour at every pixel (float32 HxWx3, into ``out`` if given, which may be
    ``masked`` itself): the mean of the ``valid`` pixels of ``masked`` (the image, 0 where
    not valid) around it."""
    # Normalised convolution on a grid of blocks sigma wide (area averaging), then
    # interpolated back: the same fill for a dot's few pixels as a Gaussian window, at a tenth
    # of the cost (OpenCV arithmetic throughout: numpy broadcasting over 3 channels is slow).
    # The weights are 0 or 1, so weighting is masking (no float multiply of 3 channels).
    h, w = valid.shape
    # Blocks of about 2/3 sigma (a whole fraction of the image: the fast area-averaging path),
    # each pooling a 5x5 neighbourhood: a window about 3 sigma wide, which always reaches past
    # a marker to the gel around it.
    block = max(2, round(sigma_px / 1.5))
    grid = (max(2, w // block), max(2, h // block))
    total = cv2.blur(cv2.resize(masked, grid, interpolation=cv2.INTER_AREA), (5, 5))
    norm = cv2.resize(valid, grid, interpolation=cv2.INTER_AREA).astype(np.float32)
    norm = cv2.max(cv2.blur(norm, (5, 5)), 0.255)
    return cv2.resize(cv2.divide(total, cv2.cvtColor(norm, cv2.COLOR_GRAY2BGR), scale=255.0), (w, h),
                      dst=out, interpolation=cv2.INTER_LINEAR)


class _Drift:
    """Robust quadratic illumination drift per channel, fitted on a coarse grid of block means."""

    def __init__(self, shape: tuple[int, int]) -> None:
        h, w = shape
        # Block means (area averaging) are the samples: less noise than single pixels, and
        # one resize instead of a strided gather.
        self._grid = (max(4, w // _DRIFT_STEP), max(3, h // _DRIFT_STEP))
        gw, gh = self._grid
        cy = (np.arange(gh) + 0.5) / gh - 0.5
        cx = (np.arange(gw) + 0.5) / gw - 0.5
        gy, gx = np.meshgrid(cy, cx, indexing="ij")
        self._design = _quadratic(gx.ravel(), gy.ravel()).astype(np.float64)
        self._size = (w, h)
        self._ridge = np.eye(6) * 1e-6
        self._ones = np.ones(3)

    def remove(self, diff: np.ndarray, excluded: np.ndarray | None,
               scratch: np.ndarray | None = None) -> np.ndarray:
        """``diff`` minus its fitted drift (in place; ``scratch``, a work buffer of diff's
        shape and type, is overwritten)."""
        samples = cv2.resize(diff, self._grid, interpolation=cv2.INTER_AREA).reshape(-1, 3).astype(np.float64)
        design = self._design
        if excluded is not None:
            # Blocks mostly covered by markers are left out (their fill is an interpolation).
            cover = cv2.resize(excluded, self._grid, interpolation=cv2.INTER_AREA).ravel()
            keep = cover < 128
            if not keep.all():  # (boolean indexing costs several microseconds: only if needed)
                samples, design = samples[keep], design[keep]
        count = len(samples)
        if count < 12:
            return diff
        # Start from the samples that changed little (drift is a few grey levels; contact
        # more), so that contact over most of the frame does not become the "drift"; only if
        # too few are quiet (a badly matching reference) start from all of them.
        # (count_nonzero: the boolean sums below are a tenth of the cost of .sum(); the sums of
        # |B|, |G|, |R| are products with ones: numpy's sum over a row of three costs 4 times.)
        ones = self._ones
        use = np.abs(samples) @ ones < _DRIFT_START_GREY
        quiet = np.count_nonzero(use)
        if quiet < count // 2:
            # Too few quiet samples: a reference of another session is off by more than a few
            # grey levels nearly everywhere. Then the quiet ones are those near the typical
            # (median) change, which is that session's offset, not contact; only if even
            # those are few (a frame mostly in contact) start from all samples.
            centred = np.abs(samples - _median_rows(samples)) @ ones < _DRIFT_START_GREY
            near_median = np.count_nonzero(centred)
            if near_median > quiet:
                use, quiet = centred, near_median
            if quiet < count // 4:
                use[:] = True
        coef = np.zeros((6, 3))
        for round_ in range(_DRIFT_ROUNDS):
            n = int(np.count_nonzero(use))
            if n < 12:
                break
            # Normal equations of the 6-term fit over the samples in use (Cholesky; far
            # cheaper than an SVD at this size, and well conditioned).
            weighted = design * use[:, None]
            gram = weighted.T @ design
            gram += self._ridge
            coef = cv2.solve(gram, weighted.T @ samples, flags=cv2.DECOMP_CHOLESKY)[1]
            if round_ == _DRIFT_ROUNDS - 1:
                break  # the last fit is kept: no trimming after it
            residual = np.abs(samples - design @ coef) @ ones
            spread = float(np.partition(residual[use], n // 2)[n // 2])
            use = residual < max(_DRIFT_TRIM_FLOOR_GREY, 2.5 * spread)
        # The fitted surface at the grid's own points, interpolated up (bilinear: exact to a
        # hundredth of a grey level for a surface this smooth, and far cheaper than per pixel).
        coarse = (self._design @ coef).astype(np.float32).reshape(self._grid[1], self._grid[0], 3)
        drift = cv2.resize(coarse, self._size, dst=scratch, interpolation=cv2.INTER_LINEAR)
        return cv2.subtract(diff, drift, dst=diff)


def _median_rows(samples: np.ndarray) -> np.ndarray:
    """``np.median(samples, axis=0)`` (the same values) from one sort: several times cheaper
    for a few hundred rows."""
    ordered = np.sort(samples, axis=0)
    n = len(ordered)
    if n % 2:
        return ordered[n // 2]
    return (ordered[n // 2 - 1] + ordered[n // 2]) / 2.0


def _low_quantiles(sample: np.ndarray) -> tuple[float, float]:
    """The 5th percentile and the lower quartile of ``sample`` (1-D): its ``n // 20``-th and
    ``n // 4``-th smallest values.

    Two single partitions (the second over the lower quarter only): numpy's partition with
    two positions at once costs four times as much, for the same values.
    """
    n = sample.size
    part = np.partition(sample, n // 4)
    # part[:n // 4 + 1] holds the n // 4 + 1 smallest values, so the n // 20-th among them.
    return float(np.partition(part[:n // 4 + 1], n // 20)[n // 20]), float(part[n // 4])


def _quadratic(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.column_stack([np.ones_like(u), u, v, u * u, u * v, v * v]).astype(np.float32)


class _Shared:
    """The last frame measured by any of the detectors of one reference and settings, and its
    measurement: two skills reading the same frame in one tick (the MPC holding the grip
    while the rub watches the contact) measure it once."""

    def __init__(self, reference: np.ndarray, params: ContactParams, mm_per_px: float,
                 calibration: DepthCalibration | None) -> None:
        self.reference, self.params, self.mm_per_px, self.calibration = (
            reference, params, mm_per_px, calibration)
        self.last: tuple[np.ndarray, ContactMeasurement] | None = None  # one assignment: thread-safe

    def serves(self, reference: np.ndarray, params: ContactParams, mm_per_px: float,
               calibration: DepthCalibration | None) -> bool:
        return (self.calibration is calibration and self.mm_per_px == mm_per_px
                and self.params == params and self.reference.shape == reference.shape
                and (self.reference is reference or np.array_equal(self.reference, reference)))


_SHARED: list[_Shared] = []  # the last few (reference, settings) seen, newest last
_SHARED_KEPT = 4


def _shared_for(reference: np.ndarray, params: ContactParams, mm_per_px: float,
                calibration: DepthCalibration | None) -> _Shared:
    for shared in reversed(_SHARED):
        if shared.serves(reference, params, mm_per_px, calibration):
            return shared
    shared = _Shared(reference, params, mm_per_px, calibration)
    _SHARED.append(shared)
    del _SHARED[:-_SHARED_KEPT]
    return shared


def _immutable(frame: np.ndarray) -> bool:
    """True for a read-only array that owns its pixels (the cameras' frames): no one can have
    changed it since it was measured, so the same object is the same image."""
    return not frame.flags.writeable and frame.base is None


class ContactDetector:
    """Measures contact in frames of one sensor against a fixed reference.

    Holds work buffers reused by every call: one detector per thread. ``calibration`` is
    needed (and only used) with ``params.method == "depth"``.

    Detectors of equal references and settings share their last measurement: measuring a
    read-only frame (a camera's) that another of them has just measured returns that
    measurement (the same object) instead of measuring it again.
    """

    def __init__(self, reference: Reference, params: ContactParams, *, mm_per_px: float,
                 calibration: DepthCalibration | None = None) -> None:
        if not mm_per_px > 0:
            raise ValueError(f"mm_per_px: expected a value > 0, got {mm_per_px!r}")
        if params.method == "depth" and calibration is None:
            raise ValueError("method depth: a calibration (calibrate-tactile) is needed")
        self.reference = reference
        self.params = params
        self.mm_per_px = mm_per_px
        h, w, _ = reference.shape
        self._full = (w, h)
        self._half = (max(8, w // WORK_SCALE), max(8, h // WORK_SCALE))
        self._quarter = (max(4, self._half[0] // 2), max(4, self._half[1] // 2))
        self._texture_grow = _ellipse_kernel(3)
        self._texture_band = _ellipse_kernel(_TEXTURE_BAND)
        self._texture_open = _ellipse_kernel(_TEXTURE_OPEN)
        ref_u8 = np.clip(np.rint(reference.mean_bgr), 0, 255).astype(np.uint8)
        ref_half_u8 = cv2.resize(ref_u8, self._half, interpolation=cv2.INTER_AREA)
        self._ref_half = cv2.resize(reference.mean_bgr, self._half, interpolation=cv2.INTER_AREA)
        self._markers: MarkerFiller | None = None
        self._ref_markers: np.ndarray | None = None
        if params.markers:
            filler = MarkerFiller(params)
            dots = filler.mask(ref_half_u8)
            if filler.count(dots) >= _MIN_MARKERS:
                self._markers, self._ref_markers = filler, dots
                self._ref_half = filler.fill(self._ref_half, dots)
        smooth = cv2.GaussianBlur(self._ref_half, (0, 0), 8.0)
        self._gain = (smooth.reshape(-1, 3).mean(axis=0) / np.maximum(smooth, 8.0)).astype(np.float32)
        self._drift = _Drift((self._half[1], self._half[0])) if params.drift_compensation else None
        size = _half_odd(params.local_max_px)
        self._local_max = cv2.getStructuringElement(cv2.MORPH_RECT, (size, size))
        self._close = _ellipse_kernel(_half_odd(params.close_px))
        self._sigma = params.smoothing_px / WORK_SCALE
        size = 2 * math.ceil(2.0 * self._sigma) + 1
        self._smooth_kernel = (size, size)
        self._sum_bgr = np.ones((1, 3), np.float32)
        self._pyr_kernel = np.float32([1, 4, 6, 4, 1]) / np.float32(16)
        # Work buffers of the working size, reused by every frame (fewer fresh allocations and
        # a working set that stays in cache): the filled frame, the difference, the smoothed
        # difference and one scratch image.
        work = (self._half[1], self._half[0], 3)
        self._image_buf, self._diff_buf, self._smooth_buf, self._work_buf = (
            np.empty(work, np.float32) for _ in range(4))
        self._min_blob = params.min_blob_px / (WORK_SCALE * WORK_SCALE)
        self._depth = (DepthReconstructor(calibration, self._half, mm_per_px * w / self._half[0])
                       if params.method == "depth" and calibration is not None else None)
        self._shared = _shared_for(reference.mean_bgr, params, mm_per_px, calibration)

    @property
    def illumination_gain(self) -> np.ndarray:
        """Per-pixel, per-channel factor that evens out the LEDs' falloff across the gel
        (the reference's mean brightness over its local brightness, float32 HxWx3 at the
        working size): a slope changes the colour in proportion to the light reaching it."""
        return self._gain

    @property
    def marker_gel(self) -> bool:
        """True when the reference shows markers (they are filled before measuring)."""
        return self._markers is not None

    def difference(self, frame: np.ndarray) -> np.ndarray:
        """The half-size signed difference (float32 BGR, a new array), markers filled, drift
        removed."""
        return self._difference(frame)[0].copy()

    def _difference(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The difference (in a work buffer, overwritten by the next call) and the markers of
        frame and reference together (None: no markers)."""
        check_frame(frame, "frame", self.reference.shape)
        small = cv2.resize(frame, self._half, interpolation=cv2.INTER_AREA)
        excluded = None
        image, diff, scratch = self._image_buf, self._diff_buf, self._work_buf
        if self._markers is not None and self._ref_markers is not None:
            dots = self._markers.mask(small)
            self._markers.fill_u8(small, dots, image, scratch)
            excluded = cv2.bitwise_or(dots, self._ref_markers)
            cv2.subtract(image, self._ref_half, dst=diff)
        else:
            # Converted and subtracted in one pass (the uint8 values convert exactly).
            cv2.subtract(small, self._ref_half, dst=diff, dtype=cv2.CV_32F)
        if self._drift is not None:
            self._drift.remove(diff, excluded, scratch)
        return diff, excluded

    def texture(self, diff: np.ndarray, excluded: np.ndarray | None) -> np.ndarray:
        """Local fine texture of the difference (float32, quarter size): the mean absolute
        detail finer than one pyramid level (a 5-tap Gaussian down and up) summed over B, G, R,
        markers left out.

        A smooth session or illumination change has none; a textured imprint (print lines,
        a rough or patterned surface) has it even where its mean colour matches the reference.
        """
        h, w = diff.shape[:2]
        # |diff - low| in one pass (absdiff rounds the difference as subtract does).
        low = cv2.pyrUp(self._pyr_down(diff), dst=self._work_buf, dstsize=(w, h))
        energy = cv2.transform(cv2.absdiff(diff, low, dst=low), self._sum_bgr)
        if excluded is None:
            return cv2.blur(self._pyr_down(energy), (3, 3))
        # 0 or 1 (255 / 255 is exactly 1 here as in float32).
        weight = cv2.multiply(cv2.compare(cv2.dilate(excluded, self._texture_grow), 0, cv2.CMP_EQ),
                              1.0 / 255.0, dtype=cv2.CV_32F)
        # Quarter size (Gaussian pyramid), then a normalised 3x3 mean: blocks under a marker
        # take the texture of the gel around them.
        total = cv2.blur(self._pyr_down(cv2.multiply(energy, weight)), (3, 3))
        share = cv2.blur(self._pyr_down(weight), (3, 3))
        energy = cv2.divide(total, cv2.max(share, 0.05))
        # Blocks (nearly) all under markers know no texture: the gel's typical one, so that
        # they neither make contact nor bias the noise floor.
        blind = cv2.compare(share, 0.02, cv2.CMP_LT)
        if cv2.countNonZero(blind):
            energy[blind > 0] = cv2.mean(energy, mask=cv2.bitwise_not(blind))[0]
        return energy

    def _pyr_down(self, image: np.ndarray) -> np.ndarray:
        """``cv2.pyrDown`` of a working-size image to quarter size, to float rounding: the
        same 5-tap Gaussian with reflected border, then every second pixel.

        OpenCV runs pyrDown on its thread pool whatever the size; waking the pool costs more
        than this filter at 160x120 on a loaded machine (tens of microseconds per call)."""
        k = self._pyr_kernel
        blurred = cv2.sepFilter2D(image, -1, k, k, borderType=cv2.BORDER_REFLECT_101)
        return cv2.resize(blurred, self._quarter, interpolation=cv2.INTER_NEAREST)

    def magnitude(self, frame: np.ndarray) -> np.ndarray:
        """The smoothed colour-change magnitude (float32, half size), grey levels summed over B, G, R."""
        return self._magnitude(self._difference(frame)[0])

    def _smoothed(self, diff: np.ndarray) -> np.ndarray:
        """The signed difference smoothed over ``smoothing_px`` (a kernel to 2 sigma: the
        default 9-tap one costs twice as much for the same averaging of noise)."""
        if self._sigma > 0:
            return cv2.GaussianBlur(diff, self._smooth_kernel, self._sigma, dst=self._smooth_buf)
        return diff

    def _magnitude(self, diff: np.ndarray) -> np.ndarray:
        return self._abs_sum(self._smoothed(diff))

    def _abs_sum(self, smooth: np.ndarray) -> np.ndarray:
        return cv2.transform(cv2.absdiff(smooth, 0.0, dst=self._work_buf), self._sum_bgr)

    def depth_mm(self, frame: np.ndarray) -> np.ndarray:
        """The reconstructed indentation (float32 mm, half size); ``depth`` method only."""
        if self._depth is None:
            raise ValueError("depth_mm: the detector was not made with method depth")
        diff = self._difference(frame)[0]
        magnitude = self._magnitude(diff)
        return self._depth.depth_mm(diff * self._gain, magnitude > self._floor(magnitude))

    def measure(self, frame: np.ndarray) -> ContactMeasurement:
        """The contact in ``frame`` (HxWx3 uint8 BGR of the reference's shape)."""
        last = self._shared.last
        if last is not None and last[0] is frame:
            return last[1]
        result = self._measure(frame)
        if _immutable(frame):
            self._shared.last = (frame, result)
        return result

    def _measure(self, frame: np.ndarray) -> ContactMeasurement:
        diff, excluded = self._difference(frame)
        smooth = self._smoothed(diff)
        magnitude = self._abs_sum(smooth)
        peak = float(magnitude.max())
        max_depth = None
        if self._depth is not None:
            depth = self._depth.depth_mm(diff * self._gain, magnitude > self._floor(magnitude))
            max_depth = float(depth.max())
            raw = cv2.compare(depth, self.params.depth_threshold_mm, cv2.CMP_GT)
        else:
            floor = self._floor(magnitude)
            if floor <= self.params.threshold_grey:
                if peak <= floor:
                    return self._empty(peak, max_depth)  # no pixel above the floor: no region
                return self._measurement(self._difference_mask(magnitude, floor), peak, max_depth)
            raw = self._difference_mask(magnitude, floor)
            # The frame's noise floor rose above threshold_grey: the reference fits the frame
            # poorly (one of another session, heavy drift). Then an imprint whose mean colour
            # matches the reference's shading can hide in the colour change, so its texture is
            # looked at too; and the weak patches such a reference leaves are told from contact
            # by a clear core (a pixel of twice the floor, or texture). With a matching
            # reference neither applies: a light first touch is weak everywhere and is contact.
            strong = cv2.compare(magnitude, _STRONG_FACTOR * floor, cv2.CMP_GE)
            textured = self._texture_mask(diff, excluded, strong) if self.params.texture_grey > 0 else None
            if textured is not None:
                raw = cv2.bitwise_or(raw, textured)
                strong = cv2.bitwise_or(strong, textured)
            elif peak <= floor:
                return self._empty(peak, max_depth)  # nothing above the floor, no texture
            return self._measurement(raw, peak, max_depth, strong)
        return self._measurement(raw, peak, max_depth)

    def _texture_mask(self, diff: np.ndarray, excluded: np.ndarray | None,
                      rims: np.ndarray) -> np.ndarray | None:
        """Broad textured regions away from the colour change's clear contact (half size,
        uint8; None when nothing is textured enough).

        A contact's rim is a sharp colour step, which the high-pass also sees: a band about a
        texture window wide on both sides of the rim. Texture within that band of ``rims``
        (the pixels of a clearly strong colour change: a poorly matching reference's weak
        patches, which wander with every grey level of drift, do not count) is left out; the
        rest, opened so that only regions wider than a rim band stay, is contact.
        """
        energy = self.texture(diff, excluded)
        floor = self.params.texture_grey
        if float(energy.max()) <= floor:
            return None
        low, quartile = _low_quantiles(energy.ravel())
        floor = max(floor, _TEXTURE_GAIN * quartile, quartile + _TEXTURE_SPREAD * (quartile - low))
        textured = cv2.compare(energy, floor, cv2.CMP_GT)
        # Only where most of a block reads clear contact (specks at marker edges do not count).
        near = cv2.compare(cv2.resize(rims, self._quarter, interpolation=cv2.INTER_AREA), 127, cv2.CMP_GT)
        near = cv2.dilate(near, self._texture_band)
        seeds = cv2.bitwise_and(textured, cv2.compare(near, 0, cv2.CMP_EQ))
        seeds = cv2.morphologyEx(seeds, cv2.MORPH_OPEN, self._texture_open)
        if not cv2.countNonZero(seeds):
            return None  # no broad textured region: nothing to grow back
        # A broad region is grown back over the band (within the texture): it then meets the
        # colour change's contact instead of stopping a band short of it.
        grown = cv2.bitwise_and(cv2.dilate(seeds, self._texture_band), textured)
        return cv2.resize(grown, self._half, interpolation=cv2.INTER_NEAREST)

    def _floor(self, magnitude: np.ndarray) -> float:
        """The lowest magnitude that is contact: the absolute floor or the frame's noise floor.

        The noise floor is read off the quiet part of the frame, the lower quartile of the
        magnitude and its spread below it: it holds while contact covers up to three quarters
        of the frame.
        """
        low, quartile = _low_quantiles(magnitude[::4, ::4].ravel())
        noise = quartile + self.params.noise_factor * (quartile - low)
        return max(self.params.threshold_grey, noise)

    def _difference_mask(self, magnitude: np.ndarray, floor: float | None = None) -> np.ndarray:
        params = self.params
        if floor is None:
            floor = self._floor(magnitude)
        local = cv2.dilate(magnitude, self._local_max)
        above = cv2.compare(magnitude, floor, cv2.CMP_GT)
        steep = cv2.compare(magnitude, local * np.float32(params.relative_threshold), cv2.CMP_GE)
        return cv2.bitwise_and(above, steep)

    def _measurement(self, raw: np.ndarray, peak: float, max_depth: float | None,
                     strong: np.ndarray | None = None) -> ContactMeasurement:
        """Close, fill and clean ``raw`` (half size) into the measurement.

        Regions smaller than ``min_blob_px`` are dropped, and so (when ``strong`` is given) are
        regions without a single ``strong`` pixel: a contact has a clear core somewhere, while
        a reference of another session leaves weak patches just above the floor.
        """
        if self.params.close_px > 1:
            raw = cv2.morphologyEx(raw, cv2.MORPH_CLOSE, self._close)
        contours, _ = cv2.findContours(raw, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        kept = [c for c in contours if cv2.contourArea(c) >= self._min_blob]
        if len(kept) > 1 and strong is not None:
            kept = self._seeded(kept, strong)
        small = np.zeros(raw.shape, np.uint8)
        if kept:
            cv2.drawContours(small, kept, -1, 255, thickness=cv2.FILLED)
            if len(kept) == 1 and strong is not None and not cv2.countNonZero(cv2.bitwise_and(small, strong)):
                kept = []
        if not kept:
            return self._empty(peak, max_depth)
        # Each working pixel stands for a 2x2 block of the frame: the full-size mask is the
        # nearest-neighbour enlargement (made when asked for), its area four times the
        # working count (exactly).
        area_px = WORK_SCALE * WORK_SCALE * cv2.countNonZero(small)
        centroid, ellipse = _moment_ellipse(small, WORK_SCALE)
        return ContactMeasurement(
            working_mask=small,
            frame_size_px=self._full,
            area_px=int(area_px),
            area_mm2=float(area_px) * self.mm_per_px * self.mm_per_px,
            centroid_px=centroid,
            ellipse=ellipse,
            blobs=len(kept),
            peak_grey=peak,
            max_depth_mm=max_depth,
        )

    def _empty(self, peak: float, max_depth: float | None) -> ContactMeasurement:
        """The measurement of a frame without contact."""
        return ContactMeasurement(np.zeros((self._half[1], self._half[0]), np.uint8), self._full,
                                  0, 0.0, None, None, 0, peak, max_depth)

    @staticmethod
    def _seeded(contours: list[np.ndarray], strong: np.ndarray) -> list[np.ndarray]:
        """The contours (filled) that hold at least one ``strong`` pixel (several of them; one
        is tested on the drawn mask itself)."""
        if len(contours) > 254:
            return contours  # the labels below would not fit in 8 bits: keep them all
        labels = np.zeros(strong.shape, np.uint8)
        for index, contour in enumerate(contours):
            cv2.drawContours(labels, [contour], -1, index + 1, thickness=cv2.FILLED)
        hit = np.unique(labels[strong > 0])
        return [contours[i - 1] for i in hit.tolist() if i > 0]


def _moment_ellipse(mask: np.ndarray, scale: int = 1) -> tuple[tuple[float, float] | None, Ellipse | None]:
    """Centroid and moment ellipse of a binary mask, in pixels of a frame ``scale`` times larger.

    A working pixel ``i`` covers frame pixels ``scale i .. scale i + scale - 1``: its centre is
    ``scale (i + 0.5) - 0.5``; a uniform block adds ``(scale^2 - 1) / 12`` to the variance.
    """
    # The 0/255 mask's plain moments are 255 times its binary ones (ratios unchanged) and four
    # times cheaper to take.
    m = cv2.moments(mask, binaryImage=False)
    m00 = m["m00"]
    if m00 <= 0.0:
        return None, None
    cx = scale * (m["m10"] / m00 + 0.5) - 0.5
    cy = scale * (m["m01"] / m00 + 0.5) - 0.5
    block = (scale * scale - 1) / 12.0
    mu20 = scale * scale * m["mu20"] / m00 + block
    mu02 = scale * scale * m["mu02"] / m00 + block
    mu11 = scale * scale * m["mu11"] / m00
    spread = math.hypot(mu20 - mu02, 2.0 * mu11)
    major = 4.0 * math.sqrt(max(0.5 * (mu20 + mu02 + spread), 0.0))
    minor = 4.0 * math.sqrt(max(0.5 * (mu20 + mu02 - spread), 0.0))
    angle = 0.5 * math.degrees(math.atan2(2.0 * mu11, mu20 - mu02))
    if angle <= -90.0:
        angle += 180.0
    return (cx, cy), Ellipse((cx, cy), (major, minor), angle)
