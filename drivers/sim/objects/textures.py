"""Surface relief of the catalogue objects as periodic height tiles (mm), built once.

A tile is a square float32 raster of ``TILE_PX`` pixels at the sensor's mm per pixel,
periodic in both directions (features on lattices with a whole number of cells per tile;
random features placed with toroidal distances), so a rolling object can be sampled at any
surface offset with wrap-around. Heights are relative to the smooth surface: > 0 raised
(bumps, ridges, seeds), < 0 recessed (dimples, pits, pores). Random features depend only on
the object's name: the same physical object in every trial.
"""

from __future__ import annotations

import functools
import math
import zlib

import numpy as np

from drivers.sim.objects.catalogue import Texture

TILE_PX = 512
PAD_PX = 208
"""Wrapped margin of :func:`padded_tile`: half the diagonal of a 320x240 frame, and more."""


@functools.lru_cache(maxsize=32)
def tile(texture: Texture, mm_per_px: float, name: str) -> np.ndarray:
    """The read-only height tile (mm) of ``texture`` for object ``name``."""
    size_mm = TILE_PX * mm_per_px
    c = (np.arange(TILE_PX, dtype=np.float64) + 0.5) * mm_per_px
    u, v = np.meshgrid(c, c)  # u along the image columns, v along the rows
    rng = np.random.default_rng(zlib.crc32(f"texture:{name}".encode()))
    kind, p, depth, f = texture.kind, texture.pitch_mm, texture.depth_mm, texture.feature_mm
    if kind == "smooth" or depth == 0.0:
        out = np.zeros_like(u)
    elif kind == "layer_lines":
        # FDM layers: rounded ridges of one layer height, along the print's horizontal.
        n = max(1, round(size_mm / p))
        out = depth * 0.5 * (1.0 - np.cos(2 * math.pi * n * v / size_mm))
    elif kind == "ridges":
        # Longitudinal ribs of a seed coat: a ridge profile whose spacing wanders a little.
        n = max(1, round(size_mm / p))
        phase = 2 * math.pi * n * u / size_mm
        phase = phase + 0.6 * np.sin(2 * math.pi * v / size_mm + rng.uniform(0, 2 * math.pi))
        out = depth * np.clip(np.cos(phase), 0.0, None) ** 2
    elif kind == "knurl":
        # Crossed V-grooves at +-45 deg, as on a knurled print.
        n = max(1, round(size_mm / p))
        a = np.abs(((n * (u + v) / size_mm) % 1.0) - 0.5) * 2.0
        b = np.abs(((n * (u - v) / size_mm) % 1.0) - 0.5) * 2.0
        out = depth * np.minimum(a, b)
    elif kind in ("bumps", "dimples", "achenes"):
        centres = _hex_lattice(size_mm, p)
        if kind == "achenes":
            centres = centres + rng.normal(0.0, 0.08 * p, centres.shape)
        out = _caps(u, v, centres % size_mm, f / 2.0, depth, size_mm)
    elif kind in ("pits", "pores"):
        count = max(1, round(size_mm * size_mm / (p * p)))
        centres = rng.uniform(0.0, size_mm, (count, 2))
        out = _caps(u, v, centres, f / 2.0, depth, size_mm)
    elif kind == "reticulate":
        # The peanut shell's net: ridges along the edges of a random cell pattern.
        count = max(4, round(size_mm * size_mm / (p * p)))
        seeds = rng.uniform(0.0, size_mm, (count, 2))
        from scipy.spatial import cKDTree  # slow to import; only textured objects need it

        tree = cKDTree(seeds, boxsize=size_mm)
        pts = np.stack([u.ravel() % size_mm, v.ravel() % size_mm], axis=1)
        dist, _ = tree.query(pts, k=2)
        edge = (dist[:, 1] - dist[:, 0]) / 2.0
        out = (depth * np.clip(1.0 - edge / (f / 2.0), 0.0, None) ** 2).reshape(u.shape)
    else:  # pragma: no cover - the catalogue parser admits only the kinds above
        raise ValueError(f"unknown texture kind {kind!r}")
    out = np.ascontiguousarray(out, dtype=np.float32)
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=32)
def padded_tile(texture: Texture, mm_per_px: float, name: str) -> np.ndarray:
    """:func:`tile` with ``PAD_PX`` of wrapped margin on every side (read-only)."""
    out = np.pad(tile(texture, mm_per_px, name), PAD_PX, mode="wrap")
    out.setflags(write=False)
    return out


def _hex_lattice(size_mm: float, pitch_mm: float) -> np.ndarray:
    """Centres of a hexagonal lattice that tiles a square of ``size_mm`` (pitch adjusted)."""
    cols = max(1, round(size_mm / pitch_mm))
    rows = max(2, 2 * round(size_mm / (pitch_mm * math.sqrt(3.0))))
    dx, dy = size_mm / cols, size_mm / rows
    out = [((i + 0.5 * (j % 2)) * dx, j * dy) for j in range(rows) for i in range(cols)]
    return np.asarray(out, np.float64)


def _caps(u: np.ndarray, v: np.ndarray, centres: np.ndarray, radius_mm: float, depth_mm: float,
          size_mm: float) -> np.ndarray:
    """Spherical caps (depth > 0: bumps, < 0: dimples) of footprint radius ``radius_mm``."""
    from scipy.spatial import cKDTree

    tree = cKDTree(centres % size_mm, boxsize=size_mm)
    pts = np.stack([u.ravel() % size_mm, v.ravel() % size_mm], axis=1)
    dist, _ = tree.query(pts, k=1)
    r = np.clip(dist / radius_mm, 0.0, 1.0)
    return (depth_mm * (1.0 - r * r)).reshape(u.shape)
