"""The card reader's block as the gel feels it: the calibration target of ``trees/calibrate_card.yaml``.

With the jaws closed on the reader's 30 mm body near one of its ends, the gel presses the body's
side face: the imprint is that face cut off by the body's end and top, so its corner lies where
the reader's corner is in the gel's image. The reader's pose is taught, so the corner's image
position tells the gel's mounting offset (and two presses a known move apart, the true mm per
pixel). The gel's own geometry (mounting offset, scale) is the card's (:class:`Card` draws it).
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np

from drivers.sim import contact
from drivers.sim.scene import GelSource, SceneObject, World

if TYPE_CHECKING:
    from drivers.sim.card.model import Card
    from drivers.sim.gripper import GripLoad

FINGER_HALF_WIDTH_MM = 10.0
READER_STIFFNESS_N_PER_MM = 2000.0
"""The printed block is far stiffer than the gel and the pad: the squeeze goes into them."""


@functools.lru_cache(maxsize=8)
def _face_map(centre: tuple[float, float], size: tuple[float, float], press_mm: float,
              shape: tuple[int, int], mm_per_px: float) -> np.ndarray:
    out = contact.box(size, press_mm, centre, shape=shape, mm_per_px=mm_per_px)
    out.setflags(write=False)
    return out


class ReaderTarget(SceneObject):
    """The reader's body between the jaws (see the module docstring)."""

    name = "card_reader"

    def __init__(self, card: Card) -> None:
        self.card = card

    def attach(self, world: World) -> None:
        return None

    def step(self, world: World, dt_s: float) -> None:
        return None

    def _straddled(self, world: World) -> bool:
        """The jaws reach down on either side of the body and the fingers overlap it."""
        cell = world.cell
        r = cell.config.card_reader
        tcp, _ = self.card.tool(world)
        u, v, w = cell.reader_local(*tcp)
        bx, by, _ = r.body_mm
        return w < 0.0 and abs(v) < by / 2 and bx / 2 < abs(u) < bx / 2 + FINGER_HALF_WIDTH_MM

    def grip_load(self, world: World) -> GripLoad | None:
        if not self._straddled(world):
            return None
        return world.series_load(world.cell.config.card_reader.body_mm[1], READER_STIFFNESS_N_PER_MM)

    def gel_source(self, world: World) -> GelSource | None:
        if world.grip_object is not self or not self._straddled(world):
            return None
        cell = world.cell
        r = cell.config.card_reader
        bx, _, bz = r.body_mm
        yaw = np.radians(r.pose.rz_deg)
        along = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        origin = np.array([r.pose.x_mm, r.pose.y_mm, r.pose.z_mm])
        # Two opposite corners of the side face (its v does not matter in the gel's image).
        corners = [self.card.in_image(world, origin + u * along + np.array([0.0, 0.0, w]))
                   for u, w in ((-bx / 2, -bz), (bx / 2, 0.0))]
        (x0, y0), (x1, y1) = corners
        centre = (round((x0 + x1) / 2, 3), round((y0 + y1) / 2, 3))
        size = (round(abs(x1 - x0), 3), round(abs(y1 - y0), 3))
        press = round(float(world.gel_indent_mm(self)), 4)
        return functools.partial(_face_map, centre, size, press, world.sensor_shape,
                                 world.mm_per_px * self.card.scale)
