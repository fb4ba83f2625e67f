"""Peer values: NaN or out-of-range readings from the WSG and the Maestro are typed device
errors (ImplausibleReadingError), never readings; a Maestro stream that does not parse is
refused at connect. Only fake peers on 127.0.0.1 and ptys."""

from __future__ import annotations

import dataclasses
import math

import pytest
from peers import Clock, eventually

from drivers.base import ImplausibleReadingError
from drivers.fakes.maestro_pty import FakeMaestro
from drivers.fakes.wsg_server import WSG32_LIMITS, FakeWsgServer
from drivers.maestro.config import MaestroConfig
from drivers.maestro.driver import MaestroFingers
from drivers.wsg.config import WsgConfig
from drivers.wsg.driver import WsgGripper


def wsg(server: FakeWsgServer, **overrides: object) -> WsgGripper:
    settings = {"host": "127.0.0.1", "port": server.port, "io_timeout_s": 0.3,
                "connect_timeout_s": 0.5, "motion_timeout_s": 2.0, "command_mode": "move",
                "stale_after_s": 5.0}
    settings.update(overrides)
    return WsgGripper(WsgConfig.parse(settings), now=Clock())


@pytest.mark.parametrize("field", ["stroke_mm", "max_speed_mm_s", "nominal_force_n"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -3.0])
def test_wsg_limits_that_cannot_be_right_are_refused_at_connect(field, value):
    limits = dataclasses.replace(WSG32_LIMITS, **{field: value})
    with FakeWsgServer(limits=limits) as server:
        gripper = wsg(server)
        with pytest.raises(ImplausibleReadingError, match=field):
            gripper.connect()
        gripper.close()


@pytest.mark.parametrize("update_mode", ["auto", "poll"])
@pytest.mark.parametrize("width_mm", [math.nan, 500.0, -20.0])
def test_wsg_width_readings_that_cannot_be_right_are_device_errors(update_mode, width_mm):
    with FakeWsgServer(width_mm=40.0, realtime=True) as server:
        gripper = wsg(server, update_mode=update_mode, poll_hz=50.0)
        gripper.connect()
        try:
            assert gripper.state().width_mm == pytest.approx(40.0)
            server.width_mm = width_mm

            def raises() -> bool:
                try:
                    gripper.state()
                except ImplausibleReadingError as exc:
                    assert exc.device == "gripper" and "width_mm" in str(exc)
                    return True
                return False

            assert eventually(raises)
        finally:
            gripper.close()


def maestro_driver(fake: FakeMaestro) -> MaestroFingers:
    return MaestroFingers(MaestroConfig.parse(
        {"port": fake.port, "io_timeout_s": 0.2, "poll_hz": 20.0}), now=Clock())


def test_maestro_stream_that_does_not_parse_is_refused_at_connect():
    with FakeMaestro() as fake:
        fake.reply_suffix = b"\x55"
        driver = maestro_driver(fake)
        with pytest.raises(ImplausibleReadingError, match=r"does not parse|undefined bits|pulse"):
            driver.connect()
        driver.close()


def test_maestro_undefined_error_bits_are_refused_at_connect():
    with FakeMaestro() as fake:
        fake.inject_errors(0x8000)
        driver = maestro_driver(fake)
        with pytest.raises(ImplausibleReadingError, match="undefined bits"):
            driver.connect()
        driver.close()


def test_maestro_pulse_outside_the_channel_window_is_refused_at_connect():
    with FakeMaestro(targets_us={0: 3000.0}, channel_max_us=4000.0) as fake:
        driver = maestro_driver(fake)
        with pytest.raises(ImplausibleReadingError, match="channel 0"):
            driver.connect()
        driver.close()


def test_maestro_pulse_gone_wild_while_running_is_a_device_error():
    with FakeMaestro() as fake:
        driver = maestro_driver(fake)
        driver.connect()
        try:
            fake.positions[0] = 3500.0 * 4

            def raises() -> bool:
                try:
                    driver.state()
                    driver.set_targets(left_mm=1.0)
                except ImplausibleReadingError as exc:
                    return exc.device == "fingers"
                return False

            assert eventually(raises)
        finally:
            driver.close()
