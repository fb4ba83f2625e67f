"""The raw difference image of a GelSight frame against its no-contact reference.

The magnitude is the sum over B, G, R of the absolute change, in grey levels, saturating at
255. On a GelSight image it is, to first order, proportional to the gel surface's slope
(each coloured LED brightens the slopes facing it). For the usual three lights 120 degrees
apart the sum varies by at most 13 % with the slope's direction, which the relative thresholds
downstream absorb. With sigma = 1.5 grey levels of sensor noise per channel an empty frame's
magnitude averages 3.6 and practically never exceeds 12.

Uniform illumination drift (all pixels of a channel brighter or darker, e.g. as the LEDs warm
up) is removed per frame: a trimmed mean of the change over a sparse grid, leaving out samples
that changed by more than ``_DRIFT_TRIM_GREY`` in any channel (contact), is subtracted first.
Non-uniform drift is followed by :meth:`Reference.adapted`.
"""

from __future__ import annotations

import cv2
import numpy as np

from .reference import Reference, check_frame

_DRIFT_STEP_PX = 16  # drift estimate from a sparse grid: 300 samples at 320x240
_DRIFT_TRIM_GREY = 12  # a sample changed more than this in a channel is contact, not drift
_SHIFTED_KEPT = 8  # drift-shifted references kept (8 x 230 kB at 320x240)


class DifferenceImage:
    """Computes difference magnitudes against one reference (reuses its buffers: one per thread)."""

    def __init__(self, reference: Reference, *, drift_compensation: bool = True) -> None:
        self.reference = reference
        self.drift_compensation = drift_compensation
        h, w, _ = reference.shape
        self._ref_u8 = np.clip(np.rint(reference.mean_bgr), 0, 255).astype(np.uint8)
        self._ref_sample = np.ascontiguousarray(self._ref_u8[::_DRIFT_STEP_PX, ::_DRIFT_STEP_PX])
        limit = _DRIFT_TRIM_GREY - 1
        self._trim_low = np.full(3, -limit, np.int16)
        self._trim_high = np.full(3, limit, np.int16)
        # The reference shifted by a drift offset, per offset (whole grey levels): drift changes
        # slowly, so the few recent offsets recur frame after frame, and adding a scalar to a
        # uint8 image is one of OpenCV's slow paths (several times an image-image add).
        self._shifted: dict[tuple[int, int, int], np.ndarray] = {}
        self._diff = np.empty((h, w, 3), np.uint8)
        self._planes = [np.empty((h, w), np.uint8) for _ in range(3)]
        self._magnitude = np.empty((h, w), np.uint8)

    def drift_bgr(self, frame: np.ndarray) -> np.ndarray:
        """Uniform per-channel change of ``frame`` against the reference, in grey levels."""
        check_frame(frame, "frame", self.reference.shape)
        step = _DRIFT_STEP_PX
        sample = np.ascontiguousarray(frame[::step, ::step])
        change = cv2.subtract(sample, self._ref_sample, dtype=cv2.CV_16S)
        quiet = cv2.inRange(change, self._trim_low, self._trim_high)
        if cv2.countNonZero(quiet) == 0:
            return np.zeros(3)
        return np.array(cv2.mean(change, mask=quiet)[:3])

    def signed(self, frame: np.ndarray) -> np.ndarray:
        """``frame - reference - drift`` as a new float32 HxWx3 array."""
        check_frame(frame, "frame", self.reference.shape)
        diff = cv2.subtract(frame, self.reference.mean_bgr, dtype=cv2.CV_32F)
        if self.drift_compensation:
            drift = self.drift_bgr(frame)
            diff = cv2.subtract(diff, (float(drift[0]), float(drift[1]), float(drift[2]), 0.0))
        return diff

    def _shifted_reference(self, offset: tuple[int, int, int]) -> np.ndarray:
        """The uint8 reference plus ``offset`` per channel (saturated), kept for the next
        frames with the same offset (the last ``_SHIFTED_KEPT`` offsets)."""
        shifted = self._shifted.pop(offset, None)
        if shifted is None:
            shifted = cv2.add(self._ref_u8, (*offset, 0))
            shifted.setflags(write=False)
            if len(self._shifted) >= _SHIFTED_KEPT:
                del self._shifted[next(iter(self._shifted))]  # the least recently used
        self._shifted[offset] = shifted  # (re)inserted last: the most recently used
        return shifted

    def magnitude(self, frame: np.ndarray) -> np.ndarray:
        """The magnitude (uint8 HxW). The array is a buffer overwritten by the next call."""
        check_frame(frame, "frame", self.reference.shape)
        reference = self._ref_u8
        if self.drift_compensation:
            offset = np.rint(self.drift_bgr(frame)).astype(int)
            if np.any(offset):
                reference = self._shifted_reference((int(offset[0]), int(offset[1]), int(offset[2])))
        # uint8 throughout (SIMD paths) into buffers allocated once: the float version costs
        # twice as much on a 320x240 frame, mostly in memory traffic.
        diff = cv2.absdiff(frame, reference, dst=self._diff)
        planes = [cv2.extractChannel(diff, i, dst=self._planes[i]) for i in range(3)]
        total = cv2.add(planes[0], planes[1], dst=self._magnitude)
        return cv2.add(total, planes[2], dst=total)
