"""The gel's indentation map of a held singulation object, built from a frozen capture.

The object's surface near its gel-side support point (the exact ellipsoid, widened by the
object's own compliance: a soft foam flattens, ``R_eff = R (1 + k_gel / (2 k_object))``), its
texture (:mod:`drivers.sim.objects.textures`, rolling and turning with the surface) and the
rice grains stuck on the gel (6.5 x 2.5 mm ellipsoids pressed as far as the surface beneath
them plus their relief). Bearing grains hold the surface off the gel by the standoff. Work
is confined to windows around the contact and each grain. Coordinates as in
:mod:`drivers.sim.contact` (gel frame, mm) and :mod:`drivers.sim.objects.geometry` (wrist).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drivers.sim import contact
from drivers.sim.objects import geometry as geo
from drivers.sim.objects.catalogue import MediaSpec, ObjectSpec
from drivers.sim.objects.textures import PAD_PX, TILE_PX, padded_tile


@dataclass(frozen=True)
class Grain:
    """A rice grain stuck on the gel: centre (gel frame, mm) and in-plane angle."""

    x_mm: float
    y_mm: float
    angle_deg: float


@dataclass(frozen=True)
class Capture:
    """Everything a gel map needs, copied at a frame instant."""

    spec: ObjectSpec
    name: str                        # the catalogue entry's (seeds its texture)
    media: MediaSpec
    body: geo.Shape
    orientation: geo.Mat3
    contact_mm: tuple[float, float]  # support point on the gel, gel frame (x, y)
    gel_angle_rad: float             # gel frame turned against the wrist frame
    indent_mm: float
    standoff_mm: float
    flatten: float
    texture_uv_mm: tuple[float, float]
    texture_angle_rad: float
    grains: tuple[Grain, ...]
    shape: tuple[int, int]
    mm_per_px: float
    max_indent_mm: float
    textured: bool = True

    def render(self) -> np.ndarray:
        """The indentation map (mm) of this capture."""
        return _render(self)


def inverse_moment(shape: geo.Shape, r: geo.Mat3) -> tuple[float, ...]:
    m = np.asarray(shape.moment(r), np.float64)
    return tuple(float(v) for v in np.linalg.inv(m).ravel())


def surface_g(n: tuple[float, ...], y: float, x: float) -> float | None:
    """Height along g of the ellipsoid ``p' N p = 1`` above the point (y, x), or None."""
    a = n[0]
    b = n[1] * y + n[2] * x
    c = n[4] * y * y + 2 * n[5] * y * x + n[8] * x * x - 1.0
    disc = b * b - a * c
    if disc < 0:
        return None
    return (-b + math.sqrt(disc)) / a


def to_wrist(dx: float, dy: float, gel_angle: float) -> tuple[float, float]:
    """A gel-frame offset (x, y) in the wrist frame."""
    if not gel_angle:
        return dx, dy
    c, s = math.cos(gel_angle), math.sin(gel_angle)
    return c * dx - s * dy, s * dx + c * dy


@dataclass(frozen=True)
class Surface:
    """The ellipsoid near its gel-side support point: ``N = M^-1`` (flattened), the support
    ``h`` and the support point's offset from the centre, wrist (y, x)."""

    normal: tuple[float, ...]
    support_mm: float
    offset_mm: tuple[float, float]


def _surface(cap: Capture) -> Surface:
    r = cap.orientation
    return Surface(inverse_moment(cap.body, r), cap.body.support_mm(r),
                    cap.body.contact_offset_mm(r))


def radii_mm(surf: Surface) -> tuple[float, float]:
    """Radii of curvature of the surface at the support point, along y and across x."""
    out = []
    for dy, dx in ((0.5, 0.0), (0.0, 0.5)):
        pg = surface_g(surf.normal, surf.offset_mm[0] + dy, surf.offset_mm[1] + dx)
        gap = surf.support_mm - pg if pg is not None else 1.0
        out.append(0.25 / (2.0 * max(gap, 1e-6)))
    return out[0], out[1]


def _render(cap: Capture) -> np.ndarray:
    """The indentation map (mm) of a capture: object surface with texture, plus grains."""
    surf = _surface(cap)
    out = np.zeros(cap.shape, np.float32)
    mpp = cap.mm_per_px
    tex = (padded_tile(cap.spec.texture, mpp, cap.name)
           if cap.spec.texture.depth_mm and cap.textured else None)
    relief_top = max(cap.spec.texture.depth_mm, 0.0) if tex is not None else 0.0
    sink = cap.indent_mm - cap.standoff_mm + relief_top
    # The body touches where its gap to the gel is below the sink: within sqrt(2 R sink) of
    # the support point for its largest radius of curvature R (widened by its compliance).
    radius = max(radii_mm(surf)) * cap.flatten
    reach = min(math.sqrt(2.0 * radius * max(sink, 0.0)) + 0.5, 40.0)
    cx, cy = cap.contact_mm
    win = _window(cx, cy, reach, cap.shape, mpp) if sink > 0 else None
    touched = []  # the windows written: the cap below need not pass over the flat gel
    if win is not None:
        touched.append(win)
        xs, ys = contact.pixel_grid_mm(cap.shape, mpp)
        # The pixel grid varies along one axis each: a row of x and a column of y, broadcast
        # where they meet (the same float32 operations per pixel as on full windows).
        dx = xs[0:1, win[1]] - np.float32(cx)
        dy = ys[win[0], 0:1] - np.float32(cy)
        if cap.gel_angle_rad:
            c, s = np.float32(math.cos(cap.gel_angle_rad)), np.float32(math.sin(cap.gel_angle_rad))
            dx, dy = c * dx - s * dy, s * dx + c * dy
        k = np.float32(1.0 / math.sqrt(cap.flatten))
        y = np.float32(surf.offset_mm[0]) + dy * k
        x = np.float32(surf.offset_mm[1]) + dx * k
        n = surf.normal
        b = np.float32(n[1]) * y + np.float32(n[2]) * x
        c_ = np.float32(n[4]) * y * y + np.float32(2 * n[5]) * y * x + np.float32(n[8]) * x * x
        disc = b * b - np.float32(n[0]) * (c_ - np.float32(1.0))
        inside = disc >= 0
        np.maximum(disc, np.float32(0.0), out=disc)
        pg = (-b + np.sqrt(disc)) / np.float32(n[0])
        # Bearing grains hold the surface off the gel by the standoff.
        depth = np.float32(cap.indent_mm - cap.standoff_mm - surf.support_mm) + pg
        if tex is not None:
            depth += _texture_patch(tex, cap, win, mpp)
        np.maximum(depth, np.float32(0.0), out=depth)
        np.copyto(out[win], depth, where=inside)  # out is flat gel (0) until here
    if cap.grains:
        touched += _draw_grains(out, cap, surf)
    cap_mm = np.float32(cap.max_indent_mm + cap.media.grain_relief_mm)
    for w in touched if cap_mm >= 0 else [(slice(None), slice(None))]:
        np.minimum(out[w], cap_mm, out=out[w])
    return out


