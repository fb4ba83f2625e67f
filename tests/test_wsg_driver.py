"""WSG link, client and gripper driver against the fake WSG server on 127.0.0.1.

The fake runs on explicit time (``server.step``), so motion outcomes never depend on the
scheduler; only the deadlines (timeouts) are measured on the wall clock, to show that they
fire within the configured time.
"""

from __future__ import annotations

import socket
import time

import pytest
from peers import Clock, eventually

from drivers.base import (
    DeviceDisconnectedError,
    DeviceTimeoutError,
    GraspState,
    SafetyLimitError,
    StaleSensorError,
)
from drivers.fakes.netguard import NonLoopbackConnectError
from drivers.fakes.wsg_server import FakeWsgServer
from drivers.wsg import protocol as p
from drivers.wsg.client import WsgClient
from drivers.wsg.config import WsgConfig
from drivers.wsg.driver import WsgGripper
from drivers.wsg.errors import WsgProtocolError, WsgStatusError
from drivers.wsg.link import WsgLink
from drivers.wsg.protocol import CommandId, Status, SystemFlag

IO_TIMEOUT_S = 0.2  # the deadline the timeout tests measure
SLACK_S = 0.5  # scheduling slack on a shared 2-core machine
GENEROUS_IO_S = 5.0  # every other exchange: a loaded machine may take long, never this long


@pytest.fixture
def server():
    with FakeWsgServer(width_mm=40.0) as srv:
        yield srv


@pytest.fixture
def io_timeout_s() -> float:
    return GENEROUS_IO_S


@pytest.fixture
def link(server, io_timeout_s):
    link = WsgLink("127.0.0.1", server.port, connect_timeout_s=GENEROUS_IO_S, io_timeout_s=io_timeout_s)
    link.open()
    yield link
    link.close()


@pytest.fixture
def client(link):
    return WsgClient(link, motion_timeout_s=0.5)


def make_gripper(server, clock=None, **overrides: object) -> WsgGripper:
    settings = {"host": "127.0.0.1", "port": server.port, "io_timeout_s": GENEROUS_IO_S,
                "connect_timeout_s": 0.5, "motion_timeout_s": 2.0, "command_mode": "move",
                "goal_rate_hz": 200.0, "stale_after_s": 0.5}
    settings.update(overrides)
    return WsgGripper(WsgConfig.parse(settings), now=clock or Clock())


def run_motion(server, client, start):
    """Starts a motion with ``start()``, steps the fake until it ends, returns the status."""
    command_id = start()
    for _ in range(400):
        server.step(0.01)
        if not server.moving:
            break
    return client.wait_motion(command_id)


# ----------------------------------------------------------------------------- round trips


def test_identity_and_limits(client):
    info = client.system_info()
    assert (info.device_name, info.serial_number) == ("WSG32", 32001)
    limits = client.system_limits()
    assert limits.stroke_mm == pytest.approx(68.0) and limits.max_speed_mm_s == 420.0
    assert client.loop(b"ping\x00\xaa") == b"ping\x00\xaa"
    assert client.get_temperature_c() == pytest.approx(32.5)


def test_getters_and_setters(client, server):
    client.set_acceleration(800.0)
    assert client.get_acceleration() == pytest.approx(800.0) and server.accel_mm_s2 == 800.0
    client.set_force_limit(20.0)
    assert client.get_force_limit() == pytest.approx(20.0)
    client.tare_force()
    assert client.get_width() == pytest.approx(40.0)
    assert client.get_speed() == 0.0 and client.get_force() == 0.0
    assert client.get_grasp_state() == GraspState.IDLE
    assert client.get_system_state() & SystemFlag.REFERENCED
    with pytest.raises(WsgStatusError) as err:
        client.set_force_limit(500.0)
    assert err.value.status == Status.E_RANGE_ERROR and err.value.device == "gripper"


