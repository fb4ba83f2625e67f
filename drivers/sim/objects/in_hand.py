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
from typing import TYPE_CHECKING, Annotated

from pydantic import model_validator

from bt_gripper.sections import ConfigFieldError, Field, Number, Pair
from drivers.sim import contact
from drivers.sim.scene import GelSource, SceneObject, World
from drivers.sim.scene_types import SceneItem, register_object_type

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


Positive = Annotated[Number, Field(gt=0)]


class _Held(SceneItem):
    """The keys every held shape has."""

    center_mm: Pair = Field((0.0, 0.0), description="centre on the gel (sensor frame), mm")
    angle_deg: Number = Field(0.0, description="in-plane angle on the gel, deg")
    stiffness_n_per_mm: Number = Field(200.0, gt=0, description="the object's own stiffness, N/mm")
    name: str = Field("", description="its name in events (default: the shape)")

    def common(self) -> dict[str, object]:
        return {"center_mm": self.center_mm, "angle_deg": self.angle_deg,
                "stiffness_n_per_mm": self.stiffness_n_per_mm, "name": self.name or None}


class HeldSphere(_Held):
    """``{type: sphere, radius_mm: R}``."""

    radius_mm: Number = Field(8.0, gt=0, description="radius, mm")


class HeldEllipsoid(_Held):
    """``{type: ellipsoid, semi_axes_mm: [a, b, c]}``."""

    semi_axes_mm: tuple[Positive, Positive, Positive] = Field((6.0, 4.0, 5.0),
                                                              description="semi-axes, mm")


class HeldBox(_Held):
    """``{type: box, size_mm: [x, y, z], edge_radius_mm: r}``."""

    size_mm: tuple[Positive, Positive, Positive] = Field((10.0, 6.0, 12.0), description="edges, mm")
    edge_radius_mm: Number = Field(0.0, ge=0, description="rounding of the edges, mm (at most "
                                   "half the smaller face edge)")

    @model_validator(mode="after")
    def _edge(self) -> HeldBox:
        limit = min(self.size_mm[:2]) / 2
        if self.edge_radius_mm > limit:
            raise ConfigFieldError("edge_radius_mm", f"expected a number in [0, {limit:g}], got "
                                                  f"{self.edge_radius_mm:g}")
        return self


@register_object_type("sphere", HeldSphere)
def _sphere(item: HeldSphere) -> SceneObject:
    return InHandShape("sphere", (item.radius_mm,), **item.common())  # type: ignore[arg-type]


@register_object_type("ellipsoid", HeldEllipsoid)
def _ellipsoid(item: HeldEllipsoid) -> SceneObject:
    return InHandShape("ellipsoid", item.semi_axes_mm, **item.common())  # type: ignore[arg-type]


@register_object_type("box", HeldBox)
def _box(item: HeldBox) -> SceneObject:
    return InHandShape("box", item.size_mm, edge_radius_mm=item.edge_radius_mm,
                       **item.common())  # type: ignore[arg-type]
