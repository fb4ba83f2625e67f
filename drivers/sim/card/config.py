"""Configuration of the simulated credit card (``sim.card`` of the config).

Every value is a physical property of the card, the nail or the table contact; the shipped
values, with their sources, are in ``configs/card.yaml`` (the one place they are written).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator, model_validator

from bt_gripper.sections import ConfigFieldError, Field, Flag, Interval, Number, Pair, Section


def _share(value: tuple[float, float]) -> tuple[float, float]:
    if not (value[0] >= 0.0 and value[1] < 1.0):
        raise ValueError(f"expected shares in [0, 1), got {list(value)}")
    return value


def _lift(value: tuple[float, float]) -> tuple[float, float]:
    if value[0] < 0:
        raise ValueError(f"expected lifts >= 0, got {list(value)}")
    return value


def _factor(value: tuple[float, float]) -> tuple[float, float]:
    if not (value[0] >= 0.0 and value[1] <= 10.0):
        raise ValueError(f"expected factors in [0, 10], got {list(value)}")
    return value


Positive = Annotated[Number, Field(ge=0)]
Factor = Annotated[Interval, AfterValidator(_factor)]
Edge = Literal["left", "right", "top", "bottom"]


class CardVarianceConfig(Section):
    """What differs from trial to trial in a real cell (``sim.card.spread``; drawn per trial
    from the trial's seed when ``sim.card.variance`` is on; sources in ``configs/card.yaml``)."""

    tcp_error_mm: Positive = Field(le=10, description="TCP calibration error along the tool's x "
                                   "and y (uniform +- this, per trial): it cancels for poses taught "
                                   "in the same wrist orientation and shows when the wrist turns, mm")
    repeatability_mm: Positive = Field(le=1, description="arm pose repeatability: each time the "
                                       "arm comes to rest it stands up to +- this off (per axis), mm")
    gel_offset_mm: tuple[Positive, Positive] = Field(description="GelSight mounting offset, unknown "
                                                     "to the skills: +- these along the tool's x "
                                                     "(image x) and z (image y), mm")
    mm_per_px_error: Number = Field(ge=0, lt=0.5, description="true mm per pixel differs from the "
                                    "nominal by up to +- this share")
    start_range_mm: tuple[Positive, Positive] = Field(description="start offset within +- these "
                                                      "along x and y (replaces start_range_mm), mm")
    yaw_deg: Number = Field(ge=0, le=20, description="start yaw within +- this (the closing jaws "
                            "square the card), deg")
    thickness_mm: Interval = Field(description="range of the card body's thickness h, mm")
    emboss_relief_mm: Interval = Field(description="range of the digits' relief over the body, mm")
    mu_nail_factor: Factor = Field(description="the nail's static friction on the card's edge is "
                                   "sim.card.mu_nail times a factor in this range (mu_1)")
    mu_table_factor: Factor = Field(description="the card's static friction on the table is "
                                    "sim.card.mu_table times a factor in this range (mu_2)")
    nail_height_error_mm: Positive = Field(le=1, description="the taught table height is off by up "
                                           "to +- this: the nail's contact height d moves with it, mm")
    push_slip: Annotated[Interval, AfterValidator(_share)] = Field(
        description="range of the share of a push by which the fingers drag the card (replaces "
        "push_slip)")
    release_slip_mm: Positive = Field(le=5, description="each release lets the card shift along "
                                      "the fingers by up to +- this, mm")


class CardSimConfig(Section):
    """The card, where it starts, and the contacts that move it (see ``configs/card.yaml``)."""

    present: Flag = Field(description="put the card on the table (false: a cell without one)")
    size_mm: tuple[Annotated[Number, Field(gt=0)], Annotated[Number, Field(gt=0)]] = Field(
        description="the card's long and short edge, mm")
    thickness_mm: Number = Field(gt=0, le=5, description="the card's body (the paper's h), mm")
    emboss_thickness_mm: Number = Field(le=5, description="thickness over the raised digits, "
                                        "which the fingers close on, mm (at least thickness_mm)")
    mass_g: Number = Field(gt=0, description="the card's mass, g")
    mu_nail: Number = Field(ge=0, le=2, description="static friction of the nail on the card's "
                            "edge (the paper's mu_1, eq. 8)")
    mu_table: Number = Field(ge=0, le=2, description="static friction of the card on the table "
                             "(the paper's mu_2, eq. 8)")
    nail_tip_below_tcp_mm: Number = Field(ge=0, le=20, description="how far the nail's tip reaches "
                                          "below the TCP: the contact height d is the TCP height "
                                          "less this, mm")
    gel_center_above_tcp_mm: Number = Field(ge=0, le=60, description="the gel's centre above the "
                                            "fingertip centre, mm")
    start_center_mm: Pair = Field(description="nominal card centre on the table (x, y), base "
                                  "frame, mm")
    start_range_mm: tuple[Annotated[Number, Field(ge=0)], Annotated[Number, Field(ge=0)]] = Field(
        description="the seeded start offset lies within +- these along x and y, mm")
    digits_up_probability: Number = Field(ge=0, le=1, description="chance that the digit face "
                                          "lies up")
    settle_lift_mm: Annotated[Interval, AfterValidator(_lift)] = Field(
        description="range of the height at which the turned-up card's lower edge comes to rest "
        "(seeded, uniform), mm")
    finger_move_tolerance_mm: Number = Field(gt=0, description="GelSight finger actuator travel "
                                             "during the scoop beyond which the card slides away, "
                                             "mm")
    finger_move_tolerance_deg: Number = Field(gt=0, description="the same for the servo, deg")
    pin_gap_mm: Number = Field(gt=0, le=5, description="opening beyond the card's thickness at "
                               "which the fingers still pin it (it pivots), mm")
    stand_gap_mm: Number = Field(gt=0, le=20, description="opening beyond the thickness at which "
                                 "a standing card still leans on the fingers, mm")
    push_slip: Annotated[Interval, AfterValidator(_share)] = Field(
        description="range of the share of a push's travel by which the fingers drag the card "
        "along (seeded per push, uniform)")
    settle_max_tilt_deg: Number = Field(ge=0, le=45, description="a swinging card landing tilted "
                                        "by at most this squares onto its edge; more, it tips "
                                        "over, deg")
    swing_speed_deg_s: Number = Field(gt=0, description="how fast a pinned card swings to hang "
                                      "under gravity, deg/s")
    card_stiffness_n_per_mm: Number = Field(gt=0, description="the card's stiffness across its "
                                            "thickness, N/mm")
    gel_press_mm: Number = Field(gt=0, le=1.5, description="how deep a held card's face presses "
                                 "into the gel, mm")
    slot_face: Literal["+y", "-y"] = Field(description="the reader's slot takes the card with its "
                                           "digit face toward this side of the reader's y axis; "
                                           "the other face jams")
    slot_edge: Edge = Field(description="the card's printed edge that must lead into the slot "
                            "(left: the edge before the first digit); another edge jams")
    variance: Flag = Field(description="draw the real cell's variance per trial (sim.card.spread); "
                           "off: the nominal world")
    spread: CardVarianceConfig = Field(description="the ranges the variance draws from")

    @model_validator(mode="after")
    def _consistent(self) -> CardSimConfig:
        if self.emboss_thickness_mm < self.thickness_mm:
            raise ConfigFieldError("emboss_thickness_mm", f"expected a value >= thickness_mm "
                                f"({self.thickness_mm:g}), got {self.emboss_thickness_mm:g}")
        if self.stand_gap_mm <= self.pin_gap_mm:
            raise ConfigFieldError("stand_gap_mm", f"must exceed pin_gap_mm ({self.pin_gap_mm:g} mm)")
        return self
