"""Pulse-width calibration of the finger actuators (pure).

- Actuonix L12-R (RC input): ``min_us`` fully retracted, ``max_us`` fully extended, linear in
  between over ``stroke_mm`` (1000-2000 us for 0-30 mm nominal; calibrate per unit).
- RDS3235 servo: ``centre_us`` at 0 deg, ``us_per_deg`` (about 10.4 for the 180 deg variant,
  7.4 for the 270 deg one), ``sign`` for the mounting direction, used within +-``limit_deg``.

Values outside a part's range raise ValueError here; they never become a pulse.
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers.maestro.protocol import QUARTER_US_PER_US


@dataclass(frozen=True)
class LinearCalibration:
    """L12-R: extension in mm <-> pulse width in us."""

    min_us: float = 1000.0
    max_us: float = 2000.0
    stroke_mm: float = 30.0

    def __post_init__(self) -> None:
        if not (0 < self.min_us < self.max_us and self.stroke_mm > 0):
            raise ValueError(f"bad L12-R calibration {self}")

    def to_us(self, extension_mm: float) -> float:
        """Pulse width for ``extension_mm``; ValueError outside ``[0, stroke_mm]``."""
        if not 0.0 <= extension_mm <= self.stroke_mm:
            raise ValueError(f"extension {extension_mm} mm is outside [0, {self.stroke_mm:g}]")
        return self.min_us + (self.max_us - self.min_us) * extension_mm / self.stroke_mm

    def from_us(self, pulse_us: float) -> float:
        """Extension commanded by ``pulse_us`` (clipped to the stroke)."""
        fraction = (pulse_us - self.min_us) / (self.max_us - self.min_us)
        return min(max(fraction, 0.0), 1.0) * self.stroke_mm


@dataclass(frozen=True)
class ServoCalibration:
    """RDS3235: angle in degrees <-> pulse width in us."""

    centre_us: float = 1500.0
    us_per_deg: float = 10.4
    sign: int = 1
    limit_deg: float = 45.0

    def __post_init__(self) -> None:
        if self.sign not in (1, -1) or self.us_per_deg <= 0 or self.limit_deg <= 0:
            raise ValueError(f"bad servo calibration {self}")

    def to_us(self, angle_deg: float) -> float:
        """Pulse width for ``angle_deg``; ValueError outside ``+-limit_deg``."""
        if not -self.limit_deg <= angle_deg <= self.limit_deg:
            raise ValueError(f"angle {angle_deg} deg is outside "
                             f"[{-self.limit_deg:g}, {self.limit_deg:g}]")
        return self.centre_us + self.sign * self.us_per_deg * angle_deg

    def from_us(self, pulse_us: float) -> float:
        """Angle commanded by ``pulse_us``."""
        return self.sign * (pulse_us - self.centre_us) / self.us_per_deg


def us_to_quarter_us(pulse_us: float) -> int:
    """The Maestro target unit (quarter-microseconds), rounded to the nearest unit."""
    return round(pulse_us * QUARTER_US_PER_US)