def test_soft_limits_overdrive_tag_and_statistics(client, server):
    with pytest.raises(WsgStatusError):
        client.get_soft_limits()  # none set yet
    client.set_soft_limits(5.0, 60.0)
    assert client.get_soft_limits() == pytest.approx((5.0, 60.0))
    client.clear_soft_limits()
    assert server.soft_limits_mm is None
    client.set_overdrive(True)
    assert server.overdrive
    client.set_device_tag("left-cell")
    assert client.get_device_tag() == "left-cell"
    server.part_width_mm = None

    def grasp():
        client.start_motion(CommandId.GRASP, p.grasp_payload(30.0, 100.0))
        return CommandId.GRASP

    run_motion(server, client, grasp)
    assert client.grasp_statistics(reset=True) == p.GraspStatistics(1, 1, 0)
    assert client.grasp_statistics() == p.GraspStatistics(0, 0, 0)


def test_move_is_pending_then_final(client, server):
    def start():
        assert client.start_motion(CommandId.MOVE, p.move_payload(20.0, 100.0)) is True
        return CommandId.MOVE

    assert run_motion(server, client, start) == Status.E_SUCCESS
    assert client.get_width() == pytest.approx(20.0)


def test_homing_references_the_fingers(client, server):
    server.referenced = False
    with pytest.raises(WsgStatusError) as err:
        client.start_motion(CommandId.MOVE, p.move_payload(20.0, 100.0))
    assert err.value.status == Status.E_NOT_INITIALIZED

    def start():
        client.start_motion(CommandId.HOMING, p.homing_payload())
        return CommandId.HOMING

    assert run_motion(server, client, start) == Status.E_SUCCESS
    assert server.referenced and client.get_width() == pytest.approx(68.0)


def test_grasp_holds_a_part_and_fails_without_one(client, server):
    server.part_width_mm = 25.0

    def grasp():
        client.start_motion(CommandId.GRASP, p.grasp_payload(28.0, 50.0))
        return CommandId.GRASP

    assert run_motion(server, client, grasp) == Status.E_SUCCESS
    assert client.get_grasp_state() == GraspState.HOLDING
    assert client.get_width() == pytest.approx(25.0) and client.get_force() > 0

    def release():
        client.start_motion(CommandId.RELEASE, p.release_payload(40.0, 50.0))
        return CommandId.RELEASE

    assert run_motion(server, client, release) == Status.E_SUCCESS
    server.part_width_mm = None
    assert run_motion(server, client, grasp) == Status.E_CMD_FAILED
    assert client.get_grasp_state() == GraspState.NO_PART_FOUND


def test_move_into_a_part_ends_blocked(client, server):
    server.part_width_mm = 30.0

    def start():
        client.start_motion(CommandId.MOVE, p.move_payload(10.0, 100.0))
        return CommandId.MOVE

    assert run_motion(server, client, start) == Status.E_AXIS_BLOCKED


def test_stop_aborts_the_running_motion(client, server):
    assert client.start_motion(CommandId.MOVE, p.move_payload(10.0, 50.0))
    server.step(0.1)
    with pytest.raises(WsgStatusError) as err:  # a second motion while one runs
        client.start_motion(CommandId.GRASP, p.grasp_payload(10.0, 50.0))
    assert err.value.status == Status.E_ALREADY_RUNNING
    client.stop()
    assert client.wait_motion(CommandId.MOVE) == Status.E_CMD_ABORTED
    assert 10.0 < client.get_width() < 40.0


def test_fast_stop_refuses_motion_until_acknowledged(client, server):
    client.fast_stop()
    assert client.get_system_state() & SystemFlag.FAST_STOP
    with pytest.raises(WsgStatusError) as err:
        client.start_motion(CommandId.MOVE, p.move_payload(20.0, 100.0))
    assert err.value.status == Status.E_ACCESS_DENIED
    client.ack_fast_stop()
    assert not client.get_system_state() & SystemFlag.FAST_STOP
    assert client.start_motion(CommandId.MOVE, p.move_payload(20.0, 100.0))


def test_periodic_updates_arrive_by_id(client, server, link):
    seen = []
    link.subscribe(CommandId.GET_WIDTH, lambda f: seen.append(p.parse_f32(f.values)))
    client.start_updates(CommandId.GET_WIDTH, 10)
    client.start_motion(CommandId.MOVE, p.move_payload(30.0, 100.0))
    for _ in range(20):
        server.step(0.01)
    assert eventually(lambda: len(seen) >= 20)
    assert seen[0] == pytest.approx(40.0) and min(seen) < 40.0
    client.stop_updates(CommandId.GET_WIDTH)
    assert server.wait_for(lambda: CommandId.GET_WIDTH not in server._updates, 1.0)


