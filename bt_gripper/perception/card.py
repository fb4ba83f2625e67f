"""Card perception: contact edges of the embossed digits, their extent, and which face it is.

**Edges** (the paper's recipe): the raw difference image against the no-contact reference
(:mod:`bt_gripper.perception.difference`), Gaussian-blurred over ``blur_px``, Canny with
``canny_low``/``canny_high``, then a closing over ``close_px`` that joins the two flanks of
each embossed stroke. Straight horizontal or vertical runs of at least ``outline_min_px``
(longer than any character: ISO 7811 characters are 4 mm = 63 px tall) are the card's border
and are set apart. The exploration reads the characters' edges' extent along the sensor's axes
(x right, y down, pixels): ``top_px`` is the upper contact edge, ``left_px``/``right_px`` the
first and last digit's edges. Extents are robust: the first and last ``extent_fraction`` of the
edge pixels along each axis are ignored, so a speck does not move them.

**Digit presence.** Edges alone cannot tell the digit face (characters raised toward the gel)
from the back of an embossed card (the same characters recessed, mirrored). The face is told
by the sign of the relief: the gel's slopes are estimated from the colour change using the
LED directions read off the reference's illumination gradient
(:meth:`~bt_gripper.perception.reference.Reference.light_directions`), integrated to a height
(Poisson, DCT, at half resolution), high-passed, and the skewness of that height is the score:
raised characters make a few high pixels (positive skew), recessed ones a few low pixels
(negative), a flat face nothing. ``digit_polarity: -1`` flips the sign for a sensor whose LEDs
darken, rather than brighten, their own side. Digits are present when there are at least
``min_edge_px`` edge pixels and the score reaches ``digit_score_threshold``.

**Not a card.** A ball with a textured surface (a golf ball's dimples leave thin raised lands
between them) can show as many edges and a positive relief skew as a digit face. A card's
characters make an elongated row of strokes; a ball makes one round, filled contact. So
digits are absent whenever the contact (:class:`~bt_gripper.perception.contact.ContactDetector`)
is one region whose moment ellipse has a minor/major ratio of at least ``_DOME_ROUNDNESS`` and
which fills at least ``_DOME_FILL`` of that ellipse. The same holds for any compact, flat
imprint (the real cuboid on a marker gel, whose edges and relief alone read as digits). The
contact is measured against the reference as captured (markers and all: the detector fills
them itself), and only when edges and relief say "present" (the measurement is the dearest
step).

**Markers** are found at full size and filled once per frame (Gaussian-weighted normalised
convolution computed at half size), for the edges and the relief alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .config import CardParams, ContactParams
from .contact import ContactDetector, MarkerFiller
from .difference import DifferenceImage
from .poisson import integrate, poisson_denominator
from .reference import Reference

_RELIEF_SCALE = 4  # the relief is integrated at a quarter of the resolution (16 times fewer pixels)
_HIGH_PASS_SIGMA_PX = 3.0  # at that resolution: about twice an embossed stroke's width
_MIN_RELIEF = 1e-6
_OUTLINE_SCALE = 4  # the border's long lines are looked for at 1/4 resolution
# A round, filled, single contact is a dome (a ball), never a row of characters: on rendered
# and real frames a digit row's ellipse ratio is 0.2-0.3, a ball's 0.95-1.0.
_DOME_ROUNDNESS = 0.7
_DOME_FILL = 0.8
_MIN_MARKERS = 4
_FILL_SIGMA_PX = 6.0  # Gaussian of the marker fill at full size: a little over a dot's radius
_MARKER_GAP_PX = 8  # a filled marker can break a border line for about this long, px


@dataclass(frozen=True)
class CardEdges:
    """The contact edges in one frame.

    Attributes:
        edges: uint8 HxW, 255 on a contact edge (after the closing).
        outline: uint8 HxW, the part of ``edges`` on long straight lines (the card's border).
        edge_px: how many edge pixels off the outline (the characters' edges).
        left_px, right_px, top_px, bottom_px: robust extent of the characters' edges (None
            without any).
    """

    edges: np.ndarray
    outline: np.ndarray
    edge_px: int
    left_px: int | None
    right_px: int | None
    top_px: int | None
    bottom_px: int | None

    @property
    def upper_edge_y_px(self) -> int | None:
        """Row of the upper contact edge (the exploration's y position)."""
        return self.top_px


@dataclass(frozen=True)
class DigitPresence:
    """Whether the digit face touches the sensor.

    Attributes:
        present: raised characters are in contact.
        confidence: 0..1, how clearly the evidence is on the reported side.
        score: relief skewness times ``digit_polarity`` (> 0: raised, < 0: recessed).
        edge_px: edge pixels the decision saw.
        dome: the contact is one round, filled region (a ball, not a card), which overturned
            edges and relief that read as digits (only looked at then).
    """

    present: bool
    confidence: float
    score: float
    edge_px: int
    dome: bool = False


# The card's own contact and marker settings, made when the module is imported (a card skill's
# warm-up), not when a skill starts in a tick.
_MARKER_PARAMS = ContactParams(marker_dilate_px=3)
_CONTACT_PARAMS = {drift: ContactParams(drift_compensation=drift) for drift in (True, False)}


class CardDetector:
    """Card edges and digit presence against one reference (one detector per thread)."""

    def __init__(self, reference: Reference, params: CardParams, *, drift_compensation: bool = True) -> None:
        self.reference = reference
        self.params = params
        # A marker gel's dots (which move with the gel) are filled in frame and reference alike
        # before the difference, as for the contact (they would make edges of their own).
        self._markers: MarkerFiller | None = None
        # Found at full size: a coarser mask would open gaps in the card's border lines wider
        # than the outline test bridges (``_MARKER_GAP_PX``).
        filler = MarkerFiller(_MARKER_PARAMS, scale=1)
        ref_u8 = np.clip(np.rint(reference.mean_bgr), 0, 255).astype(np.uint8)
        dots = filler.mask(ref_u8)
        if filler.count(dots) >= _MIN_MARKERS:
            self._markers = filler
            filled = _fill_smooth(ref_u8, dots).astype(np.float32)
            cv2.copyTo(reference.mean_bgr, cv2.bitwise_not(dots), filled)  # unmasked pixels as averaged
            filled.setflags(write=False)
            reference = Reference(filled, reference.frames)
        self.difference = DifferenceImage(reference, drift_compensation=drift_compensation)
        h, w, _ = reference.shape
        self._blurred = np.empty((h, w), np.uint8)
        self._canny = np.empty((h, w), np.uint8)
        self._close_kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (params.close_px, params.close_px))
        line = max(3, params.outline_min_px // _OUTLINE_SCALE)
        self._line_kernels = (
            cv2.getStructuringElement(cv2.MORPH_RECT, (line, 1)),
            cv2.getStructuringElement(cv2.MORPH_RECT, (1, line)),
        )
        gap = _MARKER_GAP_PX // _OUTLINE_SCALE + 1 if self._markers is not None else 1
        self._gap_kernels = (
            cv2.getStructuringElement(cv2.MORPH_RECT, (gap, 1)),
            cv2.getStructuringElement(cv2.MORPH_RECT, (1, gap)),
        )
        self._slope_from_bgr = np.linalg.pinv(reference.light_directions()).astype(np.float32)
        small = (w // _RELIEF_SCALE, h // _RELIEF_SCALE)
        self._poisson_denominator = poisson_denominator((small[1], small[0]))
        # The frame is shrunk before the subtraction (an area average commutes with it), so the
        # reference is shrunk once here.
        self._small_reference = cv2.resize(
            self.difference.reference.mean_bgr.astype(np.float32), small, interpolation=cv2.INTER_AREA
        )
        # The contact is measured against the reference as captured: the detector finds and
        # fills the markers of both images itself (on the filled reference it would take the
        # frame's markers for contact and never see one compact region).
        self._contact = ContactDetector(self.reference, _CONTACT_PARAMS[drift_compensation], mm_per_px=1.0)

    # ---------------------------------------------------------------- edges

    def edges(self, frame: np.ndarray) -> CardEdges:
        """Canny contact edges of ``frame`` and their extent."""
        return self._edges(self._without_markers(frame))

    def _edges(self, frame: np.ndarray) -> CardEdges:
        """:meth:`edges` of a frame whose markers are already filled."""
        params = self.params
        magnitude = self.difference.magnitude(frame)
        if params.blur_px > 1:
            magnitude = cv2.GaussianBlur(magnitude, (params.blur_px, params.blur_px), 0, dst=self._blurred)
        canny = cv2.Canny(magnitude, params.canny_low, params.canny_high, edges=self._canny)
        edges = cv2.morphologyEx(canny, cv2.MORPH_CLOSE, self._close_kernel)
        outline = self._outline(edges)
        characters = cv2.subtract(edges, outline)
        rows = cv2.reduce(characters, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel() // 255
        count = int(rows.sum())
        if count == 0:
            return CardEdges(edges, outline, 0, None, None, None, None)
        cols = cv2.reduce(characters, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel() // 255
        top, bottom = _robust_extent(rows, params.extent_fraction)
        left, right = _robust_extent(cols, params.extent_fraction)
        return CardEdges(edges, outline, count, left, right, top, bottom)

    @property
    def marker_gel(self) -> bool:
        """True when the reference shows markers (filled before the difference)."""
        return self._markers is not None

    def _without_markers(self, frame: np.ndarray) -> np.ndarray:
        if self._markers is None:
            return frame
        return _fill_smooth(frame, self._markers.mask(frame))

    def _outline(self, edges: np.ndarray) -> np.ndarray:
        """Edge pixels on straight horizontal or vertical runs of ``outline_min_px`` or more.

        Found at a quarter of the resolution (16 times fewer pixels to open with long lines),
        then scaled back and grown by the closing's size to cover the full-resolution line.
        """
        h, w = edges.shape
        small = cv2.resize(edges, (w // _OUTLINE_SCALE, h // _OUTLINE_SCALE), interpolation=cv2.INTER_AREA)
        small = cv2.compare(small, 0, cv2.CMP_GT)
        # Gaps of up to a marker's width along a line (where a filled marker sat) are bridged
        # first, so a border crossing a row of markers still counts as one long line.
        lines = cv2.bitwise_or(
            cv2.morphologyEx(cv2.morphologyEx(small, cv2.MORPH_CLOSE, self._gap_kernels[0]),
                             cv2.MORPH_OPEN, self._line_kernels[0]),
            cv2.morphologyEx(cv2.morphologyEx(small, cv2.MORPH_CLOSE, self._gap_kernels[1]),
                             cv2.MORPH_OPEN, self._line_kernels[1]),
        )
        if cv2.countNonZero(lines) == 0:
            return np.zeros_like(edges)
        grown = cv2.dilate(cv2.resize(lines, (w, h), interpolation=cv2.INTER_NEAREST), self._close_kernel)
        return cv2.bitwise_and(edges, grown)

    # ---------------------------------------------------------------- digits

    def relief_score(self, frame: np.ndarray) -> float:
        """Skewness of the high-passed relief, times ``digit_polarity`` (see the module doc)."""
        return self._relief_score(self._without_markers(frame))

    def _relief_score(self, frame: np.ndarray) -> float:
        """:meth:`relief_score` of a frame whose markers are already filled."""
        h, w = self._poisson_denominator.shape
        small = cv2.resize(frame, (w, h), interpolation=cv2.INTER_AREA)
        diff = cv2.subtract(small, self._small_reference, dtype=cv2.CV_32F)
        if self.difference.drift_compensation:
            drift = self.difference.drift_bgr(frame)
            diff = cv2.subtract(diff, (float(drift[0]), float(drift[1]), float(drift[2]), 0.0))
        slopes = cv2.transform(diff, self._slope_from_bgr)  # (gx, gy) per pixel
        height = integrate(slopes[:, :, 0], slopes[:, :, 1], self._poisson_denominator)
        relief = height - cv2.GaussianBlur(height, (0, 0), _HIGH_PASS_SIGMA_PX)
        spread = float(cv2.meanStdDev(relief)[1][0, 0])
        if spread < _MIN_RELIEF:
            return 0.0
        z = relief * np.float32(1.0 / spread)
        skew = float(cv2.mean(z * z * z)[0])  # not ** 3: numpy's generic power is 20 times slower
        return skew * self.params.digit_polarity

    def digits(self, frame: np.ndarray, edges: CardEdges | None = None) -> DigitPresence:
        """Whether the digit face is in contact (``edges`` reuses a result of :meth:`edges`)."""
        params = self.params
        filled = self._without_markers(frame)  # once, for the edges and the relief
        found = edges if edges is not None else self._edges(filled)
        score = self._relief_score(filled)
        enough_edges = found.edge_px >= params.min_edge_px
        threshold = params.digit_score_threshold
        present = enough_edges and score >= threshold
        # The dome test (a contact measurement, the dearest step) only matters when it would
        # overturn a "present": a frame already read as absent skips it.
        if present and self.is_dome(frame):
            return DigitPresence(False, 1.0, score, found.edge_px, dome=True)
        if present:
            confidence = min(1.0, (score - threshold) / threshold)
        elif enough_edges:
            confidence = min(1.0, (threshold - score) / threshold)
        else:
            confidence = 1.0 - found.edge_px / params.min_edge_px
        return DigitPresence(present, max(0.0, confidence), score, found.edge_px)

    def is_dome(self, frame: np.ndarray) -> bool:
        """True if the contact is one round, filled region (see the module doc)."""
        contact = self._contact.measure(frame)
        if contact.blobs != 1 or contact.ellipse is None:
            return False
        major, minor = contact.ellipse.axes_px
        if major <= 0.0:
            return False
        fill = contact.area_px / (np.pi * major * minor / 4.0)
        return minor / major >= _DOME_ROUNDNESS and fill >= _DOME_FILL


def _fill_smooth(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``image`` (uint8 BGR) with the masked pixels filled by Gaussian-weighted normalised
    convolution of the others (sigma ``_FILL_SIGMA_PX``): smoother than the contact's block
    fill, so an edge crossing a marker stays in place. The weighting is done at half size (the
    fill is that smooth anyway), a tenth of the full-size cost; the kernel is cut at 2 sigma."""
    h, w = mask.shape
    half = (w // 2, h // 2)
    valid = cv2.compare(mask, 0, cv2.CMP_EQ)
    weight = cv2.resize(valid, half, interpolation=cv2.INTER_AREA).astype(np.float32)
    # An unmasked AND with the 3-channel mask (OpenCV's masked AND is several times slower).
    total = cv2.resize(cv2.bitwise_and(image, cv2.cvtColor(valid, cv2.COLOR_GRAY2BGR)), half,
                       interpolation=cv2.INTER_AREA)
    sigma = _FILL_SIGMA_PX / 2.0
    size = 2 * int(np.ceil(2.0 * sigma)) + 1
    total = cv2.GaussianBlur(total.astype(np.float32), (size, size), sigma)
    norm = cv2.max(cv2.GaussianBlur(weight, (size, size), sigma), 1e-1)
    filled = cv2.convertScaleAbs(cv2.divide(total, cv2.cvtColor(norm, cv2.COLOR_GRAY2BGR), scale=255.0))
    out = image.copy()
    cv2.copyTo(cv2.resize(filled, (w, h), interpolation=cv2.INTER_LINEAR), mask, out)
    return out


def _robust_extent(counts: np.ndarray, fraction: float) -> tuple[int, int]:
    """First and last index once ``fraction`` of the total is cut from each end."""
    cumulative = np.cumsum(counts)
    total = cumulative[-1]
    cut = fraction * total
    first = int(np.searchsorted(cumulative, cut, side="right"))
    last = int(np.searchsorted(cumulative, total - cut, side="left"))
    return first, max(first, last)


def contact_shift_px(before: np.ndarray, after: np.ndarray, reference: Reference) -> tuple[float, float]:
    """How far the contact pattern moved on the gel between two frames, ``(dx, dy)`` px.

    Phase correlation of the two frames' change against the reference (grey, at half
    resolution; the unchanged background would anchor it at zero): a held card that slides in
    the grasp moves its whole imprint, which this measures to about a pixel. Zero without any
    contact.
    """
    h, w = before.shape[:2]
    size = (w // 2, h // 2)
    ref = cv2.resize(reference.grey, size, interpolation=cv2.INTER_AREA).astype(np.float32)

    def change(frame: np.ndarray) -> np.ndarray:
        grey = cv2.cvtColor(cv2.resize(frame, size, interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2GRAY)
        return cv2.absdiff(grey.astype(np.float32), ref)

    a, b = change(before), change(after)
    if float(a.max()) < 1e-3 or float(b.max()) < 1e-3:
        return 0.0, 0.0
    (dx, dy), _ = cv2.phaseCorrelate(a, b)
    return 2.0 * float(dx), 2.0 * float(dy)


SLIDE_JITTER_PX = 0.5
"""Frame-to-frame imprint shifts below this are noise, not a slide."""


class SlideTracker:
    """How far a held card's imprint has slid in the grasp since :meth:`start`, px.

    Summed from frame to frame (:func:`contact_shift_px`; a card sliding along its number line
    repeats every digit, which would alias one long comparison), ignoring sub-pixel jitter.
    """

    def __init__(self, reference: Reference, jitter_px: float = SLIDE_JITTER_PX) -> None:
        self.reference = reference
        self.jitter_px = jitter_px
        self.before: np.ndarray | None = None
        self.slid_px = 0.0

    def start(self, image: np.ndarray) -> None:
        """Counts from the imprint on ``image``."""
        self.before, self.slid_px = image, 0.0

    def update(self, image: np.ndarray) -> float:
        """The slide so far, with ``image`` the newest frame."""
        assert self.before is not None, "start() first"
        dx, dy = contact_shift_px(self.before, image, self.reference)
        step = math.hypot(dx, dy)
        self.before = image
        if step >= self.jitter_px:
            self.slid_px += step
        return self.slid_px
