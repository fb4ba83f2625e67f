"""The depth path: colour change to surface slope (a per-sensor table), slopes to depth (Poisson).

A GelSight image's colour change against the no-contact reference is a function of the gel
surface's slope at that pixel (each LED lights the slopes facing it). The function differs
between sensors, so it is *measured*: ``calibrate-tactile`` presses a ball of known diameter
(:mod:`bt_gripper.perception.calibration`) and tabulates the slope that produced each colour
change. At run time every pixel looks its slope up in that table; the slopes are integrated to
a height by the DCT Poisson solve (:mod:`bt_gripper.perception.poisson`) and the depth is the
height above the frame's median level (most of the gel is untouched), in mm.

The table (:class:`DepthCalibration`) is indexed by the B, G, R change in bins of
``bin_grey`` over ``[-range_grey, range_grey)``; each cell holds the slopes ``(dz/dx, dz/dy)``
(dimensionless: mm of depth per mm across the gel; z is the indentation, into the gel).
The same slope shows a weaker colour change towards the gel's rim, where the LEDs light it at
another angle, so the looked-up slopes are multiplied by a smooth *slope gain* across the
frame, ``exp(c0 + c1 u + c2 v + c3 (u^2 + v^2))`` with u, v the position from the frame's
centre in frame widths and heights, clipped to the range the calibration presses measured.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import cv2
import numpy as np

from .poisson import integrate, poisson_denominator

CALIBRATION_VERSION = 2  # 2: with the slope gain; version 1 files read with a gain of 1
GAIN_TERMS = 4  # the slope gain's log: 1, u, v, u^2 + v^2
_BASE_STEP = 6  # px of the working image between samples of the untouched gel's level
_BASE_GROW_PX = 15  # samples this close to a changed pixel are left out of the level


@dataclass(frozen=True)
class DepthCalibration:
    """Colour-change-to-slope table of one sensor.

    Attributes:
        table: float32 ``(n, n, n, 2)``: slopes for the B, G, R change bins.
        bin_grey: width of a bin in grey levels.
        range_grey: the table covers changes in ``[-range_grey, range_grey)``.
        mm_per_px: the frame scale the calibration was made at (320x240 frame).
        ball_diameter_mm: the ball it was made with (for the record).
        presses: how many presses went into it.
        gain_coef: float64 ``(GAIN_TERMS,)``: the slope gain's log-coefficients (zeros: 1).
        gain_range: the slope gain is clipped to ``[low, high]``.
    """

    table: np.ndarray
    bin_grey: float
    range_grey: float
    mm_per_px: float
    ball_diameter_mm: float
    presses: int
    gain_coef: np.ndarray = field(default_factory=lambda: np.zeros(GAIN_TERMS))
    gain_range: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        for name in ("bin_grey", "range_grey", "mm_per_px"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"calibration {name}: expected a value > 0, got {value!r}")
        n = self.bins
        if self.table.shape != (n, n, n, 2):
            raise ValueError(f"calibration table: expected shape {(n, n, n, 2)}, got {self.table.shape}")
        if not np.isfinite(self.table).all():
            raise ValueError("calibration table: holds non-finite slopes (NaN or inf)")
        if np.shape(self.gain_coef) != (GAIN_TERMS,):
            raise ValueError(f"calibration gain: expected {GAIN_TERMS} coefficients, "
                             f"got shape {np.shape(self.gain_coef)}")
        if not 0.0 < self.gain_range[0] <= self.gain_range[1]:
            raise ValueError(f"calibration gain range: expected 0 < low <= high, got {self.gain_range}")

    def gain_map(self, size_wh: tuple[int, int]) -> np.ndarray:
        """The slope gain (float32 HxW) over a frame of ``size_wh`` (any scale of the frame)."""
        w, h = size_wh
        u = (np.arange(w, dtype=np.float64) + 0.5) / w - 0.5
        v = (np.arange(h, dtype=np.float64) + 0.5) / h - 0.5
        log_gain = gain_design(u[None, :], v[:, None]) @ np.asarray(self.gain_coef, np.float64)
        low, high = self.gain_range
        return np.clip(np.exp(log_gain), low, high).astype(np.float32)

    @property
    def bins(self) -> int:
        return round(2 * self.range_grey / self.bin_grey)

    def slopes(self, diff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-pixel ``(dz/dx, dz/dy)`` for a float32 HxWx3 colour change."""
        n = self.bins
        index = cv2.convertScaleAbs(diff, alpha=1.0 / self.bin_grey, beta=self.range_grey / self.bin_grey)
        # convertScaleAbs rounds and saturates to 0..255: clip to the table's last bin.
        index = np.minimum(index, np.uint8(n - 1)).astype(np.int32)
        flat = (index[:, :, 0] * n + index[:, :, 1]) * n + index[:, :, 2]
        looked = self.table.reshape(-1, 2)[flat]
        return looked[:, :, 0], looked[:, :, 1]

    def arrays(self) -> dict[str, np.ndarray]:
        """The fields as arrays, for ``numpy.savez`` (see :meth:`from_arrays`)."""
        return {
            "version": np.array(CALIBRATION_VERSION),
            "table": self.table.astype(np.float32),
            "bin_grey": np.array(self.bin_grey),
            "range_grey": np.array(self.range_grey),
            "mm_per_px": np.array(self.mm_per_px),
            "ball_diameter_mm": np.array(self.ball_diameter_mm),
            "presses": np.array(self.presses),
            "gain_coef": np.asarray(self.gain_coef, np.float64),
            "gain_range": np.asarray(self.gain_range, np.float64),
        }

    @classmethod
    def from_arrays(cls, data: Mapping[str, np.ndarray]) -> DepthCalibration:
        """The calibration saved by :meth:`arrays`; ValueError if it is not one."""
        missing = [k for k in ("version", "table", "bin_grey", "range_grey", "mm_per_px") if k not in data]
        if missing:
            raise ValueError(f"not a tactile calibration: missing {', '.join(missing)}")
        version = int(data["version"])
        if version not in (1, CALIBRATION_VERSION):
            raise ValueError(f"tactile calibration version {version}; this program reads versions 1 "
                             f"to {CALIBRATION_VERSION}: run calibrate-tactile again")
        gain_coef = np.asarray(data["gain_coef"], np.float64) if "gain_coef" in data else np.zeros(GAIN_TERMS)
        low, high = (float(v) for v in data["gain_range"]) if "gain_range" in data else (1.0, 1.0)
        return cls(
            table=np.ascontiguousarray(data["table"], np.float32),
            bin_grey=float(data["bin_grey"]),
            range_grey=float(data["range_grey"]),
            mm_per_px=float(data["mm_per_px"]),
            ball_diameter_mm=float(data.get("ball_diameter_mm", np.nan)),
            presses=int(data.get("presses", 0)),
            gain_coef=gain_coef,
            gain_range=(low, high),
        )


