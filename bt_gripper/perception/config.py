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

CONTACT_METHODS = ("difference", "depth")


@dataclass(frozen=True)
class ContactParams:
    """Contact mask (see :mod:`bt_gripper.perception.contact`); sizes in px of the 320x240 frame.

    ``method: difference`` (the default) needs no calibration; ``method: depth`` thresholds
    the depth reconstructed with the colour-to-slope ``calibration`` (a ``.npz`` made by
    ``calibrate-tactile``; ``default`` is the one shipped for the GelSight Mini).
    """

    method: str = "difference"
    calibration: str | None = None
    threshold_grey: float = 7.0
    noise_factor: float = 4.0
    relative_threshold: float = 0.4
    local_max_px: int = 25
    smoothing_px: float = 2.0
    close_px: int = 9
    min_blob_px: int = 240
    drift_compensation: bool = True
    texture_grey: float = 6.0
    markers: bool = True
    marker_contrast_grey: int = 20
    marker_size_px: int = 21
    marker_dilate_px: int = 5
    depth_threshold_mm: float = 0.18

    @classmethod
    def parse(cls, reader: FieldReader) -> ContactParams:
        method = reader.choice("method", CONTACT_METHODS, cls.method)
        calibration = reader.string("calibration") if reader.has("calibration") else cls.calibration
        params = cls(
            method=method,
            calibration=calibration,
            threshold_grey=reader.number("threshold_grey", cls.threshold_grey, gt=0.0),
            noise_factor=reader.number("noise_factor", cls.noise_factor, ge=0.0),
            relative_threshold=reader.number("relative_threshold", cls.relative_threshold, ge=0.0, lt=1.0),
            local_max_px=reader.odd_integer("local_max_px", cls.local_max_px, ge=3, le=101),
            smoothing_px=reader.number("smoothing_px", cls.smoothing_px, ge=0.0, le=20.0),
            close_px=reader.odd_integer("close_px", cls.close_px, ge=1, le=61),
            min_blob_px=reader.integer("min_blob_px", cls.min_blob_px, ge=0),
            drift_compensation=reader.boolean("drift_compensation", cls.drift_compensation),
            texture_grey=reader.number("texture_grey", cls.texture_grey, ge=0.0),
            markers=reader.boolean("markers", cls.markers),
            marker_contrast_grey=reader.integer("marker_contrast_grey", cls.marker_contrast_grey,
                                                ge=1, le=255),
            marker_size_px=reader.odd_integer("marker_size_px", cls.marker_size_px, ge=5, le=61),
            marker_dilate_px=reader.odd_integer("marker_dilate_px", cls.marker_dilate_px, ge=1, le=31),
            depth_threshold_mm=reader.number("depth_threshold_mm", cls.depth_threshold_mm, gt=0.0),
        )
        if method == "depth" and calibration is None:
            raise reader.fail("calibration", "method: depth needs a calibration (a .npz made by "
                                             "calibrate-tactile, or 'default')")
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
    min_edge_px: int = 1000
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
