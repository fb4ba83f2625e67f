"""Synthetic GelSight Mini images from an indentation-depth map (pure numpy/OpenCV).

The recipe follows the CPU renderers surveyed in ``tactile_and_mpc.md`` section 4 (Taxim-style
gel smoothing, Phong-like Lambert shading as in danfergo's simulator, TACTO's three coloured
lights), reduced to what a 320x240 frame needs in a few milliseconds:

1. Indentation in pixel units, a smooth "skirt" where the gel sags around a contact
   (two box filters, kept below the true indentation: the core is re-imposed with ``max``),
   then a small Gaussian for the gel's and the optics' limited resolution.
2. Surface slopes by Sobel; per light the change of ``n . l`` relative to the flat gel, all
   lights and colour channels in one ``cv2.transform``; plus a small term proportional to the
   indentation, which keeps flat contacts visible (as the gel thins under a flat press).
3. Added to a precomputed background, optional dark marker dots displaced outward by the
   indentation, and Gaussian noise.

**Matched to real GelSight Mini frames** (tests/data/real_gelsight, measured by
tests/test_sim_gelsight.py with the same statistics on both): the background's mean colour
and its bowl-shaped falloff (the quadratic terms of a per-channel quadratic fitted to a real
no-contact frame: violet centre, teal rim) come from the real frame, while its tilt (the
linear terms) stays tied to this model's lights, so that perception reading the LEDs'
directions off the reference still finds them; the noise (1.2 grey levels, real: 0.9-1.2
after removing the image's low frequencies); the markers (radius 6.3 px, 71 grey levels
darker than the gel around them, on a
9x7 grid, as on a real marker gel); the contrast of a broad flat imprint's interior against its
rim (real: the interior's median change is about 0.6 of the rim's 99th percentile, as for a
ball), which sets ``depth_shade_per_mm``.

Noise: a bank of seeded Gaussian samples (a few frames long) is drawn once; each frame adds
a window of it at an offset hashed from ``(seed, frame)``. Every pixel of every frame thus gets
an independent-looking sample at the cost of one addition (drawing fresh normals per frame
would cost a quarter of the 4 ms budget). The noise of frame ``n`` depends only on
``(seed, n)`` when ``frame_number`` is passed, so a lazily rendered stream is byte-identical for
a seed whichever frames are actually rendered.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np


@dataclass(frozen=True)
class LightSource:
    """One LED: direction (azimuth in the image plane, counter-clockwise from the image's +x
    axis with y up; elevation above the gel) and its BGR gain in grey levels per unit change of
    ``n . l``."""

    azimuth_deg: float
    elevation_deg: float
    bgr: tuple[float, float, float]


def _default_lights() -> tuple[LightSource, ...]:
    # TACTO's layout (30/150/270 deg, red/green/blue); gains chosen so a 1 mm ball press
    # changes the image by a few tens of grey levels, as on the real Mini.
    return (
        LightSource(30.0, 35.0, (0.0, 0.0, 95.0)),
        LightSource(150.0, 35.0, (0.0, 95.0, 0.0)),
        LightSource(270.0, 35.0, (95.0, 0.0, 0.0)),
    )


@dataclass(frozen=True)
class GelSightSimConfig:
    """Parameters of the synthetic GelSight Mini image model."""

    width_px: int = 320
    height_px: int = 240
    mm_per_px: float = 0.0634
    noise_sigma: float = 1.2
    """Standard deviation of the per-pixel noise in grey levels (real Mini: about 1-1.5)."""
    markers: bool = False
    marker_rows: int = 7
    marker_cols: int = 9
    marker_radius_px: float = 6.3
    """Measured on a real 9x7 marker gel (area-equivalent radius of the dark dots)."""
    marker_grey: float = 29.0
    """Grey level at a marker's centre: 71 below the gel around it, as measured on the real frame."""
    marker_shift_gain: float = 2.0
    """Outward marker displacement in px per unit slope of the smoothed gel surface."""
    background_bgr: tuple[float, float, float] = (136.8, 111.4, 118.9)
    """Colour at the centre of an empty frame (the constant term of a per-channel quadratic
    fitted to a real GelSight Mini no-contact frame, tests/data/real_gelsight/gelslam_balls)."""
    background_bowl_bgr: tuple[tuple[float, float, float], ...] = (
        (-189.8, -125.0, -250.7), (-7.1, -1.7, 7.0), (-191.5, -75.3, -243.9))
    """Quadratic terms (u^2, u v, v^2; u, v from -0.5 to 0.5 across the frame) of the same fit,
    per B, G, R: the bright centre and darker rim of the real sensor's illumination."""
    background_side_gain: float = 14.0
    """Brightening in grey levels at the image border on the side of each light."""
    vignette: float = 0.0
    """Fractional darkening at the image corners (the measured bowl already holds it)."""
    gel_skirt_px: int = 15
    """Box-filter size of the gel's sag around a contact; 0 disables it."""
    gel_skirt_gain: float = 0.5
    gel_blur_sigma_px: float = 1.2
    """Gaussian sigma of the gel's/optics' resolution; 0 disables it."""
    depth_shade_per_mm: float = 55.0
    """Uniform brightening in grey levels per mm of indentation: a broad flat imprint's
    interior shows, as on the real sensor, about 0.6 of its rim's contrast at 0.2-0.4 mm."""
    lights: tuple[LightSource, ...] = field(default_factory=_default_lights)

    def __post_init__(self) -> None:
        if self.width_px < 8 or self.height_px < 8:
            raise ValueError(f"image size must be at least 8x8 px, got "
                             f"{self.width_px}x{self.height_px}")
        if not self.mm_per_px > 0:
            raise ValueError(f"mm_per_px must be > 0, got {self.mm_per_px}")
        if self.noise_sigma < 0:
            raise ValueError(f"noise_sigma must be >= 0, got {self.noise_sigma}")
        if self.gel_skirt_px < 0 or self.gel_blur_sigma_px < 0:
            raise ValueError("gel_skirt_px and gel_blur_sigma_px must be >= 0")
        if not self.lights:
            raise ValueError("at least one light is needed")