def gain_design(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The slope gain's terms ``(..., GAIN_TERMS)`` at positions u, v (broadcast together)."""
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    return np.stack([np.ones_like(u), u, v, u * u + v * v], axis=-1)


class DepthReconstructor:
    """Depth maps (mm) from colour changes at a fixed working size (one per thread)."""

    def __init__(self, calibration: DepthCalibration, size_wh: tuple[int, int], mm_per_px: float) -> None:
        self.calibration = calibration
        self.mm_per_px = mm_per_px
        self._denominator = poisson_denominator((size_wh[1], size_wh[0]))
        w, h = size_wh
        self._sample = (slice(_BASE_STEP // 2, h, _BASE_STEP), slice(_BASE_STEP // 2, w, _BASE_STEP))
        ys, xs = np.mgrid[self._sample]
        u, v = xs.ravel() / w - 0.5, ys.ravel() / h - 0.5
        self._design = np.column_stack([np.ones_like(u), u, v, u * u, u * v, v * v])
        ch, cw = max(2, h // 8), max(2, w // 8)
        gy, gx = np.meshgrid(((np.arange(ch) + 0.5) * h / ch - 0.5) / h - 0.5,
                             ((np.arange(cw) + 0.5) * w / cw - 0.5) / w - 0.5, indexing="ij")
        cu, cv = gx.ravel(), gy.ravel()
        self._coarse = np.column_stack([np.ones_like(cu), cu, cv, cu * cu, cu * cv, cv * cv])
        self._coarse_shape = (ch, cw)
        self._size = (w, h)
        self._grow = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (_BASE_GROW_PX, _BASE_GROW_PX))
        gain = calibration.gain_map(size_wh)
        self._gain = None if np.all(gain == 1.0) else gain

    def depth_mm(self, diff: np.ndarray, changed: np.ndarray | None = None) -> np.ndarray:
        """Indentation depth (float32 mm, HxW) of a colour change (float32 HxWx3).

        ``changed`` (bool HxW) marks the pixels whose change is above the noise; elsewhere the
        slope is taken as zero, so sensor noise does not integrate into a wavy baseline.
        """
        gx, gy = self.calibration.slopes(diff)
        if self._gain is not None:
            gx, gy = gx * self._gain, gy * self._gain
        if changed is not None:
            gx = np.where(changed, gx, np.float32(0.0))
            gy = np.where(changed, gy, np.float32(0.0))
        # Slopes are mm/mm; integrating per pixel gives height in px, scaled to mm.
        height = integrate(gx, gy, self._denominator)
        height *= np.float32(self.mm_per_px)
        return self._level(height, changed)

    def _level(self, height: np.ndarray, changed: np.ndarray | None) -> np.ndarray:
        """Height above the untouched gel: a quadratic fitted where nothing changed, removed.

        The slope table's small errors integrate into a gentle tilt across the frame; the
        untouched gel around the contact shows it and is levelled to zero.
        """
        samples = height[self._sample].ravel().astype(np.float64)
        design = self._design
        if changed is not None:
            near = cv2.dilate(changed.astype(np.uint8), self._grow)
            keep = near[self._sample].ravel() == 0
            if keep.sum() >= 12:
                samples, design = samples[keep], design[keep]
        coef = np.linalg.lstsq(design, samples, rcond=None)[0]
        coarse = (self._coarse @ coef).astype(np.float32).reshape(self._coarse_shape)
        base = cv2.resize(coarse, self._size, interpolation=cv2.INTER_LINEAR)
        return cv2.subtract(height, base)
