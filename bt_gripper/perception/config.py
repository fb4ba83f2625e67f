"""Thresholds and morphology of the tactile perception, the ``tactile:`` section of the config.

Grey levels are those of the 8-bit BGR frame (0..255); sizes are in pixels of the 320x240
frame (0.0634 mm/px on the GelSight Mini). See :mod:`bt_gripper.perception.contact` and
:mod:`bt_gripper.perception.card` for what each value does.
"""

from __future__ import annotations

from typing import Literal

from pydantic import model_validator

from bt_gripper.sections import ConfigFieldError, Field, Flag, Integer, Number, OddInteger, Section, Text

CONTACT_METHODS = ("difference", "depth")


class ContactParams(Section):
    """Contact mask (see :mod:`bt_gripper.perception.contact`); sizes in px of the 320x240 frame.

    ``method: difference`` (the default) needs no calibration; ``method: depth`` thresholds
    the depth reconstructed with the colour-to-slope ``calibration`` (a ``.npz`` made by
    ``calibrate-tactile``; ``default`` is the one shipped for the GelSight Mini).
    """

    method: Literal["difference", "depth"] = Field("difference", description="`difference` "
                                                   "(needs no calibration) or `depth` "
                                                   "(thresholds the depth integrated from a "
                                                   "calibration)")
    calibration: Text | None = Field(None, description="the colour-to-slope table of `depth`: a "
                                     "`.npz` written by calibrate-tactile, `default` (the shipped "
                                     "GelSight Mini one) or `sim` (the simulated sensor's; each "
                                     "backend refuses the other's); read when the configuration "
                                     "loads, and refused if it is missing, damaged, or made at "
                                     "another `tactile.mm_per_px`")
    threshold_grey: Number = Field(7.0, gt=0, description="smallest smoothed colour change "
                                   "counted as contact, grey levels summed over B, G, R")
    noise_factor: Number = Field(4.0, ge=0, description="noise floor of a frame: its lower "
                                 "quartile of change plus this many times its spread to the 5th "
                                 "percentile")
    relative_threshold: Number = Field(0.4, ge=0, lt=1, description="share of the local peak "
                                       "change still counted as contact")
    local_max_px: OddInteger = Field(25, ge=3, le=101, description="window of that local peak, "
                                     "px (odd)")
    smoothing_px: Number = Field(2.0, ge=0, le=20, description="Gaussian sigma of the signed "
                                 "change before its magnitude, px")
    close_px: OddInteger = Field(9, ge=1, le=61, description="closing that joins fragments of a "
                                 "rim before the region is filled, px (odd)")
    min_blob_px: Integer = Field(240, ge=0, description="smallest contact region kept, px")
    drift_compensation: Flag = Field(True, description="remove a slow illumination drift (a "
                                     "robust quadratic per channel) first")
    texture_grey: Number = Field(6.0, ge=0, description="least fine texture (mean absolute "
                                 "detail, B+G+R) of a broad imprint, looked at only when the "
                                 "reference fits the frame poorly (docs/tactile.md); 0 turns the "
                                 "cue off")
    markers: Flag = Field(True, description="fill the gel's dark marker dots before comparing "
                          "(no effect on a gel without them)")
    marker_contrast_grey: Integer = Field(20, ge=1, le=255, description="how much darker than "
                                          "its surroundings a marker is, grey levels")
    marker_size_px: OddInteger = Field(21, ge=5, le=61, description="window of that comparison, "
                                       "a little over one marker, px (odd)")
    marker_dilate_px: OddInteger = Field(5, ge=1, le=31, description="growth of each image's "
                                         "marker mask over the dots' halo, px (odd)")
    depth_threshold_mm: Number = Field(0.18, gt=0, description="for `depth`: indentation from "
                                       "which a pixel is in contact, mm")

    @model_validator(mode="after")
    def _depth_needs_a_table(self) -> ContactParams:
        if self.method == "depth" and self.calibration is None:
            raise ConfigFieldError("calibration", "method: depth needs a calibration (a .npz made by "
                                               "calibrate-tactile, or 'default')")
        return self


class CardParams(Section):
    """Card perception: Canny on the raw difference image, closing, and the digit test."""

    blur_px: OddInteger = Field(5, ge=1, le=31, description="Gaussian blur of the difference "
                                "image for card edges, px (odd)")
    canny_low: Number = Field(20.0, ge=0, description="Canny hysteresis low threshold, grey levels")
    canny_high: Number = Field(40.0, gt=0, description="Canny hysteresis high threshold, grey "
                               "levels")
    close_px: OddInteger = Field(5, ge=1, le=31, description="closing that joins the two flanks "
                                 "of a stroke, px (odd)")
    outline_min_px: OddInteger = Field(91, ge=3, description="straight edge runs at least this "
                                       "long are the card's border, px (odd)")
    min_edge_px: Integer = Field(1000, ge=1, description="edge pixels needed before digits can "
                                 "be present, px")
    extent_fraction: Number = Field(0.01, ge=0, lt=0.5, description="share of edge pixels "
                                    "ignored at each end of an extent")
    digit_score_threshold: Number = Field(0.5, gt=0, description="relief skewness from which the "
                                          "digit face counts as touching")
    digit_polarity: Literal[1, -1] = Field(1, description="`1`, or `-1` when the LEDs darken their "
                                           "own side of the image")

    @model_validator(mode="after")
    def _ordered(self) -> CardParams:
        if self.canny_low > self.canny_high:
            raise ConfigFieldError("canny_low", f"expected a value <= canny_high ({self.canny_high:g}), "
                                             f"got {self.canny_low:g}")
        return self


class TactileConfig(Section):
    """The ``tactile:`` section: sensor scale, reference averaging, contact and card."""

    mm_per_px: Number = Field(0.0634, gt=0, description="gel millimetres per image pixel at "
                              "320x240 (GelSight Mini)")
    reference_frames: Integer = Field(10, ge=1, description="no-contact frames averaged into the "
                                      "reference, count")
    contact: ContactParams = Field(default_factory=dict, description="the contact mask "
                                   "(perception/contact.py, docs/tactile.md)")
    card: CardParams = Field(default_factory=dict, description="card edges and digit "
                             "presence (perception/card.py)")

    @property
    def mm2_per_px(self) -> float:
        """Area of one pixel on the gel."""
        return self.mm_per_px * self.mm_per_px