def _window(cx: float, cy: float, reach_mm: float, shape: tuple[int, int],
            mpp: float) -> tuple[slice, slice] | None:
    h, w = shape
    col = cx / mpp + (w - 1) / 2
    row = cy / mpp + (h - 1) / 2
    r = reach_mm / mpp + 1
    c0, c1 = max(0, math.floor(col - r)), min(w, math.ceil(col + r) + 1)
    r0, r1 = max(0, math.floor(row - r)), min(h, math.ceil(row + r) + 1)
    if c0 >= c1 or r0 >= r1:
        return None
    return slice(r0, r1), slice(c0, c1)


def _texture_patch(tex: np.ndarray, cap: Capture, win: tuple[slice, slice],
                   mpp: float) -> np.ndarray:
    """The texture under the window, rolled and turned with the object's surface."""
    import cv2  # only when a frame is rendered: the sim's configuration checks need no OpenCV

    h, w = cap.shape
    rows, cols = win
    cx, cy = cap.contact_mm
    # Window pixel (j, i) lies at gel offset d = ((c0 + j - (w-1)/2) mpp - cx, ...); the
    # surface coordinate there is uv0 + Rot(angle) d / sqrt(flatten), in tile pixels.
    ang = cap.texture_angle_rad
    ca, sa = math.cos(ang), math.sin(ang)
    k = 1.0 / math.sqrt(cap.flatten)
    ox = (cols.start - (w - 1) / 2) * mpp - cx
    oy = (rows.start - (h - 1) / 2) * mpp - cy
    u0, v0 = cap.texture_uv_mm
    a11, a12 = ca * k, -sa * k
    a21, a22 = sa * k, ca * k
    tu, tv = (u0 + a11 * ox + a12 * oy) / mpp, (v0 + a21 * ox + a22 * oy) / mpp
    size = (cols.stop - cols.start, rows.stop - rows.start)
    # The tile is padded by a wrapped margin of half a frame's diagonal, so shifting the
    # window's centre into the first period keeps every sample inside: no slow wrap border.
    half_w, half_h = size[0] / 2, size[1] / 2
    cu = tu + a11 * half_w + a12 * half_h
    cv = tv + a21 * half_w + a22 * half_h
    tu += PAD_PX - math.floor(cu / TILE_PX) * TILE_PX
    tv += PAD_PX - math.floor(cv / TILE_PX) * TILE_PX
    m = np.array([[a11, a12, tu], [a21, a22, tv]], np.float64)
    return cv2.warpAffine(tex, m, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)


def _draw_grains(out: np.ndarray, cap: Capture, surf: Surface) -> list[tuple[slice, slice]]:
    """Each grain pressed as far as the object's surface beneath it plus its relief; the
    windows drawn into."""
    gl, gw, gt = (v / 2 for v in cap.media.grain_size_mm)
    cx, cy = cap.contact_mm
    k = 1.0 / math.sqrt(cap.flatten)
    xs, ys = contact.pixel_grid_mm(cap.shape, cap.mm_per_px)
    drawn = []
    for grain in cap.grains:
        dx, dy = to_wrist(grain.x_mm - cx, grain.y_mm - cy, cap.gel_angle_rad)
        pg = surface_g(surf.normal, surf.offset_mm[0] + dy * k, surf.offset_mm[1] + dx * k)
        if pg is None:
            continue
        press = (cap.indent_mm - cap.standoff_mm - (surf.support_mm - pg)
                 + cap.media.grain_relief_mm)
        if press <= 0:
            continue
        press = min(press, 2 * gt)
        frac = math.sqrt(max(0.0, 1.0 - ((gt - press) / gt) ** 2))
        win = _window(grain.x_mm, grain.y_mm, gl * frac, cap.shape, cap.mm_per_px)
        if win is None:
            continue
        a = math.radians(grain.angle_deg)
        c, s = np.float32(math.cos(a)), np.float32(math.sin(a))
        ddx = xs[win] - np.float32(grain.x_mm)
        ddy = ys[win] - np.float32(grain.y_mm)
        u = c * ddx - s * ddy
        v = s * ddx + c * ddy
        q = 1.0 - (u / np.float32(gl)) ** 2 - (v / np.float32(gw)) ** 2
        depth = np.float32(press - gt) + np.float32(gt) * np.sqrt(np.clip(q, 0.0, None))
        depth[q <= 0] = 0.0
        np.maximum(out[win], depth, out=out[win])
        drawn.append(win)
    return drawn
