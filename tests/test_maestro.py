"""Maestro codec, calibration and the finger driver against the fake Maestro on a pty."""

from __future__ import annotations

import time

import pytest
from peers import Clock, eventually

from drivers.base import DeviceDisconnectedError, DeviceError, DeviceTimeoutError, SafetyLimitError
from drivers.fakes.maestro_pty import FakeMaestro
from drivers.maestro import protocol as mp
from drivers.maestro.calibration import LinearCalibration, ServoCalibration, us_to_quarter_us
from drivers.maestro.config import MaestroConfig
from drivers.maestro.driver import MaestroFingers

IO_TIMEOUT_S = 0.2
SLACK_S = 0.5


@pytest.fixture
def maestro():
    with FakeMaestro() as fake:
        yield fake


@pytest.fixture
def clock():
    return Clock()


@pytest.fixture
def fingers(maestro, clock):
    driver = MaestroFingers(MaestroConfig.parse(
        {"port": maestro.port, "io_timeout_s": IO_TIMEOUT_S, "poll_hz": 20.0,
         "right": {"rotation": {"sign": -1}}}), now=clock)
    driver.connect()
    yield driver
    driver.close()


# ----------------------------------------------------------------------------- codec


def test_compact_protocol_bytes_match_the_guide():
    assert mp.set_target(0, 6000) == bytes([0x84, 0x00, 0x70, 0x2E])  # 1500 us
    assert mp.set_speed(5, 140) == bytes.fromhex("87 05 0C 01")
    assert mp.set_acceleration(2, 255) == bytes([0x89, 0x02, 0x7F, 0x01])
    assert mp.get_position(3) == bytes([0x90, 0x03])
    assert mp.get_errors() == b"\xa1" and mp.go_home() == b"\xa2"
    assert mp.get_moving_state() == b"\x93"
    assert mp.decode_u16(bytes([0x70, 0x17])) == 6000  # replies are plain 8-bit LE


@pytest.mark.parametrize(("call", "args"), [(mp.set_target, (24, 6000)),
                                            (mp.set_target, (0, 0x4000)),
                                            (mp.set_target, (0, -1)),
                                            (mp.set_acceleration, (0, 256))])
def test_codec_refuses_values_that_do_not_fit(call, args):
    with pytest.raises(ValueError):
        call(*args)


def test_decoder_parses_a_stream_and_flags_protocol_errors():
    decoder = mp.CommandDecoder()
    stream = mp.set_target(1, 4000) + b"\x05" + mp.get_position(1) + mp.get_errors()
    commands = decoder.feed(stream[:3]) + decoder.feed(stream[3:])
    assert [(c.command, c.data) for c in commands] == [
        (0x84, bytes([1, 0x20, 0x1F])), (0x90, b"\x01"), (0xA1, b"")]
    assert commands[0].value == 4000 and decoder.protocol_errors == 1


@pytest.mark.parametrize(("extension_mm", "pulse_us"), [(0.0, 1000.0), (15.0, 1500.0),
                                                        (30.0, 2000.0), (7.5, 1250.0)])
def test_l12r_calibration(extension_mm, pulse_us):
    cal = LinearCalibration(1000.0, 2000.0, 30.0)
    assert cal.to_us(extension_mm) == pytest.approx(pulse_us)
    assert cal.from_us(pulse_us) == pytest.approx(extension_mm)


@pytest.mark.parametrize(("angle_deg", "sign", "pulse_us"), [(0.0, 1, 1500.0), (45.0, 1, 1968.0),
                                                             (-45.0, 1, 1032.0),
                                                             (10.0, -1, 1396.0)])
def test_servo_calibration(angle_deg, sign, pulse_us):
    cal = ServoCalibration(1500.0, 10.4, sign, 45.0)
    assert cal.to_us(angle_deg) == pytest.approx(pulse_us)
    assert cal.from_us(pulse_us) == pytest.approx(angle_deg)
    assert us_to_quarter_us(pulse_us) == round(pulse_us * 4)


@pytest.mark.parametrize(("cal", "value"), [(LinearCalibration(), 30.01),
                                            (LinearCalibration(), -0.1),
                                            (ServoCalibration(), 45.5)])
def test_calibration_refuses_out_of_range(cal, value):
    with pytest.raises(ValueError, match="outside"):
        cal.to_us(value)


# ----------------------------------------------------------------------------- driver


def test_connect_clears_errors_and_sends_initial_targets(fingers, maestro):
    assert maestro.commands(mp.Command.GET_ERRORS)
    # the fake reads the pty in its own thread: the targets may land a moment after connect()
    assert eventually(lambda: len(maestro.commands(mp.Command.SET_TARGET)) >= 4)
    targets = {c.channel: c.value for c in maestro.commands(mp.Command.SET_TARGET)}
    # initial 0 mm -> 1000 us, 0 deg -> 1500 us, in quarter-microseconds
    assert targets == {0: 4000, 1: 4000, 2: 6000, 3: 6000}
    assert fingers.describe()["channels"] == {"left_mm": 0, "right_mm": 1, "left_deg": 2,
                                              "right_deg": 3}


@pytest.mark.parametrize(("targets", "channel", "pulse_qus"), [
    ({"left_mm": 15.0}, 0, 6000),
    ({"right_mm": 30.0}, 1, 8000),
    ({"left_deg": 45.0}, 2, 7872),      # 1500 + 10.4 * 45 = 1968 us
    ({"right_deg": 10.0}, 3, 5584),     # mirrored: 1500 - 104 = 1396 us
])
def test_targets_become_the_right_bytes(fingers, maestro, targets, channel, pulse_qus):
    before = len(maestro.raw)
    fingers.set_targets(**targets)
    expected = mp.set_target(channel, pulse_qus)
    assert eventually(lambda: expected in bytes(maestro.raw[before:]))
    assert maestro.targets[channel] == pulse_qus