class GelSightRenderer:
    """Renders (H, W, 3) uint8 BGR tactile frames from (H, W) indentation maps in mm.

    ``render(height_mm)`` is deterministic for a seed: successive calls draw fresh noise from
    the renderer's own stream, and ``render(height_mm, frame_number=n)`` draws the noise of
    frame ``n`` (independent of the calls before it).
    """

    def __init__(self, config: GelSightSimConfig | None = None, *, seed: int = 0) -> None:
        self.config = config or GelSightSimConfig()
        self.seed = int(seed)
        self._calls = 0
        cfg = self.config
        self._shape = (cfg.height_px, cfg.width_px)
        self._background = self._make_background()
        self._background.setflags(write=False)
        self._shade = self._make_shading_matrix()
        self._noise_bank = self._make_noise_bank()
        self._markers = self._make_markers() if cfg.markers else None
        # The gel at rest: the background with the markers where they sit without contact.
        self._at_rest = self._background
        if self._markers is not None:
            self._at_rest = self._background.copy()
            self._mark(self._at_rest, self._markers)
            self._at_rest.setflags(write=False)
        self._last_shaded: tuple[np.ndarray, np.ndarray] | None = None  # (height map, its shading)
        ys, xs = np.mgrid[0:cfg.height_px, 0:cfg.width_px].astype(np.float32)
        self._grid_x, self._grid_y = xs, ys
        # How far the gel's smoothing carries a press: the radii of the two box blurs, of the
        # Gaussian (OpenCV's kernel for float images spans 4 sigma each side) and of the Sobel,
        # plus one pixel, so that each filter's reflected border at the window's edge reads
        # flat gel, as the frame does there.
        skirt_px = cfg.gel_skirt_px // 2 if cfg.gel_skirt_px > 1 else 0
        blur_px = (round(cfg.gel_blur_sigma_px * 8 + 1) | 1) // 2 if cfg.gel_blur_sigma_px > 0 else 0
        self._reach_px = 2 * skirt_px + blur_px + 1 + 1

    @property
    def shape(self) -> tuple[int, int]:
        """``(height_px, width_px)`` of the maps this renderer takes."""
        return self._shape

    @property
    def background(self) -> np.ndarray:
        """The noise-free no-contact image as float32 BGR (read-only)."""
        return self._background

    # ------------------------------------------------------------------ rendering

    def render(self, height_mm: np.ndarray, *, frame_number: int | None = None) -> np.ndarray:
        """Returns the BGR uint8 frame for indentation ``height_mm`` (mm, 0 = no contact).

        Negative values count as no contact. Raises ValueError for a map of the wrong shape.
        """
        if height_mm.shape != self._shape:
            raise ValueError(f"height map must have shape {self._shape}, got {height_mm.shape}")
        img = self._shaded_again(height_mm)
        self._add_noise(img, frame_number)
        img += 0.5  # astype truncates: this makes it round to nearest
        np.clip(img, 0.0, 255.0, out=img)
        return img.astype(np.uint8)

    def render_shading(self, height_mm: np.ndarray) -> np.ndarray:
        """The noise-free float32 BGR image (for tests and calibration of perception)."""
        if height_mm.shape != self._shape:
            raise ValueError(f"height map must have shape {self._shape}, got {height_mm.shape}")
        return self._shaded(height_mm)

    def _shaded_again(self, height_mm: np.ndarray) -> np.ndarray:
        """:meth:`_shaded` (a new array), kept for the next frame when the map is read-only and
        owns its values: a card held still hands the same map to frame after frame, which then
        costs a copy instead of the shading."""
        last = self._last_shaded
        if last is not None and last[0] is height_mm:
            return last[1].copy()
        img = self._shaded(height_mm)
        if not height_mm.flags.writeable and height_mm.base is None:
            self._last_shaded = (height_mm, img.copy())
        return img

    def _shaded(self, height_mm: np.ndarray) -> np.ndarray:
        cfg = self.config
        h = np.asarray(height_mm, dtype=np.float32)
        img = self._at_rest.copy()
        rows = np.flatnonzero(np.any(h > 0.0, axis=1))
        if rows.size == 0:
            return img
        # Only the contact and the reach of the gel's smoothing differ from the gel at rest:
        # shade that window (a ball covers a tenth of the frame), and move the markers there
        # (outside it the gel, and so each marker, stays where it is at rest).
        cols = np.flatnonzero(np.any(h[rows[0]:rows[-1] + 1] > 0.0, axis=0))
        pad = self._reach_px
        win = (slice(max(0, rows[0] - pad), min(h.shape[0], rows[-1] + 1 + pad)),
               slice(max(0, cols[0] - pad), min(h.shape[1], cols[-1] + 1 + pad)))
        h_px = np.maximum(h[win], 0.0) * np.float32(1.0 / cfg.mm_per_px)
        gel = self._smooth(h_px)
        gx = cv2.Sobel(gel, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
        gy = cv2.Sobel(gel, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
        inv = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
        # cv2.transform has a fast path for 3 input channels only; the depth term is added after
        # (by OpenCV over the three channels: numpy's broadcast costs four times as much).
        part = cv2.transform(cv2.merge([gx * inv, gy * inv, inv]), self._shade)
        depth = gel * np.float32(cfg.mm_per_px * cfg.depth_shade_per_mm)
        cv2.add(part, cv2.merge([depth, depth, depth]), dst=part)
        region = self._background[win] + part
        if self._markers is not None:
            self._mark(region, self._moved_cover(win, gx, gy))
        img[win] = region
        return img

    def _moved_cover(self, win: tuple[slice, slice], gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
        """The marker coverage inside ``win``, the markers displaced by the gel's slopes there."""
        assert self._markers is not None
        if self.config.marker_shift_gain == 0:
            return self._markers[win]
        # A marker at p shows up at p + d(p); sampling at p - d approximates the inverse.
        gain = np.float32(self.config.marker_shift_gain)
        map_x = self._grid_x[win] + gx * gain
        map_y = self._grid_y[win] + gy * gain
        return cv2.remap(self._markers, map_x, map_y, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def _mark(self, img: np.ndarray, cover: np.ndarray) -> None:
        """Darkens ``img`` (in place) toward the markers' grey by their coverage."""
        a = cover[:, :, None]
        img *= 1.0 - a
        img += a * np.float32(self.config.marker_grey)

    def _smooth(self, h_px: np.ndarray) -> np.ndarray:
        cfg = self.config
        gel = h_px
        if cfg.gel_skirt_px > 1:
            k = (cfg.gel_skirt_px, cfg.gel_skirt_px)
            skirt = cv2.blur(cv2.blur(h_px, k), k)
            gel = np.maximum(h_px, skirt * np.float32(cfg.gel_skirt_gain))
        if cfg.gel_blur_sigma_px > 0:
            gel = cv2.GaussianBlur(gel, (0, 0), cfg.gel_blur_sigma_px)
        return gel

    def _add_noise(self, img: np.ndarray, frame_number: int | None) -> None:
        if self.config.noise_sigma <= 0:
            return
        if frame_number is None:
            key = _mix64(self.seed, 0x5EED, self._calls)
            self._calls += 1
        else:
            key = _mix64(self.seed, 0xF0A3, int(frame_number))
        n = img.size
        start = key % (self._noise_bank.size - n + 1)
        img += self._noise_bank[start:start + n].reshape(img.shape)

    # ------------------------------------------------------------------ precomputation

    def _make_noise_bank(self) -> np.ndarray:
        n = self._shape[0] * self._shape[1] * 3
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 0x6E015E]))
        bank = rng.standard_normal(4 * n, dtype=np.float32) * np.float32(self.config.noise_sigma)
        bank.setflags(write=False)
        return bank

    def _make_shading_matrix(self) -> np.ndarray:
        """3x4 matrix taking (gx/|n|, gy/|n|, 1/|n|, 1) to the BGR change vs. flat gel."""
        m = np.zeros((3, 4), np.float64)
        for light in self.config.lights:
            az = math.radians(light.azimuth_deg)
            el = math.radians(light.elevation_deg)
            # Image y points down, azimuth is counted with y up.
            lx, ly, lz = math.cos(az) * math.cos(el), -math.sin(az) * math.cos(el), math.sin(el)
            for c in range(3):
                gain = light.bgr[c]
                # The gel surface is z = -h, so its normal is (dh/dx, dh/dy, 1) / |n|.
                m[c, 0] += gain * lx
                m[c, 1] += gain * ly
                m[c, 2] += gain * lz
                m[c, 3] -= gain * lz
        return m.astype(np.float32)

    def _make_background(self) -> np.ndarray:
        cfg = self.config
        h, w = self._shape
        ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
        u = (xs - (w - 1) / 2) / ((w - 1) / 2)
        v = -(ys - (h - 1) / 2) / ((h - 1) / 2)
        bg = np.empty((h, w, 3), np.float32)
        bg[:] = np.asarray(cfg.background_bgr, np.float32)
        for light in cfg.lights:
            az = math.radians(light.azimuth_deg)
            side = np.clip(u * math.cos(az) + v * math.sin(az), 0.0, None)
            total = max(sum(light.bgr), 1e-9)
            for c in range(3):
                bg[:, :, c] += cfg.background_side_gain * side * (light.bgr[c] / total)
        # The measured bowl in the fit's coordinates (u, v in -0.5..0.5, v down).
        fu, fv = u / 2.0, -v / 2.0
        for term, (b, g, r) in zip((fu * fu, fu * fv, fv * fv), cfg.background_bowl_bgr, strict=True):
            bg += term[:, :, None] * np.asarray((b, g, r), np.float32)
        r2 = (u * u + v * v) / 2.0
        bg *= (1.0 - cfg.vignette * r2)[:, :, None]
        return bg

    def _make_markers(self) -> np.ndarray:
        """Marker coverage in [0, 1] (1 at a dot's centre), soft-edged, on a regular grid."""
        cfg = self.config
        h, w = self._shape
        cover = np.zeros((h, w), np.float32)
        ys = (np.arange(cfg.marker_rows) + 0.5) * h / cfg.marker_rows
        xs = (np.arange(cfg.marker_cols) + 0.5) * w / cfg.marker_cols
        scale = 4  # draw at 4x and shrink, for anti-aliased edges
        big = np.zeros((h * scale, w * scale), np.uint8)
        for y in ys:
            for x in xs:
                cv2.circle(big, (round(x * scale), round(y * scale)),
                           round(cfg.marker_radius_px * scale), 255, -1, lineType=cv2.LINE_AA)
        cover = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
        return cover


def _mix64(*values: int) -> int:
    """A splitmix64-style hash of integers: cheap, stable across runs and platforms."""
    mask = (1 << 64) - 1
    z = 0x9E3779B97F4A7C15
    for v in values:
        z = (z ^ (v & mask)) * 0xBF58476D1CE4E5B9 & mask
        z = (z ^ (z >> 31)) * 0x94D049BB133111EB & mask
        z ^= z >> 29
    return z