def test_unknown_command_and_bad_payload(client):
    with pytest.raises(WsgStatusError) as err:
        client.command(0x90)
    assert err.value.status == Status.E_CMD_UNKNOWN
    with pytest.raises(WsgStatusError) as err:
        client.command(CommandId.MOVE, b"\x00\x01")
    assert err.value.status == Status.E_NOT_ENOUGH_PARAMS


def test_disconnect_announcement_avoids_fast_stop(client, server, link):
    client.announce_disconnect()
    link.close()
    assert server.wait_for(lambda: server.announced_disconnects == 1, 1.0)
    assert not server.fast_stop


def test_unannounced_disconnect_enters_fast_stop(server, link):
    link.close()
    assert server.wait_for(lambda: server.unannounced_disconnects == 1, 1.0)
    assert server.fast_stop


# ----------------------------------------------------------------------------- faults


@pytest.mark.parametrize("io_timeout_s", [IO_TIMEOUT_S])
def test_bad_crc_gives_protocol_error_and_link_recovers(client, server):
    server.corrupt_next_replies(1)
    start = time.monotonic()
    with pytest.raises(WsgProtocolError, match="CRC"):
        client.get_width()
    assert time.monotonic() - start < IO_TIMEOUT_S + SLACK_S
    assert client.get_width() == pytest.approx(40.0)


def test_split_frames_are_reassembled(client, server):
    server.split_next_replies(2)
    assert client.system_limits().stroke_mm == pytest.approx(68.0)
    assert client.get_width() == pytest.approx(40.0)


def test_garbage_before_a_frame_is_skipped(client, server, link):
    server.garbage_before_next_reply(b"\x00\xff\xaa\xaa\x13\xaa\xaa\xaa\xaa")
    assert client.get_width() == pytest.approx(40.0)
    assert link.corrupt_frames <= 1


def test_error_status_is_a_typed_error(client, server):
    server.fail_next(CommandId.GET_FORCE, Status.E_NO_SENSOR)
    with pytest.raises(WsgStatusError) as err:
        client.get_force()
    assert (err.value.command_id, err.value.status) == (CommandId.GET_FORCE, Status.E_NO_SENSOR)
    assert "E_NO_SENSOR" in str(err.value)
    assert client.get_force() == 0.0


@pytest.mark.parametrize("io_timeout_s", [IO_TIMEOUT_S])
def test_silence_times_out_within_the_deadline(client, server):
    server.set_silent()
    start = time.monotonic()
    with pytest.raises(DeviceTimeoutError, match="GET_WIDTH"):
        client.get_width()
    elapsed = time.monotonic() - start
    assert IO_TIMEOUT_S * 0.9 <= elapsed < IO_TIMEOUT_S + SLACK_S
    server.set_silent(False)
    assert client.get_width() == pytest.approx(40.0)


@pytest.mark.parametrize("io_timeout_s", [IO_TIMEOUT_S])
def test_dropped_connection_is_detected_while_waiting(client, server, link):
    server.disconnect_on_next(CommandId.GET_WIDTH)
    start = time.monotonic()
    with pytest.raises(DeviceDisconnectedError):
        client.get_width()
    assert time.monotonic() - start < IO_TIMEOUT_S + SLACK_S
    assert not link.is_open
    with pytest.raises(DeviceDisconnectedError):
        client.get_speed()
    link.open()  # the gripper accepts a new connection (it went to FAST STOP meanwhile)
    assert client.get_system_state() & SystemFlag.FAST_STOP


def test_connect_to_closed_port_fails_fast():
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()
    link = WsgLink("127.0.0.1", port, connect_timeout_s=0.3, io_timeout_s=IO_TIMEOUT_S)
    with pytest.raises(DeviceDisconnectedError, match="cannot connect"):
        link.open()


def test_guard_refuses_the_cells_address():
    link = WsgLink("192.168.1.20", 1000, connect_timeout_s=0.3)
    with pytest.raises(NonLoopbackConnectError):
        link.open()


# ----------------------------------------------------------------------------- driver


