"""Configuration of the finger actuators on the Maestro (``real.fingers`` in hardware.yaml)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from drivers.base import ConfigFieldError, FieldReader
from drivers.maestro.calibration import LinearCalibration, ServoCalibration
from drivers.maestro.protocol import MAX_CHANNEL


@dataclass(frozen=True)
class FingerChannels:
    """One finger: Maestro channels and calibrations of its L12-R and its servo."""

    linear_channel: int
    rotation_channel: int
    linear: LinearCalibration
    rotation: ServoCalibration


@dataclass(frozen=True)
class MaestroConfig:
    """Everything the finger driver needs; see configs/hardware.yaml for each field."""

    port: str
    left: FingerChannels
    right: FingerChannels
    baudrate: int = 115200
    io_timeout_s: float = 0.2
    poll_hz: float = 10.0
    linear_speed_mm_s: float = 12.0
    rotation_speed_deg_s: float = 260.0
    channel_min_us: float = 992.0
    channel_max_us: float = 2000.0
    maestro_speed: int = 0
    maestro_acceleration: int = 0
    initial_mm: float = 0.0
    initial_deg: float = 0.0
    tolerance_mm: float = 0.1
    tolerance_deg: float = 0.5

    FIELDS = (
        "port", "left", "right", "baudrate", "io_timeout_s", "poll_hz", "linear_speed_mm_s",
        "rotation_speed_deg_s", "channel_min_us", "channel_max_us", "maestro_speed",
        "maestro_acceleration", "initial_mm", "initial_deg", "tolerance_mm", "tolerance_deg",
        "limit_deg",
    )

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any] | None,
                     key: str = "real.fingers") -> MaestroConfig:
        """Parses the section; raises ConfigFieldError naming the dotted key on bad values."""
        s = FieldReader(mapping, key)
        s.reject_unknown(cls.FIELDS)
        d = cls(port="", left=_default_finger(0, 2), right=_default_finger(1, 3))
        limit_deg = s.number("limit_deg", 45.0, gt=0, le=135)
        channel_min_us = s.number("channel_min_us", d.channel_min_us, gt=0)
        channel_max_us = s.number("channel_max_us", d.channel_max_us, gt=channel_min_us)
        fingers = {}
        for side, default in (("left", d.left), ("right", d.right)):
            fingers[side] = _parse_finger(s.child(side, optional=True), default, limit_deg,
                                          (channel_min_us, channel_max_us))
        channels = [fingers["left"].linear_channel, fingers["left"].rotation_channel,
                    fingers["right"].linear_channel, fingers["right"].rotation_channel]
        if len(set(channels)) != 4:
            raise ConfigFieldError(s.key("left"), f"the four actuators need four different "
                                                   f"channels, got {channels}")
        config = cls(
            port=s.string("port"),
            left=fingers["left"],
            right=fingers["right"],
            baudrate=s.integer("baudrate", d.baudrate, ge=1),
            io_timeout_s=s.number("io_timeout_s", d.io_timeout_s, gt=0),
            poll_hz=s.number("poll_hz", d.poll_hz, gt=0, le=200),
            linear_speed_mm_s=s.number("linear_speed_mm_s", d.linear_speed_mm_s, gt=0),
            rotation_speed_deg_s=s.number("rotation_speed_deg_s", d.rotation_speed_deg_s, gt=0),
            channel_min_us=channel_min_us,
            channel_max_us=channel_max_us,
            maestro_speed=s.integer("maestro_speed", d.maestro_speed, ge=0, le=0x3FFF),
            maestro_acceleration=s.integer("maestro_acceleration", d.maestro_acceleration, ge=0,
                                           le=255),
            initial_mm=s.number("initial_mm", d.initial_mm, ge=0),
            initial_deg=s.number("initial_deg", d.initial_deg, ge=-limit_deg, le=limit_deg),
            tolerance_mm=s.number("tolerance_mm", d.tolerance_mm, gt=0),
            tolerance_deg=s.number("tolerance_deg", d.tolerance_deg, gt=0),
        )
        for side in ("left", "right"):
            stroke = getattr(config, side).linear.stroke_mm
            if config.initial_mm > stroke:
                raise ConfigFieldError(s.key("initial_mm"), f"{config.initial_mm} exceeds the "
                                                             f"{side} stroke of {stroke:g} mm")
        return config


def _default_finger(linear_channel: int, rotation_channel: int) -> FingerChannels:
    return FingerChannels(linear_channel, rotation_channel, LinearCalibration(),
                          ServoCalibration())


def _parse_finger(s: FieldReader, default: FingerChannels, limit_deg: float,
                  window_us: tuple[float, float]) -> FingerChannels:
    s.reject_unknown(("linear_channel", "rotation_channel", "linear", "rotation"))
    lin_s, rot_s = s.child("linear", optional=True), s.child("rotation", optional=True)
    lin_s.reject_unknown(("min_us", "max_us", "stroke_mm"))
    rot_s.reject_unknown(("centre_us", "us_per_deg", "sign"))
    min_us = lin_s.number("min_us", default.linear.min_us, gt=0)
    linear = LinearCalibration(
        min_us=min_us,
        max_us=lin_s.number("max_us", default.linear.max_us, gt=min_us),
        stroke_mm=lin_s.number("stroke_mm", default.linear.stroke_mm, gt=0),
    )
    sign = rot_s.integer("sign", default.rotation.sign)
    if sign not in (1, -1):
        raise ConfigFieldError(rot_s.key("sign"), f"expected 1 or -1, got {sign}")
    rotation = ServoCalibration(
        centre_us=rot_s.number("centre_us", default.rotation.centre_us, gt=0),
        us_per_deg=rot_s.number("us_per_deg", default.rotation.us_per_deg, gt=0),
        sign=sign,
        limit_deg=limit_deg,
    )
    lo, hi = window_us
    # The Maestro silently limits targets to the channel window: a calibration that needs
    # pulses outside it would move the part less than commanded, so refuse it here.
    for name, pulse in (("linear.min_us", linear.min_us), ("linear.max_us", linear.max_us),
                        ("rotation (-limit_deg)", rotation.to_us(-limit_deg)),
                        ("rotation (+limit_deg)", rotation.to_us(limit_deg))):
        if not lo <= pulse <= hi:
            raise ConfigFieldError(s.key(name.split(" ")[0]),
                                    f"needs a {pulse:g} us pulse, outside the Maestro channel "
                                    f"window [{lo:g}, {hi:g}] us (channel_min_us/max_us)")
    return FingerChannels(
        linear_channel=s.integer("linear_channel", default.linear_channel, ge=0,
                                 le=MAX_CHANNEL),
        rotation_channel=s.integer("rotation_channel", default.rotation_channel, ge=0,
                                   le=MAX_CHANNEL),
        linear=linear,
        rotation=rotation,
    )
