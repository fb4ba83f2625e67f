"""The object catalogue (``objects:`` of the config) and the granular medium (``media:``).

The physical description of each singulation object and of the rice, as typed sections. The
numbers themselves, with their units and sources, are in ``configs/objects.yaml`` and
``configs/default.yaml`` (the one place they are written).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator, model_validator

from bt_gripper.sections import ConfigFieldError, Field, Number, Section, SizesLongestFirst, Words

SHAPES = ("sphere", "ellipsoid")
TEXTURES = ("smooth", "layer_lines", "bumps", "knurl", "dimples", "reticulate", "pits",
            "pores", "ridges", "achenes")
THREE = Words("a list of 3 numbers > 0, longest first")
TextureKind = Literal["smooth", "layer_lines", "bumps", "knurl", "dimples", "reticulate", "pits",
                      "pores", "ridges", "achenes"]


def _relief(value: float) -> float:
    if abs(value) > 2.0:
        raise ValueError(f"expected a relief within +-2 mm, got {value:g}")
    return value


class Texture(Section):
    """Surface relief that shows in the tactile image: ``kind``, the spacing of its features
    and their height (> 0 raised, < 0 recessed)."""

    kind: TextureKind = Field("smooth", description="the relief's pattern")
    pitch_mm: Number = Field(1.0, gt=0, description="spacing of the features, mm")
    depth_mm: Annotated[Number, AfterValidator(_relief)] = Field(
        0.0, description="their height, mm: > 0 raised, < 0 recessed (within +-2)")
    feature_mm: Number = Field(0.5, gt=0, description="a feature's diameter or a ridge's width, mm")


class ObjectSpec(Section):
    """Physical properties of one catalogue object (``objects.NAME``)."""

    shape: Literal["sphere", "ellipsoid"] = Field(description="`sphere` or `ellipsoid`")
    size_mm: Annotated[SizesLongestFirst, Field(min_length=3, max_length=3), THREE] = Field(
        description="full lengths of the three principal axes, longest first, mm")
    irregularity: Number = Field(0.0, ge=0, le=0.3, description="relative amplitude of lobes on "
                                 "an irregular surface (its width then varies with every "
                                 "rotation), dimensionless")
    mass_g: Number = Field(gt=0, le=500, description="mass, g")
    stiffness_n_per_mm: Number = Field(gt=0, description="contact stiffness of the object itself "
                                       "(in series with gel and pad), N/mm")
    friction: Number = Field(gt=0, le=3, description="static friction of its surface on the gel "
                             "and the pad, dimensionless")
    texture: Texture = Field(default_factory=dict, description="surface relief the gel sees: "
                             "`kind`, `pitch_mm`, `depth_mm` (> 0 raised, < 0 recessed), "
                             "`feature_mm`")
    grain_adhesion: Number = Field(ge=0, le=1, description="how readily rice grains stay stuck "
                                   "between the gel and this surface, 0..1")
    burial_depth_mm: Number = Field(ge=0, description="depth of the object's centre below the "
                                    "rice surface, mm")

    @model_validator(mode="after")
    def _fits(self) -> ObjectSpec:
        size = self.size_mm
        if self.shape == "sphere" and len(set(size)) != 1:
            raise ConfigFieldError("size_mm", f"a sphere has three equal sizes, got {list(size)}")
        if size[0] > 60.0:
            raise ConfigFieldError("size_mm", f"expected an object that fits the WSG (longest axis "
                                           f"<= 60 mm), got {size[0]:g}")
        return self

    @property
    def semi_axes_mm(self) -> tuple[float, float, float]:
        """Half lengths of the principal axes, longest first."""
        return (self.size_mm[0] / 2, self.size_mm[1] / 2, self.size_mm[2] / 2)

    @property
    def mass_kg(self) -> float:
        return self.mass_g * 1e-3


class MediaSpec(Section):
    """The granular medium in the bin (rice) and how objects are buried in it (``media:``)."""

    surface_z_mm: Number = Field(description="rice surface height in the base frame, mm: what "
                                 "insert_into_media measures its depth from (on the real cell: "
                                 "measured once)")
    grain_size_mm: Annotated[SizesLongestFirst, Field(min_length=3, max_length=3), THREE] = Field(
        description="grain length, width and thickness, mm")
    grain_relief_mm: Number = Field(ge=0, description="how far a stuck grain stands proud of an "
                                    "object's surface into the gel, mm (at most its thickness)")
    grain_friction: Number = Field(gt=0, le=3, description="friction through a layer of grains, "
                                   "dimensionless")
    grain_packing: Number = Field(ge=0, le=1, description="share of the trapped area a full layer "
                                  "of grains covers")
    bulk_density_kg_m3: Number = Field(ge=0, description="bulk density of the rice, kg/m^3")
    drag_coefficient: Number = Field(ge=0, description="factor of the granular drag on an object "
                                     "pulled up slowly, dimensionless")
    rub_removal_rate: Number = Field(ge=0, description="how readily a rub stroke dislodges grains "
                                     "(per stroke length over object width)")
    placement_jitter_mm: Number = Field(ge=0, le=20, description="the object lies within this "
                                        "radius of the bin centre (seeded), mm")
    depth_jitter_mm: Number = Field(ge=0, le=10, description="its burial depth varies by +- this "
                                    "(seeded), mm")

    @model_validator(mode="after")
    def _grain(self) -> MediaSpec:
        if self.grain_relief_mm > self.grain_size_mm[2]:
            raise ConfigFieldError("grain_relief_mm", f"expected a relief <= the grain's thickness "
                                f"({self.grain_size_mm[2]:g}), got {self.grain_relief_mm:g}")
        return self