def test_driver_connects_reads_limits_and_closes_with_announcement(server):
    gripper = make_gripper(server)
    with pytest.raises(DeviceDisconnectedError):
        gripper.state()
    gripper.connect()
    limits = gripper.limits()
    assert (limits.max_width_mm, limits.max_speed_mm_s) == (68.0, 420.0)
    state = gripper.state()
    assert state.width_mm == pytest.approx(40.0) and state.grasp_state == GraspState.IDLE
    assert gripper.describe()["device"] == "WSG32"
    gripper.close()
    assert server.wait_for(lambda: server.announced_disconnects == 1, 1.0)
    assert server.unannounced_disconnects == 0 and not server.fast_stop
    gripper.close()  # twice is fine


def test_driver_move_is_non_blocking_and_updates_state(server):
    clock = Clock()
    gripper = make_gripper(server, clock)
    gripper.connect()
    try:
        start = time.monotonic()
        gripper.move(20.0, 100.0)
        assert time.monotonic() - start < 0.05
        assert server.wait_for_command(CommandId.MOVE)
        assert gripper.is_moving()
        for _ in range(60):
            server.step(0.01)
        assert eventually(lambda: gripper.state().width_mm == pytest.approx(20.0))
        assert eventually(lambda: not gripper.is_moving())
        assert gripper.last_motion_status == Status.E_SUCCESS
    finally:
        gripper.close()


def test_driver_coalesces_goals_and_stops_before_replacing(server):
    gripper = make_gripper(server)
    gripper.connect()
    try:
        gripper.move(10.0, 50.0)
        assert server.wait_for_command(CommandId.MOVE)
        server.step(0.05)
        for width in (12.0, 14.0, 16.0, 18.0, 20.0):  # a 50 Hz stream of goals
            gripper.move(width, 50.0)
        assert server.wait_for(lambda: server._motion is not None
                               and server._motion.target_mm == pytest.approx(20.0), 2.0)
        moves = [f for f in server.received if f.command_id == CommandId.MOVE]
        # Superseded goals were dropped; a STOP preceded each replacement.
        assert len(moves) <= 3
        assert server.count(CommandId.STOP) >= len(moves) - 1
        gripper.move(20.0 + 0.05, 50.0)  # within goal_tolerance_mm: not resent
        time.sleep(0.1)
        assert server.count(CommandId.MOVE) == len(moves)
    finally:
        gripper.close()


def test_driver_stop_and_safe_commands(server):
    gripper = make_gripper(server)
    gripper.connect()
    try:
        gripper.move(10.0, 50.0)
        assert server.wait_for_command(CommandId.MOVE)
        gripper.stop()
        assert server.wait_for(lambda: not server.moving, 1.0)
        assert eventually(lambda: gripper.last_motion_status == Status.E_CMD_ABORTED)
        sent = len(server.received)
        with pytest.raises(SafetyLimitError) as err:
            gripper.move(69.0, 50.0)  # beyond the stroke read from 0x53
        assert err.value.limit == "gripper.device.width_mm" and err.value.allowed == "[0, 68]"
        with pytest.raises(SafetyLimitError):
            gripper.move(30.0, 1000.0)
        time.sleep(0.05)
        # Neither refused goal reached the wire (the driver's own reads may still arrive).
        late = [f.command_id for f in server.received[sent:]]
        assert CommandId.MOVE not in late, late
    finally:
        gripper.close()


def test_driver_speed_zero_holds(server):
    gripper = make_gripper(server)
    gripper.connect()
    try:
        gripper.move(40.0, 0.0)  # idle: nothing to stop, nothing sent
        time.sleep(0.05)
        assert server.count(CommandId.MOVE) == 0 and server.count(CommandId.STOP) == 0
        gripper.move(10.0, 50.0)
        assert server.wait_for_command(CommandId.MOVE)
        gripper.move(10.0, 0.0)
        assert server.wait_for_command(CommandId.STOP)
        assert server.wait_for(lambda: not server.moving, 1.0)
    finally:
        gripper.close()


