"""Configuration of the simulated credit card (``sim.card`` of the config).

Every value is a physical property of the card, the nail or the table contact; the shipped
values, with their sources, are in ``configs/card.yaml`` (the one place they are written).
"""

from __future__ import annotations

from typing import Annotated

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

    @model_validator(mode="after")
    def _consistent(self) -> CardSimConfig:
        if self.emboss_thickness_mm < self.thickness_mm:
            raise ConfigFieldError("emboss_thickness_mm", f"expected a value >= thickness_mm "
                                f"({self.thickness_mm:g}), got {self.emboss_thickness_mm:g}")
        if self.stand_gap_mm <= self.pin_gap_mm:
            raise ConfigFieldError("stand_gap_mm", f"must exceed pin_gap_mm ({self.pin_gap_mm:g} mm)")
        return self
