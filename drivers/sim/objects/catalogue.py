"""The object catalogue (``objects:`` of the config) and the granular medium (``media:``).

Parses the physical description of each singulation object and of the rice into frozen
dataclasses. Every bad value raises :class:`drivers.base.ConfigFieldError` with its dotted
key from the config root (``objects.almond.mass_g``, ``media.grain_size_mm``). The numbers
themselves, with their units and sources, are documented in ``configs/objects.yaml`` and
``configs/default.yaml``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from drivers.base import ConfigFieldError, FieldReader

SHAPES = ("sphere", "ellipsoid")
TEXTURES = ("smooth", "layer_lines", "bumps", "knurl", "dimples", "reticulate", "pits",
            "pores", "ridges", "achenes")


@dataclass(frozen=True)
class Texture:
    """Surface relief that shows in the tactile image: ``kind`` (see :data:`TEXTURES`), the
    spacing of its features and their height (> 0 raised, < 0 recessed)."""

    kind: str = "smooth"
    pitch_mm: float = 1.0
    depth_mm: float = 0.0
    feature_mm: float = 0.5


@dataclass(frozen=True)
class ObjectSpec:
    """Physical properties of one catalogue object."""

    name: str
    shape: str
    size_mm: tuple[float, float, float]
    """Full lengths of the principal axes, longest first."""
    irregularity: float
    mass_g: float
    stiffness_n_per_mm: float
    friction: float
    texture: Texture
    grain_adhesion: float
    burial_depth_mm: float

    @property
    def semi_axes_mm(self) -> tuple[float, float, float]:
        """Half lengths of the principal axes, longest first."""
        return (self.size_mm[0] / 2, self.size_mm[1] / 2, self.size_mm[2] / 2)

    @property
    def mass_kg(self) -> float:
        return self.mass_g * 1e-3


@dataclass(frozen=True)
class MediaSpec:
    """The granular medium in the bin (rice) and how objects are buried in it."""

    surface_z_mm: float
    grain_size_mm: tuple[float, float, float] = (6.5, 2.5, 2.0)
    grain_relief_mm: float = 0.5
    grain_friction: float = 0.35
    grain_packing: float = 0.5
    bulk_density_kg_m3: float = 800.0
    drag_coefficient: float = 3.0
    rub_removal_rate: float = 2.0
    placement_jitter_mm: float = 3.0
    depth_jitter_mm: float = 1.0


def parse_texture(r: FieldReader) -> Texture:
    d = Texture()
    out = Texture(kind=r.choice("kind", TEXTURES, d.kind),
                  pitch_mm=r.number("pitch_mm", d.pitch_mm, gt=0),
                  depth_mm=r.number("depth_mm", d.depth_mm),
                  feature_mm=r.number("feature_mm", d.feature_mm, gt=0))
    if abs(out.depth_mm) > 2.0:
        raise ConfigFieldError(r.key("depth_mm"), f"expected a relief within +-2 mm, got "
                                                   f"{out.depth_mm:g}")
    r.finish()
    return out


def parse_object(r: FieldReader, name: str) -> ObjectSpec:
    """One catalogue entry (reader at ``objects.NAME``)."""
    shape = r.choice("shape", SHAPES)
    size = r.numbers("size_mm", 3, gt=0)
    if shape == "sphere" and len(set(size)) != 1:
        raise ConfigFieldError(r.key("size_mm"), f"a sphere has three equal sizes, got "
                                                  f"{list(size)}")
    if list(size) != sorted(size, reverse=True):
        raise ConfigFieldError(r.key("size_mm"), f"expected the sizes longest first, got "
                                                  f"{list(size)}")
    if size[0] > 60.0:
        raise ConfigFieldError(r.key("size_mm"), f"expected an object that fits the WSG "
                                                  f"(longest axis <= 60 mm), got {size[0]:g}")
    spec = ObjectSpec(
        name=name, shape=shape, size_mm=size,  # type: ignore[arg-type]
        irregularity=r.number("irregularity", 0.0, ge=0, le=0.3),
        mass_g=r.number("mass_g", gt=0, le=500),
        stiffness_n_per_mm=r.number("stiffness_n_per_mm", gt=0),
        friction=r.number("friction", gt=0, le=3),
        texture=parse_texture(r.child("texture", optional=True)),
        grain_adhesion=r.number("grain_adhesion", ge=0, le=1),
        burial_depth_mm=r.number("burial_depth_mm", ge=0),
    )
    r.finish()
    return spec


def parse_media(config: Mapping[str, Any]) -> MediaSpec:
    """The ``media:`` section of the whole config (``surface_z_mm`` is required)."""
    r = FieldReader(config, "").child("media")
    d = MediaSpec(0.0)
    grain = r.numbers("grain_size_mm", 3, list(d.grain_size_mm), gt=0)
    out = MediaSpec(
        surface_z_mm=r.number("surface_z_mm"),
        grain_size_mm=grain,  # type: ignore[arg-type]
        grain_relief_mm=r.number("grain_relief_mm", d.grain_relief_mm, ge=0, le=grain[2]),
        grain_friction=r.number("grain_friction", d.grain_friction, gt=0, le=3),
        grain_packing=r.number("grain_packing", d.grain_packing, ge=0, le=1),
        bulk_density_kg_m3=r.number("bulk_density_kg_m3", d.bulk_density_kg_m3, ge=0),
        drag_coefficient=r.number("drag_coefficient", d.drag_coefficient, ge=0),
        rub_removal_rate=r.number("rub_removal_rate", d.rub_removal_rate, ge=0),
        placement_jitter_mm=r.number("placement_jitter_mm", d.placement_jitter_mm, ge=0,
                                     le=20),
        depth_jitter_mm=r.number("depth_jitter_mm", d.depth_jitter_mm, ge=0, le=10),
    )
    if list(grain) != sorted(grain, reverse=True):
        raise ConfigFieldError(r.key("grain_size_mm"), f"expected the sizes longest first, "
                                                        f"got {list(grain)}")
    r.finish()
    return out


def catalogue_names(config: Mapping[str, Any]) -> list[str]:
    """Names in the config's ``objects:`` catalogue (empty if it has none)."""
    objects = config.get("objects") if isinstance(config, Mapping) else None
    return sorted(str(k) for k in objects) if isinstance(objects, Mapping) else []


def object_spec(config: Mapping[str, Any], name: str) -> ObjectSpec:
    """The catalogue entry ``name`` of the whole config, parsed."""
    root = FieldReader(config, "")
    objects = root.child("objects")
    if name not in objects.mapping:
        raise ConfigFieldError("objects", f"no object {name!r} in the catalogue (objects: "
                                           f"{', '.join(catalogue_names(config)) or 'none'})")
    return parse_object(objects.child(name), name)
