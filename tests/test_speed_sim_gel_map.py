"""The held object's gel map (issue 25's fast path) is the plain computation's, bit for bit.

The plain computation works on full windows of the pixel grid and caps the whole frame; the
fast path broadcasts a row of x against a column of y (the same float32 operations per pixel)
and caps only the windows drawn into (the flat gel around them is 0, below any cap).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_sim_singulation import Cell

from drivers.sim import contact
from drivers.sim.objects import gel_map
from drivers.sim.objects.gel_map import Capture, _draw_grains, _surface, _texture_patch, _window, radii_mm
from drivers.sim.objects.textures import padded_tile


def plain_render(cap: Capture) -> np.ndarray:
    """The gel map as computed before issue 25."""
    surf = _surface(cap)
    out = np.zeros(cap.shape, np.float32)
    mpp = cap.mm_per_px
    tex = (padded_tile(cap.spec.texture, mpp, cap.name)
           if cap.spec.texture.depth_mm and cap.textured else None)
    relief_top = max(cap.spec.texture.depth_mm, 0.0) if tex is not None else 0.0
    sink = cap.indent_mm - cap.standoff_mm + relief_top
    radius = max(radii_mm(surf)) * cap.flatten
    reach = min(math.sqrt(2.0 * radius * max(sink, 0.0)) + 0.5, 40.0)
    cx, cy = cap.contact_mm
    win = _window(cx, cy, reach, cap.shape, mpp) if sink > 0 else None
    if win is not None:
        xs, ys = contact.pixel_grid_mm(cap.shape, mpp)
        dx = xs[win] - np.float32(cx)
        dy = ys[win] - np.float32(cy)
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
        pg = (-b + np.sqrt(np.clip(disc, 0.0, None))) / np.float32(n[0])
        depth = np.float32(cap.indent_mm - cap.standoff_mm - surf.support_mm) + pg
        if tex is not None:
            depth += _texture_patch(tex, cap, win, mpp)
        depth[~inside] = 0.0
        out[win] = np.clip(depth, 0.0, None)
    if cap.grains:
        _draw_grains(out, cap, surf)
    np.minimum(out, np.float32(cap.max_indent_mm + cap.media.grain_relief_mm), out=out)
    return out


@pytest.fixture(scope="module", params=["golf_ball", "almond"])
def held(request: pytest.FixtureRequest) -> tuple[Cell, object]:
    cell = Cell(request.param, seed=2)
    cell.grasp_in_rice()
    cell.obj.place_grains(4, np.random.default_rng(1))
    return cell, cell.obj


VARIANTS = {
    "as held": {},
    "turned on the gel": {"gel_angle_rad": 0.7},
    "at the corner": {"contact_mm": (9.5, -7.0)},
    "off the gel": {"contact_mm": (40.0, 0.0)},
    "smooth": {"textured": False},
    "no grains": {"grains": ()},
    "deep": {"indent_mm": 1.5},
}


@pytest.mark.parametrize("indent_mm", [0.0, 0.05, 0.4])
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_gel_map_is_the_plain_computations(held, variant: str, indent_mm: float) -> None:
    cell, obj = held
    cap = dataclasses.replace(obj._capture(cell.world, indent_mm), **VARIANTS[variant])
    fast = gel_map._render(cap)
    plain = plain_render(cap)
    np.testing.assert_array_equal(fast, plain)
    if variant == "as held" and indent_mm > 0:
        assert np.count_nonzero(fast) > 1000  # a press to compare, not two empty maps