def test_driver_grasp_and_fault_events(server):
    events = []
    gripper = make_gripper(server)
    gripper.add_fault_listener(events.append)
    server.part_width_mm = 25.0
    gripper.connect()
    try:
        gripper.grasp(28.0, 50.0)
        assert server.wait_for_command(CommandId.GRASP)
        for _ in range(100):
            server.step(0.01)
        assert eventually(lambda: gripper.state().grasp_state == GraspState.HOLDING)
        server.corrupt_next_replies(1)
        server.step(0.04)  # the next periodic update arrives corrupt
        assert eventually(lambda: any(e["fault"] == "corrupt_frame" for e in events))
        assert events[0]["device"] == "gripper" and events[0]["kind"] == "fault"
    finally:
        gripper.close()


def test_driver_state_goes_stale_when_updates_stop(server):
    clock = Clock()
    gripper = make_gripper(server, clock)
    gripper.connect()
    try:
        server.set_silent()
        clock.t += 0.6
        with pytest.raises(StaleSensorError, match=r"0\.6"):
            gripper.state()
        server.set_silent(False)
        server.step(0.01)
        assert eventually(lambda: _fresh(gripper))
    finally:
        gripper.close()


def _fresh(gripper):
    try:
        gripper.state()
    except StaleSensorError:
        return False
    return True


def test_driver_reports_dropped_link_and_reconnects(server):
    gripper = make_gripper(server)
    gripper.connect()
    try:
        server.drop_connection()
        assert server.wait_for(lambda: server.fast_stop, 1.0)
        start = time.monotonic()
        while time.monotonic() - start < 1.0:
            try:
                gripper.state()
            except DeviceDisconnectedError:
                break
            time.sleep(0.01)
        else:
            pytest.fail("the dropped link was not reported")
        with pytest.raises(DeviceDisconnectedError):
            gripper.move(20.0, 50.0)
        gripper.connect()  # reconnect: the FAST STOP of the drop is acknowledged
        assert not server.fast_stop
        gripper.move(20.0, 50.0)
        assert server.wait_for_command(CommandId.MOVE)
    finally:
        gripper.close()


def test_driver_refuses_to_clear_fast_stop_unless_configured(server):
    server.fast_stop = True
    gripper = make_gripper(server, acknowledge_fast_stop_on_connect=False)
    with pytest.raises(Exception, match="FAST STOP"):
        gripper.connect()
    assert server.fast_stop


def test_script_mode_sends_goals_through_custom_ids(server):
    server.script_running = True
    gripper = make_gripper(server, command_mode="script")
    gripper.connect()
    try:
        assert gripper.describe()["command_mode"] == "script"
        gripper.move(30.0, 80.0)
        assert server.wait_for_command(p.DEFAULT_SCRIPT_POSITION_ID)
        goal = next(f for f in server.received if f.command_id == p.DEFAULT_SCRIPT_POSITION_ID)
        assert goal.payload == p.script_position_payload(30.0, 80.0)
        assert server.count(CommandId.MOVE) == 0
        for _ in range(30):
            server.step(0.01)
        assert eventually(lambda: gripper.state().width_mm == pytest.approx(30.0))
    finally:
        gripper.close()


def test_script_mode_falls_back_to_moves(server):
    events = []
    gripper = make_gripper(server, command_mode="script")
    gripper.add_fault_listener(events.append)
    gripper.connect()
    try:
        assert gripper.describe()["command_mode"] == "move"
        assert [e["fault"] for e in events] == ["script_unavailable"]
        gripper.move(30.0, 80.0)
        assert server.wait_for_command(CommandId.MOVE)
    finally:
        gripper.close()


def test_poll_mode_reads_getters(server):
    gripper = make_gripper(server, update_mode="poll", poll_hz=50.0)
    gripper.connect()
    try:
        assert server.wait_for(lambda: server.count(CommandId.GET_WIDTH) >= 3, 1.0)
        assert not server._updates  # no periodic subscriptions in poll mode
    finally:
        gripper.close()


@pytest.mark.parametrize(("key", "value", "message"), [
    ("port", 70000, "real.gripper.port"),
    ("command_mode", "fast", "real.gripper.command_mode"),
    ("io_timeout_s", 0, "real.gripper.io_timeout_s"),
    ("bogus", 1, "real.gripper.bogus"),
])
def test_config_errors_name_the_key(key, value, message):
    with pytest.raises(ValueError, match=message):
        WsgConfig.parse({"host": "127.0.0.1", key: value}, "real.gripper")
