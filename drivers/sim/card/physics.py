"""The scoop's free-body model (paper, section IV-B, eqs. 7 to 10): pure arithmetic, no state.

The card has been lifted at the nail's side and touches three things: the table (B), the nail
(R, a point contact at height ``d`` on the card's edge) and the GelSight finger (L, whose push
``F_L`` acts at the angle ``theta`` to the table). Static friction holds at the nail (mu_1,
along the card's edge) and on the table (mu_2). With the force balance (eq. 8) the finger's
push follows from the nail's (eq. 9), and the moment of all external forces about the card's
centre of mass is eq. 7, which eq. 10 writes as ``K1 * F_Rx + K2``. The card turns
counter-clockwise, up against the GelSight finger, only while that moment is positive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G_M_S2 = 9.81


@dataclass(frozen=True)
class ScoopForces:
    """The forces of the free-body diagram (N) and the moment about the centre of mass (N mm)."""

    f_rx_n: float
    f_ry_n: float
    f_l_n: float
    f_bx_n: float
    f_by_n: float
    moment_n_mm: float

    @property
    def turns(self) -> bool:
        """True when the card turns up: M_all > 0 (with the GelSight finger pushing, F_L >= 0)."""
        return self.moment_n_mm > 0.0 and self.f_l_n >= 0.0


def scoop_forces(
    f_rx_n: float,
    *,
    theta_deg: float,
    d_mm: float,
    length_mm: float,
    thickness_mm: float,
    mu_nail: float,
    mu_table: float,
    mass_g: float,
) -> ScoopForces:
    """Eqs. 8 and 9 for the forces, eq. 7 for M_all, at the nail's push ``f_rx_n``.

    ``length_mm`` is the card's extent across the fingers (the paper's ``l``), ``thickness_mm``
    its ``h``, ``d_mm`` the nail's contact height on the edge, ``theta_deg`` the angle of the
    GelSight finger's push to the table.
    """
    th = math.radians(theta_deg)
    mg = mass_g * 1e-3 * G_M_S2
    length, h, d = length_mm, thickness_mm, d_mm
    f_l = (f_rx_n * (1.0 + mu_nail * mu_table) - mu_table * mg) / (mu_table * math.sin(th) + math.cos(th))
    f_ry = mu_nail * f_rx_n
    f_by = f_l * math.sin(th) - f_ry + mg
    f_bx = mu_table * f_by
    moment = (
        0.5 * (-(h - 2.0 * d) * f_rx_n + length * f_ry)
        + 0.5 * (h * f_bx - length * f_by)
        + 0.5 * (length * math.tan(th) - h) * f_l * math.cos(th)
    )
    return ScoopForces(f_rx_n, f_ry, f_l, f_bx, f_by, moment)


def scoop_coefficients(
    *,
    theta_deg: float,
    d_mm: float,
    length_mm: float,
    thickness_mm: float,
    mu_nail: float,
    mu_table: float,
    mass_g: float,
) -> tuple[float, float]:
    """``(K1, K2)`` of eq. 10 (M_all = K1 F_Rx + K2), in mm and N mm."""
    kw = {
        "theta_deg": theta_deg,
        "d_mm": d_mm,
        "length_mm": length_mm,
        "thickness_mm": thickness_mm,
        "mu_nail": mu_nail,
        "mu_table": mu_table,
        "mass_g": mass_g,
    }
    k2 = scoop_forces(0.0, **kw).moment_n_mm
    k1 = scoop_forces(1.0, **kw).moment_n_mm - k2
    return k1, k2
