"""Indentation-depth maps on the gel for simple shapes and an embossed credit card.

Every function returns a float32 map of shape ``shape`` (default (240, 320)) holding how deep,
in mm, the object presses into the gel at each pixel; 0 where nothing touches, so the true
contact area in pixels is ``np.count_nonzero(h > 0)``. Maps combine with ``np.maximum``.

Sensor coordinates: ``x_mm`` along the image columns (right), ``y_mm`` along the image rows
(down), origin at the image centre; pixel ``(row, col)`` has its centre at
``x = (col - (W - 1) / 2) * mm_per_px``, ``y = (row - (H - 1) / 2) * mm_per_px``.
In-plane angles turn counter-clockwise on the image (from +x toward -y).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

DEFAULT_SHAPE: tuple[int, int] = (240, 320)
DEFAULT_MM_PER_PX: float = 0.0634

CARD_SIZE_MM: tuple[float, float] = (85.5, 54.0)
"""ID-1 card, long x short edge (ISO 7810)."""
CARD_DIGITS: str = "4000 1234 5678 9010"
EMBOSS_MM: float = 0.46
"""Height of ISO 7811 embossed characters above the card face."""
CHAR_SIZE_MM: tuple[float, float] = (2.5, 4.0)
"""Width x height of one embossed character."""
CHAR_PITCH_MM: float = 3.63
"""Character pitch of the number line (7 characters per inch)."""
LINE_LEFT_MM: float = 10.18
"""Left edge of the first character, from the card's left edge (ISO 7811-1, approximate)."""
LINE_BASELINE_MM: float = 21.42
"""Baseline of the number line, above the card's bottom edge (ISO 7811-1, approximate)."""


def pixel_grid_mm(shape: tuple[int, int] = DEFAULT_SHAPE,
                  mm_per_px: float = DEFAULT_MM_PER_PX) -> tuple[np.ndarray, np.ndarray]:
    """Returns read-only float32 ``(x_mm, y_mm)`` of every pixel centre (sensor coordinates)."""
    return _grid(tuple(shape), float(mm_per_px))


@functools.lru_cache(maxsize=8)
def _grid(shape: tuple[int, int], mm_per_px: float) -> tuple[np.ndarray, np.ndarray]:
    h, w = shape
    xs = (np.arange(w, dtype=np.float32) - (w - 1) / 2) * np.float32(mm_per_px)
    ys = (np.arange(h, dtype=np.float32) - (h - 1) / 2) * np.float32(mm_per_px)
    x, y = np.meshgrid(xs, ys)
    x.setflags(write=False)
    y.setflags(write=False)
    return x, y


def _window(center_mm: Sequence[float], reach_mm: float, shape: tuple[int, int],
            mm_per_px: float) -> tuple[slice, slice] | None:
    """Rows/cols within ``reach_mm`` of ``center_mm``, or None if that lies outside the image."""
    h, w = shape
    cx = center_mm[0] / mm_per_px + (w - 1) / 2
    cy = center_mm[1] / mm_per_px + (h - 1) / 2
    r = reach_mm / mm_per_px + 1
    c0, c1 = max(0, math.floor(cx - r)), min(w, math.ceil(cx + r) + 1)
    r0, r1 = max(0, math.floor(cy - r)), min(h, math.ceil(cy + r) + 1)
    if c0 >= c1 or r0 >= r1:
        return None
    return slice(r0, r1), slice(c0, c1)


