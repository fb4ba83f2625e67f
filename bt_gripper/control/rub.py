"""The rub law of the paper's singulation: actuator stroke from the stable grip width.

After the tactile MPC has settled the WSG at ``p_stable`` (mm), the linear actuators rub with a
movement range ``L = kp * p_stable + b`` (mm), clamped to the actuators' stroke, so that small
objects get short strokes and large ones long strokes. For objects narrower than
``small_object_width_mm`` (15 mm in the paper) the rotation servos also turn inward by a fixed
angle so the object cannot fall out between the fingertips.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..sections import Field, Number, Section

SERVO_RANGE_DEG = 45.0  # RDS3235 working range during finger contact (paper)


class RubConfig(Section):
    """Parameters of the rub law (``rub:`` section of the config)."""

    kp: Number = Field(0.2, description="stroke per mm of stable grip width, mm/mm (not in the "
                       "paper: chosen so that the contact stays on the gel, L/2 <= 5 mm even at a "
                       "41 mm grip)")
    b_mm: Number = Field(2.0, description="stroke offset b, mm")
    stroke_max_mm: Number = Field(30.0, gt=0, description="longest stroke, mm (L12-R travel)")
    small_object_width_mm: Number = Field(15.0, ge=0, description="grips narrower than this also "
                                          "turn the servos inward, mm (paper)")
    small_object_servo_deg: Number = Field(10.0, ge=0, le=SERVO_RANGE_DEG, description="that "
                                           "inward turn of each servo, deg")


@dataclass(frozen=True)
class RubPlan:
    """What the rub law decided.

    Attributes:
        stroke_mm: the actuators' movement range L, within ``[0, stroke limit]``.
        servo_inward_deg: how far each servo turns toward the other finger (0 = straight).
        raw_stroke_mm: ``kp * p_stable + b`` before clamping.
        clamped: True if the stroke limit (or zero) cut the raw stroke.
        small_object: True if the grip is narrower than ``small_object_width_mm``.
    """

    stroke_mm: float
    servo_inward_deg: float
    raw_stroke_mm: float
    clamped: bool
    small_object: bool


def rub_plan(p_stable_mm: float, config: RubConfig, *, stroke_limit_mm: float | None = None) -> RubPlan:
    """Apply the rub law to the settled grip width.

    Args:
        p_stable_mm: the WSG width once the grasp is stable.
        config: the law's parameters.
        stroke_limit_mm: the stroke actually available (e.g. from the device limits);
            defaults to ``config.stroke_max_mm``; the smaller of the two is used.

    Raises:
        ValueError: a width that is negative or not finite, or a stroke limit <= 0.
    """
    if not math.isfinite(p_stable_mm) or p_stable_mm < 0.0:
        raise ValueError(f"p_stable_mm: expected a finite width >= 0, got {p_stable_mm!r}")
    limit = config.stroke_max_mm
    if stroke_limit_mm is not None:
        if not math.isfinite(stroke_limit_mm) or stroke_limit_mm <= 0.0:
            raise ValueError(f"stroke_limit_mm: expected a number > 0, got {stroke_limit_mm!r}")
        limit = min(limit, stroke_limit_mm)
    raw = config.kp * p_stable_mm + config.b_mm
    stroke = min(max(raw, 0.0), limit)
    small = p_stable_mm < config.small_object_width_mm
    return RubPlan(
        stroke_mm=stroke,
        servo_inward_deg=config.small_object_servo_deg if small else 0.0,
        raw_stroke_mm=raw,
        clamped=stroke != raw,
        small_object=small,
    )
