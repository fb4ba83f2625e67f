"""Thresholds and morphology of the tactile perception, parsed from the ``tactile:`` section.

Grey levels are those of the 8-bit BGR frame (0..255); sizes are in pixels of the 320x240
frame (0.0634 mm/px on the GelSight Mini). See :mod:`bt_gripper.perception.contact` and
:mod:`bt_gripper.perception.card` for what each value does.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from bt_gripper.fields import FieldReader


@dataclass(frozen=True)
class ContactParams:
    """Contact mask: where the gel surface is steep, relative to the local peak, then filled."""

    threshold_grey: float = 12.0
    relative_threshold: float = 0.45
    local_max_px: int = 25
    smoothing_px: int = 1
    open_px: int = 1
    boundary_erode_px: int = 0
    min_blob_px: int = 40
    drift_compensation: bool = True
    markers: bool = True
    marker_max_grey: int = 70
    marker_dilate_px: int = 3

    @classmethod
    def parse(cls, reader: FieldReader) -> ContactParams:
        params = cls(
            threshold_grey=reader.number("threshold_grey", cls.threshold_grey, gt=0.0),
            relative_threshold=reader.number("relative_threshold", cls.relative_threshold, ge=0.0, lt=1.0),
            local_max_px=reader.odd_integer("local_max_px", cls.local_max_px, ge=3, le=101),
            smoothing_px=reader.odd_integer("smoothing_px", cls.smoothing_px, ge=1, le=31),
            open_px=reader.odd_integer("open_px", cls.open_px, ge=1, le=31),
            boundary_erode_px=reader.integer("boundary_erode_px", cls.boundary_erode_px, ge=0, le=10),
            min_blob_px=reader.integer("min_blob_px", cls.min_blob_px, ge=0),
            drift_compensation=reader.boolean("drift_compensation", cls.drift_compensation),
            markers=reader.boolean("markers", cls.markers),
            marker_max_grey=reader.integer("marker_max_grey", cls.marker_max_grey, ge=0, le=255),
            marker_dilate_px=reader.odd_integer("marker_dilate_px", cls.marker_dilate_px, ge=1, le=31),
        )
        reader.finish()
        return params


@dataclass(frozen=True)
class CardParams:
    """Card perception: Canny on the raw difference image, closing, and the digit test."""

    blur_px: int = 5
    canny_low: float = 20.0
    canny_high: float = 40.0
    close_px: int = 5
    outline_min_px: int = 91
    min_edge_px: int = 1500
    extent_fraction: float = 0.01
    digit_score_threshold: float = 0.5
    digit_polarity: int = 1

    @classmethod
    def parse(cls, reader: FieldReader) -> CardParams:
        params = cls(
            blur_px=reader.odd_integer("blur_px", cls.blur_px, ge=1, le=31),
            canny_low=reader.number("canny_low", cls.canny_low, ge=0.0),
            canny_high=reader.number("canny_high", cls.canny_high, gt=0.0),
            close_px=reader.odd_integer("close_px", cls.close_px, ge=1, le=31),
            outline_min_px=reader.odd_integer("outline_min_px", cls.outline_min_px, ge=3),
            min_edge_px=reader.integer("min_edge_px", cls.min_edge_px, ge=1),
            extent_fraction=reader.number("extent_fraction", cls.extent_fraction, ge=0.0, lt=0.5),
            digit_score_threshold=reader.number("digit_score_threshold", cls.digit_score_threshold, gt=0.0),
            digit_polarity=reader.integer("digit_polarity", cls.digit_polarity, ge=-1, le=1),
        )
        if params.canny_low > params.canny_high:
            raise reader.fail(
                "canny_low",
                f"expected a value <= canny_high ({params.canny_high:g}), got {params.canny_low:g}",
            )
        if params.digit_polarity == 0:
            raise reader.fail("digit_polarity", "expected 1 or -1, got 0")
        reader.finish()
        return params


@dataclass(frozen=True)
class TactileConfig:
    """The ``tactile:`` section: sensor scale, reference averaging, contact and card."""

    mm_per_px: float = 0.0634
    reference_frames: int = 10
    contact: ContactParams = field(default_factory=ContactParams)
    card: CardParams = field(default_factory=CardParams)

    @property
    def mm2_per_px(self) -> float:
        """Area of one pixel on the gel."""
        return self.mm_per_px * self.mm_per_px

    @classmethod
    def from_mapping(cls, section: Mapping[str, Any] | None, prefix: str = "tactile") -> TactileConfig:
        """Parse the ``tactile:`` mapping; errors carry ``prefix.<field>`` as the key."""
        reader = FieldReader(section, prefix)
        config = cls(
            mm_per_px=reader.number("mm_per_px", cls.mm_per_px, gt=0.0),
            reference_frames=reader.integer("reference_frames", cls.reference_frames, ge=1),
            contact=ContactParams.parse(reader.child("contact", optional=True)),
            card=CardParams.parse(reader.child("card", optional=True)),
        )
        reader.finish()
        return config

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> TactileConfig:
        """Parse ``config["tactile"]`` from the whole configuration."""
        return cls.from_mapping(config.get("tactile"), "tactile")
