"""Labelled tactile frames of a held catalogue object, for the classifier's data sets.

:func:`grasp_images` sets up the singulation object (:class:`~drivers.sim.objects.singulation.
BuriedObject`) held between the fingers at a seeded pose, squeezes it to a contact area and
renders frames with their references through the trial's own capture and renderer. The
classifier commands (``render-dataset``, ``train-classifier --from-sim``) find it by name in
``drivers.sim.objects``.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from drivers.base import ConfigFieldError

if TYPE_CHECKING:
    from drivers.sim.objects.singulation import BuriedObject


def grasp_images(object_name: str, *, seed: int, settings: Any, target_area_px: float,
                 grains: int = 0, count: int = 1,
                 measure_area: Callable[[np.ndarray, np.ndarray], float] | None = None,
                 ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Tactile frames of ``object_name`` held between the fingers, for a classifier's data set.

    Returns ``count`` pairs ``(frame, reference)``: BGR uint8 images of the configured sensor
    size (240x320 by default). The reference is the mean of 10 no-contact frames, as
    ``capture_reference`` takes it. Each frame shows the object at a seeded random roll, twist
    and offset on the gel, in the orientation friction holds when squeezed, with ``grains``
    rice grains stuck in the contact, squeezed until its contact area is ``target_area_px``
    (the caller's choice, e.g. the MPC's setpoint): the true area of the smooth body and the grains by
    default, or, with ``measure_area(frame, reference) -> px`` (e.g. the perception's contact
    area, which the MPC regulates in a trial), the measured area of the rendered frame.
    Rendered by the trial's own path: the held object's gel capture,
    :meth:`SimWorld.gel_height_mm` and the sensor's renderer with the config's noise, in the
    cell the checked ``settings`` describe (``bt_gripper.settings.RobotSettings`` or the whole
    configuration's). Deterministic in its arguments.

    Raises ConfigFieldError for a name that is not in the ``objects:`` catalogue and
    ValueError for ``count < 1``, ``grains < 0`` or a ``target_area_px`` that is not > 0.
    """
    from drivers.sim.gelsight import GelSightRenderer
    from drivers.sim.objects.singulation import BuriedObject
    from drivers.sim.world import SimWorld

    if count < 1 or grains < 0:
        raise ValueError(f"count must be >= 1 and grains >= 0, got count={count}, "
                         f"grains={grains}")
    if not (math.isfinite(target_area_px) and target_area_px > 0):
        raise ValueError(f"target_area_px must be a finite number > 0, got {target_area_px!r}")
    if object_name not in settings.objects:
        raise ConfigFieldError("sim.object", f"no object {object_name!r} in the objects: "
                                              f"catalogue")
    # The object alone in the cell, seeded, without faults: copies of checked sections (the
    # values need no checking again).
    sim = settings.sim.model_copy(update={"scene": [], "object": object_name})
    world = SimWorld.from_config(settings.model_copy(update={"seed": int(seed), "faults": [], "sim": sim}))
    (obj,) = [o for o in world.objects if isinstance(o, BuriedObject)]
    renderer = GelSightRenderer(world.config.tactile.render, seed=int(seed))
    empty = world.gel_height_mm(())
    ref_acc = np.zeros((*world.sensor_shape, 3), np.float32)
    for n in range(10):
        ref_acc += renderer.render(empty, frame_number=n)
    reference = np.clip(np.rint(ref_acc / 10.0), 0, 255).astype(np.uint8)
    target = float(target_area_px)
    rng = np.random.default_rng([int(seed), zlib.crc32(object_name.encode()), 0x6A5D])
    out = []
    for k in range(count):
        _pose_in_hand(obj, rng)
        obj.place_grains(grains, rng)
        number = 100 + k

        def frame_at(indent: float, number: int = number) -> np.ndarray:
            height = world.gel_height_mm((obj._capture(world, indent).render,))
            return renderer.render(height, frame_number=number)

        if measure_area is None:
            def area(indent: float) -> float:
                cap = obj._capture(world, indent, textured=False)
                return float(np.count_nonzero(cap.render() > 0))
        else:
            def area(indent: float) -> float:
                return float(measure_area(frame_at(indent), reference))
        indent = _bisect(area, target, world.config.contact.gel_max_indent_mm)
        out.append((frame_at(indent), reference.copy()))
    return out


def _pose_in_hand(obj: BuriedObject, rng: np.random.Generator) -> None:
    """A held pose: random orientation settled by the squeeze, contact near the gel centre."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = (float(v) for v in q)
    r = ((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
         (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
         (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)))
    obj.orientation = obj.shape.settle(r, obj.spec.friction)
    ey, ex = obj.shape.contact_offset_mm(obj.orientation)
    obj._along_mm = float(rng.uniform(-2.0, 2.0)) - ey
    obj._across_mm = float(rng.uniform(-2.0, 2.0)) - ex
    obj._gel_shift_mm = 0.0
    obj._gel_angle_rad = 0.0
    obj._tex_uv = (float(rng.uniform(0, 100)), float(rng.uniform(0, 100)))
    obj._tex_angle = float(rng.uniform(0, 2 * math.pi))
    obj.state = "held"


def _bisect(area: Callable[[float], float], target_px: float, max_indent_mm: float) -> float:
    """The gel indentation in (0, max] at which ``area`` (growing with it) reaches the target."""
    lo, hi = 0.0, max_indent_mm
    for _ in range(12):
        mid = (lo + hi) / 2
        if area(mid) < target_px:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2
