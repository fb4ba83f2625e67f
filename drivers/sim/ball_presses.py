"""Ball presses rendered by the simulated GelSight, for ``calibrate-tactile --from-sim``.

The simulated sensor shades slopes with its own lights, not the real Mini's, so the depth
method needs a colour-to-slope table of its own; it is made the way a lab makes one for a real
sensor (docs/tactile.md): no-contact frames and a ball pressed at many places, then the same fit.
"""

from __future__ import annotations

import numpy as np

from . import contact as shapes
from .gelsight import GelSightRenderer

_REFERENCE_FRAMES = 8
_INDENT_MM = (0.5, 1.1)  # the depths a lab's presses span (docs/tactile.md, step 3)
_MARGIN_MM = 1.0  # press centres stay this far inside the frame (some presses still leave it)


def ball_presses(renderer: GelSightRenderer, *, diameter_mm: float, count: int,
                 seed: int = 0) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(no-contact frames, frames of ``count`` presses of a ball of ``diameter_mm``).

    The presses are spread uniformly over the gel at depths of 0.5 to 1.1 mm, drawn from
    ``seed``: the same arguments give the same frames.
    """
    if not diameter_mm > 0:
        raise ValueError(f"diameter_mm: expected a value > 0, got {diameter_mm!r}")
    if count < 1:
        raise ValueError(f"count: expected at least 1 press, got {count}")
    cfg = renderer.config
    shape = (cfg.height_px, cfg.width_px)
    empty = np.zeros(shape, np.float32)
    references = [renderer.render(empty) for _ in range(_REFERENCE_FRAMES)]
    rng = np.random.default_rng(seed)
    half_w = cfg.width_px * cfg.mm_per_px / 2.0 - _MARGIN_MM
    half_h = cfg.height_px * cfg.mm_per_px / 2.0 - _MARGIN_MM
    presses = []
    for _ in range(count):
        centre = (float(rng.uniform(-half_w, half_w)), float(rng.uniform(-half_h, half_h)))
        indent = float(rng.uniform(*_INDENT_MM))
        height = shapes.sphere(diameter_mm / 2.0, indent, centre, shape=shape, mm_per_px=cfg.mm_per_px)
        presses.append(renderer.render(height))
    return references, presses
