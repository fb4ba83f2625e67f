"""The GelSight renderer's fast paths (issue 25) draw what the plain computation draws.

The plain computation shades the whole frame: the background copied, every pixel's slope
and shade added, then the markers displaced over the whole frame (a remap, identity where
the gel is flat) and blended over the whole frame. The fast path starts from the gel at rest
(the markers blended in once) and shades, displaces and blends only a window around the
press, as wide as the gel's smoothing reaches. Pinned here, with and without markers, for
presses in the middle, at the borders, several at once, and an empty gel: the shading to
1e-4 grey levels (OpenCV's box filter keeps running sums, whose rounding depends on where a
row starts), the delivered bytes equal but for at most 1 in 10,000 pixels off by one level.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from drivers.sim import contact as shapes
from drivers.sim.gelsight import GelSightRenderer, GelSightSimConfig

EMPTY = np.zeros((240, 320), np.float32)


def plain_shaded(r: GelSightRenderer, height_mm: np.ndarray) -> np.ndarray:
    """The renderer's shading before issue 25 (the computation the fast path replaces)."""
    cfg = r.config
    h = np.asarray(height_mm, dtype=np.float32)
    img = r.background.copy()
    rows = np.flatnonzero(np.any(h > 0.0, axis=1))
    grad = None
    if rows.size:
        win = (slice(None), slice(None))
        h_px = np.maximum(h[win], 0.0) * np.float32(1.0 / cfg.mm_per_px)
        gel = r._smooth(h_px)
        gx = cv2.Sobel(gel, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
        gy = cv2.Sobel(gel, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
        inv = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
        part = cv2.transform(cv2.merge([gx * inv, gy * inv, inv]), r._shade)
        part += (gel * np.float32(cfg.mm_per_px * cfg.depth_shade_per_mm))[:, :, None]
        img[win] += part
        full_gx = np.zeros(h.shape, np.float32)
        full_gy = np.zeros(h.shape, np.float32)
        full_gx[win], full_gy[win] = gx, gy
        grad = (full_gx, full_gy)
    if r._markers is not None:
        cover = r._markers
        if grad is not None and cfg.marker_shift_gain != 0:
            ys, xs = np.mgrid[0:cfg.height_px, 0:cfg.width_px].astype(np.float32)
            gain = np.float32(cfg.marker_shift_gain)
            cover = cv2.remap(cover, xs + grad[0] * gain, ys + grad[1] * gain, cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        a = cover[:, :, None]
        img *= 1.0 - a
        img += a * np.float32(cfg.marker_grey)
    return img


def plain_render(r: GelSightRenderer, height_mm: np.ndarray, frame_number: int) -> np.ndarray:
    img = plain_shaded(r, height_mm)
    r._add_noise(img, frame_number)
    img += 0.5
    np.clip(img, 0.0, 255.0, out=img)
    return img.astype(np.uint8)


PRESSES = {
    "empty": EMPTY,
    "small ball": shapes.sphere(4.0, 0.5, (1.0, -0.5)),
    "large ball": shapes.sphere(10.0, 1.0, (1.0, -1.0)),
    "ball at the corner": shapes.sphere(6.0, 0.8, (-9.0, 6.5)),
    "seed": shapes.ellipsoid((6.0, 3.0, 5.0), 0.6, (1.0, -1.0), 30.0),
    "box": shapes.box((6.0, 4.0), 0.4, edge_radius_mm=0.5),
    "card": shapes.embossed_card("digits", (0.0, 0.0)),
    "two balls": np.maximum(shapes.sphere(3.0, 0.4, (-6.0, 0.0)), shapes.sphere(3.0, 0.4, (6.0, 2.0))),
    "one pixel": np.where(np.arange(240 * 320).reshape(240, 320) == 5000, 0.3, 0.0).astype(np.float32),
}


@pytest.mark.parametrize("markers", [False, True], ids=["plain gel", "marker gel"])
@pytest.mark.parametrize("name", list(PRESSES))
def test_rendered_bytes_are_those_of_the_plain_computation(markers: bool, name: str) -> None:
    renderer = GelSightRenderer(GelSightSimConfig(markers=markers), seed=7)
    height = PRESSES[name]
    assert_same(renderer, height)


def assert_same(renderer: GelSightRenderer, height: np.ndarray) -> None:
    np.testing.assert_allclose(renderer.render_shading(height), plain_shaded(renderer, height),
                               rtol=0, atol=1e-4)
    for frame in range(8):
        fast = renderer.render(height, frame_number=frame).astype(np.int16)
        plain = plain_render(renderer, height, frame).astype(np.int16)
        assert np.abs(fast - plain).max() <= 1
        assert np.count_nonzero(fast != plain) <= fast.size // 10_000


def test_markers_without_displacement_are_the_plain_computation() -> None:
    renderer = GelSightRenderer(GelSightSimConfig(markers=True, marker_shift_gain=0.0), seed=2)
    assert_same(renderer, PRESSES["large ball"])


def test_a_frame_after_a_press_is_not_marked_by_it() -> None:
    """The cached gel at rest is never written to: an empty frame after a press is as before."""
    renderer = GelSightRenderer(GelSightSimConfig(markers=True), seed=3)
    before = renderer.render(EMPTY, frame_number=4)
    renderer.render(PRESSES["large ball"], frame_number=5)
    np.testing.assert_array_equal(renderer.render(EMPTY, frame_number=4), before)


def test_the_window_reaches_as_far_as_the_gels_smoothing() -> None:
    """A wider skirt or blur widens the window with it (a one-pixel press spreads that far)."""
    for cfg in (GelSightSimConfig(gel_skirt_px=31), GelSightSimConfig(gel_blur_sigma_px=3.0),
                GelSightSimConfig(gel_skirt_px=0, gel_blur_sigma_px=0.0)):
        assert_same(GelSightRenderer(cfg, seed=1), PRESSES["one pixel"])


def read_only(height: np.ndarray) -> np.ndarray:
    out = height.copy()
    out.setflags(write=False)
    return out


@pytest.mark.parametrize("markers", [False, True], ids=["plain gel", "marker gel"])
def test_a_map_handed_again_is_shaded_once_and_drawn_as_the_first_time(markers: bool) -> None:
    """A card held still hands the same read-only map to every frame: each frame is what a
    fresh renderer draws from it, whatever came between."""
    config = GelSightSimConfig(markers=markers)
    renderer, fresh = GelSightRenderer(config, seed=5), GelSightRenderer(config, seed=5)
    card, ball = read_only(PRESSES["card"]), read_only(PRESSES["large ball"])
    for frame, height in enumerate((card, card, ball, card, card, EMPTY, card)):
        drawn = renderer.render(height, frame_number=frame)
        drawn[:] = 0  # a caller that writes into its frame changes no later one
        np.testing.assert_array_equal(renderer.render(height, frame_number=frame),
                                      fresh.render(height.copy(), frame_number=frame))
    assert renderer._last_shaded is not None and renderer._last_shaded[0] is card


def test_a_writable_map_is_shaded_afresh_every_time() -> None:
    """A map that can change between two frames (the singulation object's) is never reused."""
    renderer, fresh = GelSightRenderer(seed=6), GelSightRenderer(seed=6)
    height = PRESSES["small ball"].copy()
    renderer.render(height, frame_number=0)
    height[:] = PRESSES["large ball"]
    np.testing.assert_array_equal(renderer.render(height, frame_number=1),
                                  fresh.render(PRESSES["large ball"], frame_number=1))
    assert renderer._last_shaded is None