@pytest.mark.parametrize("targets", [{"left_mm": 30.5}, {"right_mm": -1.0},
                                     {"left_deg": 46.0}, {"right_deg": float("nan")},
                                     {"left_mm": 10.0, "right_deg": -60.0}])
def test_out_of_range_targets_never_reach_the_port(fingers, maestro, targets):
    assert eventually(lambda: len(maestro.commands(mp.Command.SET_TARGET)) >= 4)  # start-up targets in
    sent_targets = len(maestro.commands(mp.Command.SET_TARGET))
    with pytest.raises(SafetyLimitError) as err:
        fingers.set_targets(**targets)
    assert err.value.device == "fingers" and err.value.limit.startswith("real.fingers.")
    time.sleep(0.1)  # several worker cycles
    assert len(maestro.commands(mp.Command.SET_TARGET)) == sent_targets
    state = fingers.state()  # and the estimates did not move either
    assert (state.left.target_extension_mm, state.right.target_angle_deg) == (0.0, 0.0)


def test_estimates_follow_the_parts_speeds_on_tree_time(fingers, clock):
    clock.t = 10.0  # past the start-up settle time
    assert not fingers.is_moving()
    fingers.set_targets(left_mm=12.0, right_deg=-26.0)
    state = fingers.state()
    assert state.left.measured is False and state.left.target_extension_mm == 12.0
    assert fingers.is_moving()
    clock.t += 0.5  # L12-R at 12 mm/s, servo at 260 deg/s
    state = fingers.state()
    assert state.left_mm == pytest.approx(6.0) and state.right_deg == pytest.approx(-26.0)
    clock.t += 0.5
    assert fingers.state().left_mm == pytest.approx(12.0)
    assert eventually(lambda: not fingers.is_moving())


def test_unknown_start_position_counts_as_moving(fingers, clock):
    # The Maestro drove nothing before connect: the parts may be anywhere for a full stroke.
    assert fingers.is_moving()
    clock.t = 30.0 / 12.0 + 0.01
    assert eventually(lambda: not fingers.is_moving())


def test_estimate_starts_at_a_pulse_left_by_an_earlier_session(maestro, clock):
    maestro.targets[0] = maestro.positions[0] = 7000  # 1750 us = 22.5 mm
    driver = MaestroFingers(MaestroConfig.parse(
        {"port": maestro.port, "io_timeout_s": IO_TIMEOUT_S}), now=clock)
    driver.connect()
    try:
        state = driver.state()
        assert state.left_mm == pytest.approx(22.5)  # it moves from there to initial_mm
        assert state.left.target_extension_mm == 0.0
    finally:
        driver.close()


def test_silence_times_out_within_the_deadline(fingers, maestro):
    maestro.set_silent()
    start = time.monotonic()
    assert eventually(lambda: _raises(fingers.state, DeviceTimeoutError))
    assert time.monotonic() - start < 1.0 / 20.0 + IO_TIMEOUT_S + SLACK_S
    maestro.set_silent(False)
    fingers.set_targets(left_mm=5.0)  # recovers once the board answers again
    assert eventually(lambda: maestro.targets[0] == us_to_quarter_us(1000 + 5 * 1000 / 30))


def test_direct_query_timeout_is_bounded(maestro):
    from drivers.maestro.link import MaestroLink
    link = MaestroLink(maestro.port, io_timeout_s=IO_TIMEOUT_S)
    link.open()
    try:
        maestro.set_silent()
        start = time.monotonic()
        with pytest.raises(DeviceTimeoutError, match="0 of 2 bytes"):
            link.query(mp.get_errors(), 2)
        assert IO_TIMEOUT_S * 0.9 <= time.monotonic() - start < IO_TIMEOUT_S + SLACK_S
    finally:
        link.close()


def test_disconnect_is_reported_and_sticky(fingers, maestro):
    maestro.disconnect()
    assert eventually(lambda: _raises(fingers.state, DeviceDisconnectedError))
    with pytest.raises(DeviceDisconnectedError):
        fingers.set_targets(left_mm=1.0)


def test_error_register_becomes_a_device_error(fingers, maestro):
    events = []
    fingers.add_fault_listener(events.append)
    maestro.inject_errors(mp.ErrorBit.SERIAL_PROTOCOL)
    assert eventually(lambda: _raises(fingers.state, DeviceError))
    assert any("SERIAL_PROTOCOL" in e["detail"] for e in events)


def test_missing_port_fails_to_connect(clock, tmp_path):
    driver = MaestroFingers(MaestroConfig.parse({"port": str(tmp_path / "ttyACM9")}),
                            now=clock)
    with pytest.raises(DeviceDisconnectedError, match="cannot open"):
        driver.connect()


@pytest.mark.parametrize(("section", "key"), [
    ({"left": {"linear_channel": 2}}, "real.fingers.left"),
    ({"right": {"rotation": {"sign": 2}}}, "real.fingers.right.rotation.sign"),
    ({"left": {"linear": {"min_us": 900.0}}}, "real.fingers.left.linear.min_us"),
    ({"limit_deg": 60.0}, "real.fingers.left.rotation"),
    ({"initial_mm": 40.0}, "real.fingers.initial_mm"),
    ({"left": {"channel": 1}}, "real.fingers.left.channel"),
])
def test_config_errors_name_the_key(section, key):
    with pytest.raises(ValueError) as err:
        MaestroConfig.parse({"port": "/dev/null", **section}, "real.fingers")
    assert err.value.key == key


def _raises(fn, exc_type):
    try:
        fn()
    except exc_type:
        return True
    return False
