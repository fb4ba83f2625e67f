"""Configuration of the finger actuators on the Maestro (``real.fingers`` in hardware.yaml)."""

from __future__ import annotations

from typing import Literal

from pydantic import model_validator

from bt_gripper.sections import ConfigFieldError, Field, Integer, Number, Section, Text, refuse
from drivers.maestro.calibration import LinearCalibration, ServoCalibration
from drivers.maestro.protocol import MAX_CHANNEL


class LinearPulses(Section):
    """An L12-R's pulses: retracted, extended, and the stroke between them."""

    min_us: Number = Field(1000.0, gt=0, description="pulse of the retracted actuator, us")
    max_us: Number = Field(2000.0, gt=0, description="pulse of the extended actuator, us (more "
                           "than min_us)")
    stroke_mm: Number = Field(30.0, gt=0, description="actuator stroke between those pulses, mm")

    @model_validator(mode="after")
    def _ordered(self) -> LinearPulses:
        if self.max_us <= self.min_us:
            raise ConfigFieldError("max_us", f"expected a number > {self.min_us:g}, got {self.max_us:g}")
        return self


class ServoPulses(Section):
    """An RDS3235's pulses: its 0 deg pulse, slope and mounting direction."""

    centre_us: Number = Field(1500.0, gt=0, description="servo pulse at 0 deg, us")
    us_per_deg: Number = Field(10.4, gt=0, description="pulse change per degree")
    sign: Literal[1, -1] = Field(1, description="direction (`-1` for a mirrored mounting)")


class FingerChannels(Section):
    """One finger: Maestro channels and calibrations of its L12-R and its servo."""

    linear_channel: Integer = Field(0, ge=0, le=MAX_CHANNEL, description="Maestro channel of the "
                                    "finger's L12-R (left 0, right 1)")
    rotation_channel: Integer = Field(2, ge=0, le=MAX_CHANNEL, description="Maestro channel of the "
                                      "finger's RDS3235 (left 2, right 3)")
    linear: LinearPulses = Field(default_factory=dict, description="the actuator's pulses "
                                 "(calibrate per unit)")
    rotation: ServoPulses = Field(default_factory=dict, description="the servo's pulses")

    @property
    def linear_calibration(self) -> LinearCalibration:
        p = self.linear
        return LinearCalibration(p.min_us, p.max_us, p.stroke_mm)


class RightFingerChannels(FingerChannels):
    """The right finger: as the left, on channels 1 and 3 by default."""

    linear_channel: Integer = Field(1, ge=0, le=MAX_CHANNEL, description="Maestro channel of the "
                                    "finger's L12-R")
    rotation_channel: Integer = Field(3, ge=0, le=MAX_CHANNEL, description="Maestro channel of the "
                                      "finger's RDS3235")


class MaestroConfig(Section):
    """Everything the finger driver needs (``real.fingers``; hardware.yaml has the cell's)."""

    port: Text = Field(description="the Maestro's Command Port (a device path, "
                       "/dev/serial/by-id/..., or a pyserial URL)")
    left: FingerChannels = Field(default_factory=dict, description="the left finger's "
                                 "channels and pulses")
    right: RightFingerChannels = Field(default_factory=dict,
                                       description="the right finger's channels and pulses")
    baudrate: Integer = Field(115200, ge=1, description="serial rate (ignored in USB Dual Port "
                              "mode)")
    io_timeout_s: Number = Field(0.2, gt=0, description="deadline of every write and every reply")
    poll_hz: Number = Field(10.0, gt=0, le=200, description="error-register and pulse polling rate")
    limit_deg: Number = Field(45.0, gt=0, le=135, description="servo working range, +- this angle")
    linear_speed_mm_s: Number = Field(12.0, gt=0, description="L12-R speed for the position "
                                      "estimate (100:1 gearing)")
    rotation_speed_deg_s: Number = Field(260.0, gt=0, description="RDS3235 loaded speed for the "
                                         "angle estimate")
    channel_min_us: Number = Field(992.0, gt=0, description="the Maestro's channel Min (it limits "
                                   "targets to it)")
    channel_max_us: Number = Field(2000.0, gt=0, description="the Maestro's channel Max (widen "
                                   "both in Control Center)")
    maestro_speed: Integer = Field(0, ge=0, le=0x3FFF, description="the Maestro's speed limit, "
                                   "(0.25 us)/(10 ms); 0 = none")
    maestro_acceleration: Integer = Field(0, ge=0, le=255, description="the Maestro's "
                                          "acceleration limit, 0-255; 0 = none")
    initial_mm: Number = Field(0.0, ge=0, description="extension commanded at connect")
    initial_deg: Number = Field(0.0, description="angle commanded at connect (within +-limit_deg)")
    tolerance_mm: Number = Field(0.1, gt=0, description="is_moving() is false within this of the "
                                 "target")
    tolerance_deg: Number = Field(0.5, gt=0, description="likewise for the angles")

    def servo(self, side: str) -> ServoCalibration:
        """The servo calibration of finger ``side`` (``left`` or ``right``)."""
        p = getattr(self, side).rotation
        return ServoCalibration(p.centre_us, p.us_per_deg, p.sign, self.limit_deg)

    @model_validator(mode="after")
    def _consistent(self) -> MaestroConfig:
        found: list[tuple[str, str]] = []
        if self.channel_max_us <= self.channel_min_us:
            found.append(("channel_max_us", f"expected a number > {self.channel_min_us:g}, got "
                                            f"{self.channel_max_us:g}"))
        if not -self.limit_deg <= self.initial_deg <= self.limit_deg:
            found.append(("initial_deg", f"expected a number in [{-self.limit_deg:g}, "
                                         f"{self.limit_deg:g}], got {self.initial_deg:g}"))
        channels = [self.left.linear_channel, self.left.rotation_channel,
                    self.right.linear_channel, self.right.rotation_channel]
        if len(set(channels)) != 4:
            found.append(("left", f"the four actuators need four different channels, got {channels}"))
        lo, hi = self.channel_min_us, self.channel_max_us
        for side in ("left", "right"):
            finger: FingerChannels = getattr(self, side)
            if self.initial_mm > finger.linear.stroke_mm:
                found.append(("initial_mm", f"{self.initial_mm} exceeds the {side} stroke of "
                                            f"{finger.linear.stroke_mm:g} mm"))
            servo = self.servo(side)
            # The Maestro silently limits targets to the channel window: a calibration that needs
            # pulses outside it would move the part less than commanded, so refuse it here.
            pulses = (("linear.min_us", finger.linear.min_us), ("linear.max_us", finger.linear.max_us),
                      ("rotation", servo.to_us(-self.limit_deg)), ("rotation", servo.to_us(self.limit_deg)))
            for name, pulse in pulses:
                if not lo <= pulse <= hi:
                    found.append((f"{side}.{name}", f"needs a {pulse:g} us pulse, outside the "
                                                    f"Maestro channel window [{lo:g}, {hi:g}] us "
                                                    f"(channel_min_us/max_us)"))
                    break
        refuse(found)
        return self
