"""Simple shapes held between the fingers (sphere, ellipsoid, box): the contact model's test
objects and the template for task objects.

The object sits between the left (gel) and right (pad) finger; the fingers touch it once
the opening is below its size along the grip axis. The squeeze splits between gel, pad and
object as series springs (``world.gel_indent_mm``). It rolls without slipping between the
fingers: relative to the gel it moves by half the fingers' difference in extension (along
the sensor's y axis, the extension direction) and turns by half their difference in angle.

Config (the values shown are the defaults): ``{type: sphere, radius_mm: 8}``,
``{type: ellipsoid, semi_axes_mm: [6, 4, 5]}`` (the third semi-axis along the grip axis),
``{type: box, size_mm: [10, 6, 12]}`` (the third size along the grip axis; optional
``edge_radius_mm``); all take ``center_mm`` (on the gel, sensor coordinates, default [0, 0]),
``angle_deg`` and ``stiffness_n_per_mm`` (the object's own stiffness, default 200).
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

from drivers.base import FieldReader
from drivers.sim import contact
from drivers.sim.scene import GelSource, SceneObject, World, register_object_type

if TYPE_CHECKING:
    from drivers.sim.gripper import GripLoad


class InHandShape(SceneObject):
    """A rigid-ish shape held between the fingers."""

    def __init__(self, shape: str, dims_mm: tuple[float, ...], *,
                 center_mm: tuple[float, float] = (0.0, 0.0), angle_deg: float = 0.0,
                 stiffness_n_per_mm: float = 200.0, edge_radius_mm: float = 0.0,
                 name: str | None = None) -> None:
        if shape not in ("sphere", "ellipsoid", "box"):
            raise ValueError(f"shape must be sphere, ellipsoid or box, got {shape!r}")
        self.shape = shape
        self.dims_mm = tuple(float(d) for d in dims_mm)
        self.center_mm = (float(center_mm[0]), float(center_mm[1]))
        self.angle_deg = float(angle_deg)
        self.stiffness_n_per_mm = float(stiffness_n_per_mm)
        self.edge_radius_mm = float(edge_radius_mm)
        self.name = name or shape

    @property
    def grip_width_mm(self) -> float:
        """The object's size along the grip axis."""
        if self.shape == "sphere":
            return 2.0 * self.dims_mm[0]
        if self.shape == "ellipsoid":
            return 2.0 * self.dims_mm[2]
        return self.dims_mm[2]

    def grip_load(self, world: World) -> GripLoad | None:
        """Always between the fingers."""
        return world.series_load(self.grip_width_mm, self.stiffness_n_per_mm)

    def pose_on_gel(self, world: World) -> tuple[tuple[float, float], float]:
        """Centre (sensor mm) and in-plane angle of the object as the gel sees it now."""
        p = world.fingers.position
        cx, cy = self.center_mm
        cy += (p["right_mm"] - p["left_mm"]) / 2.0
        return (cx, cy), self.angle_deg + (p["right_deg"] - p["left_deg"]) / 2.0

    def gel_source(self, world: World) -> GelSource | None:
        """The shape pressed by the gel's share of the squeeze; None when not squeezed."""
        indent = world.gel_indent_mm(self)
        if indent <= 0.0:
            return None
        center, angle = self.pose_on_gel(world)
        kw = {"shape": world.sensor_shape, "mm_per_px": world.mm_per_px}
        if self.shape == "sphere":
            return functools.partial(contact.sphere, self.dims_mm[0], indent, center, **kw)
        if self.shape == "ellipsoid":
            return functools.partial(contact.ellipsoid, self.dims_mm, indent, center, angle, **kw)
        return functools.partial(contact.box, self.dims_mm[:2], indent, center, angle,
                                 edge_radius_mm=self.edge_radius_mm, **kw)


def _common(r: FieldReader) -> dict[str, object]:
    return {
        "center_mm": r.numbers("center_mm", 2, [0.0, 0.0]),
        "angle_deg": r.number("angle_deg", 0.0),
        "stiffness_n_per_mm": r.number("stiffness_n_per_mm", 200.0, gt=0),
        "name": str(r.raw("name", "")) or None,
    }


@register_object_type("sphere")
def _sphere(r: FieldReader) -> SceneObject:
    return InHandShape("sphere", (r.number("radius_mm", 8.0, gt=0),), **_common(r))  # type: ignore[arg-type]


@register_object_type("ellipsoid")
def _ellipsoid(r: FieldReader) -> SceneObject:
    return InHandShape("ellipsoid", r.numbers("semi_axes_mm", 3, [6.0, 4.0, 5.0], gt=0),
                       **_common(r))  # type: ignore[arg-type]


@register_object_type("box")
def _box(r: FieldReader) -> SceneObject:
    size = r.numbers("size_mm", 3, [10.0, 6.0, 12.0], gt=0)
    edge = r.number("edge_radius_mm", 0.0, ge=0, le=min(size[:2]) / 2)
    return InHandShape("box", size, edge_radius_mm=edge, **_common(r))  # type: ignore[arg-type]
