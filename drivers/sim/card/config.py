"""Configuration of the simulated credit card (``sim.card`` of the config), as a frozen dataclass.

Every value is a physical property of the card, the nail or the table contact, documented in
``configs/card.yaml``; every bad value raises :class:`ConfigFieldError` with its dotted key.
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers.base import FieldReader


@dataclass(frozen=True)
class CardSimConfig:
    """The card, where it starts, and the contacts that move it (see ``configs/card.yaml``)."""

    present: bool = False
    size_mm: tuple[float, float] = (85.5, 54.0)
    thickness_mm: float = 0.8
    emboss_thickness_mm: float = 1.2
    mass_g: float = 5.0
    mu_nail: float = 0.3
    """mu_1 of eq. 8: static friction of the PLA nail on the card's edge."""
    mu_table: float = 0.35
    """mu_2 of eq. 8: static friction of the card on the table."""
    nail_tip_below_tcp_mm: float = 1.5
    gel_center_above_tcp_mm: float = 22.0
    start_center_mm: tuple[float, float] = (-170.0, -520.0)
    start_range_mm: tuple[float, float] = (12.0, 4.0)
    digits_up_probability: float = 0.5
    settle_lift_mm: tuple[float, float] = (0.0, 4.0)
    finger_move_tolerance_mm: float = 0.3
    finger_move_tolerance_deg: float = 2.0
    pin_gap_mm: float = 0.5
    stand_gap_mm: float = 4.0
    push_slip: tuple[float, float] = (0.0, 0.1)
    settle_max_tilt_deg: float = 20.0
    swing_speed_deg_s: float = 360.0
    card_stiffness_n_per_mm: float = 200.0
    gel_press_mm: float = 0.15


def parse_card(r: FieldReader) -> CardSimConfig:
    """Parses ``sim.card`` (absent: no card in the cell)."""
    d = CardSimConfig()
    size = r.numbers("size_mm", 2, list(d.size_mm), gt=0)
    thickness = r.number("thickness_mm", d.thickness_mm, gt=0, le=5)
    slip = r.interval("push_slip", list(d.push_slip))
    lift = r.interval("settle_lift_mm", list(d.settle_lift_mm))
    if lift[0] < 0:
        raise r.fail("settle_lift_mm", f"expected lifts >= 0, got {list(lift)}")
    if not (slip[0] >= 0.0 and slip[1] < 1.0):
        raise r.fail("push_slip", f"expected shares in [0, 1), got {list(slip)}")
    out = CardSimConfig(
        present=r.boolean("present", d.present),
        size_mm=(size[0], size[1]),
        thickness_mm=thickness,
        emboss_thickness_mm=r.number("emboss_thickness_mm", d.emboss_thickness_mm, ge=thickness, le=5),
        mass_g=r.number("mass_g", d.mass_g, gt=0),
        mu_nail=r.number("mu_nail", d.mu_nail, ge=0, le=2),
        mu_table=r.number("mu_table", d.mu_table, ge=0, le=2),
        nail_tip_below_tcp_mm=r.number("nail_tip_below_tcp_mm", d.nail_tip_below_tcp_mm, ge=0, le=20),
        gel_center_above_tcp_mm=r.number("gel_center_above_tcp_mm", d.gel_center_above_tcp_mm, ge=0, le=60),
        start_center_mm=tuple(r.numbers("start_center_mm", 2, list(d.start_center_mm))),  # type: ignore[arg-type]
        start_range_mm=tuple(r.numbers("start_range_mm", 2, list(d.start_range_mm), ge=0)),  # type: ignore[arg-type]
        digits_up_probability=r.number("digits_up_probability", d.digits_up_probability, ge=0, le=1),
        settle_lift_mm=lift,
        finger_move_tolerance_mm=r.number("finger_move_tolerance_mm", d.finger_move_tolerance_mm, gt=0),
        finger_move_tolerance_deg=r.number("finger_move_tolerance_deg", d.finger_move_tolerance_deg, gt=0),
        pin_gap_mm=r.number("pin_gap_mm", d.pin_gap_mm, gt=0, le=5),
        stand_gap_mm=r.number("stand_gap_mm", d.stand_gap_mm, gt=0, le=20),
        push_slip=slip,
        settle_max_tilt_deg=r.number("settle_max_tilt_deg", d.settle_max_tilt_deg, ge=0, le=45),
        swing_speed_deg_s=r.number("swing_speed_deg_s", d.swing_speed_deg_s, gt=0),
        card_stiffness_n_per_mm=r.number("card_stiffness_n_per_mm", d.card_stiffness_n_per_mm, gt=0),
        gel_press_mm=r.number("gel_press_mm", d.gel_press_mm, gt=0, le=1.5),
    )
    if out.stand_gap_mm <= out.pin_gap_mm:
        raise r.fail("stand_gap_mm", f"must exceed pin_gap_mm ({out.pin_gap_mm:g} mm)")
    r.finish()
    return out