def _local(center_mm: Sequence[float], angle_deg: float, win: tuple[slice, slice],
           shape: tuple[int, int], mm_per_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates of ``win`` in the object's frame (centred, turned by ``angle_deg``)."""
    x, y = _grid(shape, mm_per_px)
    dx = x[win] - np.float32(center_mm[0])
    dy = y[win] - np.float32(center_mm[1])
    if angle_deg == 0.0:
        return dx, dy
    a = math.radians(angle_deg)
    c, s = np.float32(math.cos(a)), np.float32(math.sin(a))
    # Counter-clockwise on the image (y down) is a clockwise turn in (x, y) coordinates.
    return c * dx - s * dy, s * dx + c * dy


def sphere(radius_mm: float, indent_mm: float, center_mm: Sequence[float] = (0.0, 0.0), *,
           shape: tuple[int, int] = DEFAULT_SHAPE,
           mm_per_px: float = DEFAULT_MM_PER_PX) -> np.ndarray:
    """A sphere of ``radius_mm`` pressed ``indent_mm`` deep (at its lowest point) into the gel.

    The contact is a disc of radius ``sqrt(2 R d - d^2)``; ``indent_mm <= 0`` gives no contact.
    """
    if radius_mm <= 0:
        raise ValueError(f"radius_mm must be > 0, got {radius_mm}")
    return ellipsoid((radius_mm, radius_mm, radius_mm), indent_mm, center_mm, shape=shape,
                     mm_per_px=mm_per_px)


def ellipsoid(semi_axes_mm: Sequence[float], indent_mm: float,
              center_mm: Sequence[float] = (0.0, 0.0), angle_deg: float = 0.0, *,
              shape: tuple[int, int] = DEFAULT_SHAPE,
              mm_per_px: float = DEFAULT_MM_PER_PX) -> np.ndarray:
    """An ellipsoid with semi-axes ``(a_x, a_y, a_z)`` mm (``a_z`` along the gel normal),
    turned by ``angle_deg`` in the gel plane, pressed ``indent_mm`` deep."""
    ax, ay, az = (float(v) for v in semi_axes_mm)
    if min(ax, ay, az) <= 0:
        raise ValueError(f"semi_axes_mm must all be > 0, got {tuple(semi_axes_mm)}")
    out = np.zeros(shape, np.float32)
    if indent_mm <= 0:
        return out
    d = min(float(indent_mm), az)
    # Contact footprint: the ellipse where the surface lies deeper than the gel surface.
    frac = math.sqrt(max(0.0, 1.0 - ((az - d) / az) ** 2))
    win = _window(center_mm, max(ax, ay) * frac, shape, mm_per_px)
    if win is None:
        return out
    u, v = _local(center_mm, angle_deg, win, shape, mm_per_px)
    q = 1.0 - (u / np.float32(ax)) ** 2 - (v / np.float32(ay)) ** 2
    depth = np.float32(d - az) + np.float32(az) * np.sqrt(np.clip(q, 0.0, None))
    depth[q <= 0] = 0.0
    out[win] = np.clip(depth, 0.0, None)
    return out


def box(size_mm: Sequence[float], indent_mm: float, center_mm: Sequence[float] = (0.0, 0.0),
        angle_deg: float = 0.0, *, edge_radius_mm: float = 0.0,
        shape: tuple[int, int] = DEFAULT_SHAPE,
        mm_per_px: float = DEFAULT_MM_PER_PX) -> np.ndarray:
    """A box's flat face ``(size_x, size_y)`` mm pressed ``indent_mm`` deep, turned by
    ``angle_deg``; ``edge_radius_mm`` rounds its edges (the face shrinks by that much and the
    rim falls off as a quarter circle)."""
    sx, sy = (float(v) for v in size_mm)
    if sx <= 0 or sy <= 0:
        raise ValueError(f"size_mm must be > 0, got {tuple(size_mm)}")
    if edge_radius_mm < 0 or 2 * edge_radius_mm > min(sx, sy):
        raise ValueError(f"edge_radius_mm must be in [0, {min(sx, sy) / 2}], got {edge_radius_mm}")
    out = np.zeros(shape, np.float32)
    if indent_mm <= 0:
        return out
    win = _window(center_mm, math.hypot(sx, sy) / 2, shape, mm_per_px)
    if win is None:
        return out
    u, v = _local(center_mm, angle_deg, win, shape, mm_per_px)
    r = float(edge_radius_mm)
    ex = np.clip(np.abs(u) - np.float32(sx / 2 - r), 0.0, None)
    ey = np.clip(np.abs(v) - np.float32(sy / 2 - r), 0.0, None)
    inside = (np.abs(u) <= sx / 2) & (np.abs(v) <= sy / 2)
    if r > 0:
        e2 = ex * ex + ey * ey
        drop = np.float32(r) - np.sqrt(np.clip(np.float32(r * r) - e2, 0.0, None))
        drop[e2 >= r * r] = np.inf
        depth = np.float32(indent_mm) - drop
    else:
        depth = np.full(u.shape, np.float32(indent_mm))
    depth[~inside] = 0.0
    out[win] = np.clip(depth, 0.0, None)
    return out


# --------------------------------------------------------------------------- credit card


def embossed_card(face: str = "digits", offset_mm: Sequence[float] = (0.0, 0.0),
                  angle_deg: float = 0.0, press_mm: float = 0.15, *,
                  emboss_mm: float = EMBOSS_MM, recess_mm: float = 0.2,
                  digits: str = CARD_DIGITS, card_size_mm: Sequence[float] = CARD_SIZE_MM,
                  shape: tuple[int, int] = DEFAULT_SHAPE,
                  mm_per_px: float = DEFAULT_MM_PER_PX) -> np.ndarray:
    """A credit card pressed flat against the gel.

    Card frame: origin at the card's centre, x along the long edge, y along the short edge
    toward the bottom edge, as printed on the digit face. The card's centre lies at
    ``offset_mm`` in sensor coordinates and the card is turned by ``angle_deg``; with the
    defaults the number line (about 1.6 to 5.6 mm below the centre) runs across the view.
    Shift the card (e.g. ``offset_mm=(0, 20)`` puts its upper edge 7 mm above the image centre)
    to bring an edge into view; nothing touches beyond the card's edges.

    ``face="digits"``: the face with the characters raised by ``emboss_mm``; the face itself
    is pressed ``press_mm`` deep (negative: only the characters' tops touch).
    ``face="back"``: the flat back (mirrored, as seen from behind) pressed ``press_mm`` deep,
    with the characters recessed by ``recess_mm`` (0 for a perfectly flat back).
    """
    if face not in ("digits", "back"):
        raise ValueError(f"face must be 'digits' or 'back', got {face!r}")
    body, relief = _card_relief(face, (float(offset_mm[0]), float(offset_mm[1])),
                                float(angle_deg), digits, tuple(float(v) for v in card_size_mm),
                                tuple(shape), float(mm_per_px))
    if face == "digits":
        # With press_mm < 0 the face stays clear and only the characters' tops may touch.
        h = body * np.float32(press_mm) + relief * np.float32(emboss_mm)
    else:
        h = body * np.float32(press_mm) - relief * np.float32(recess_mm)
    np.clip(h, 0.0, None, out=h)
    return h


def _card_relief(face: str, offset_mm: tuple[float, float], angle_deg: float, digits: str,
                 card_size_mm: tuple[float, float], shape: tuple[int, int],
                 mm_per_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Card body coverage and character relief (both 0..1) warped into sensor pixels."""
    import cv2  # only when a card is drawn: the sim's configuration checks need no OpenCV

    raster = _card_raster(digits, card_size_mm, mm_per_px)
    rh, rw = raster.shape[:2]
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    mirror = -1.0 if face == "back" else 1.0
    h, w = shape
    # Sensor pixel -> sensor mm -> card mm (undo offset and turn, mirror for the back) ->
    # card raster pixel; composed into one affine map for warpAffine's inverse mode.
    k = 1.0 / mm_per_px
    to_mm = np.array([[mm_per_px, 0, -(w - 1) / 2 * mm_per_px],
                      [0, mm_per_px, -(h - 1) / 2 * mm_per_px], [0, 0, 1]])
    shift = np.array([[1, 0, -offset_mm[0]], [0, 1, -offset_mm[1]], [0, 0, 1]])
    unturn = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    flip = np.diag([mirror, 1.0, 1.0])
    to_raster = np.array([[k, 0, (rw - 1) / 2], [0, k, (rh - 1) / 2], [0, 0, 1]])
    m = (to_raster @ flip @ unturn @ shift @ to_mm)[:2]
    warped = cv2.warpAffine(raster, m, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0, 0))
    return np.ascontiguousarray(warped[:, :, 0]), np.ascontiguousarray(warped[:, :, 1])


@functools.lru_cache(maxsize=4)
def _card_raster(digits: str, card_size_mm: tuple[float, float],
                 mm_per_px: float) -> np.ndarray:
    """2-channel float32 raster of the whole card: body coverage and character relief."""
    import cv2  # only when a card is drawn: the sim's configuration checks need no OpenCV

    length, width = card_size_mm
    k = 1.0 / mm_per_px
    margin = 4
    rw, rh = round(length * k) + 2 * margin, round(width * k) + 2 * margin
    body = np.zeros((rh, rw), np.float32)
    body[margin:rh - margin, margin:rw - margin] = 1.0
    relief = np.zeros((rh, rw), np.float32)
    cw, ch = CHAR_SIZE_MM
    gw, gh = max(1, round(cw * k)), max(1, round(ch * k))
    top_mm = width - LINE_BASELINE_MM - ch  # from the top edge
    y0 = margin + round(top_mm * k)
    for i, char in enumerate(digits):
        if char == " ":
            continue
        x0 = margin + round((LINE_LEFT_MM + i * CHAR_PITCH_MM) * k)
        glyph = _glyph(char, gw, gh)
        relief[y0:y0 + gh, x0:x0 + gw] = np.maximum(relief[y0:y0 + gh, x0:x0 + gw], glyph)
    raster = cv2.merge([body, relief])
    raster.setflags(write=False)
    return raster


@functools.lru_cache(maxsize=64)
def _glyph(char: str, width_px: int, height_px: int) -> np.ndarray:
    """One character filling ``width_px`` x ``height_px``, anti-aliased, values 0..1."""
    import cv2  # only when a card is drawn: the sim's configuration checks need no OpenCV

    font, scale, thick = cv2.FONT_HERSHEY_SIMPLEX, 4.0, 11
    (tw, th), base = cv2.getTextSize(char, font, scale, thick)
    canvas = np.zeros((th + base + 2 * thick, tw + 2 * thick), np.uint8)
    cv2.putText(canvas, char, (thick, th + thick), font, scale, 255, thick, cv2.LINE_AA)
    ys, xs = np.nonzero(canvas > 127)
    if len(xs) == 0:
        raise ValueError(f"cannot draw character {char!r}")
    crop = canvas[ys.min():ys.max() + 1, xs.min():xs.max() + 1]
    out = cv2.resize(crop, (width_px, height_px), interpolation=cv2.INTER_AREA)
    return out.astype(np.float32) / 255.0
