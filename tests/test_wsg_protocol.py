"""WSG frame codec: the CRC against every vector of the reference, framing, resync, payloads."""

from __future__ import annotations

import struct

import pytest

from drivers.wsg import protocol as p
from drivers.wsg.protocol import CommandId, CorruptFrame, Frame, FrameDecoder, Status

# (frame without CRC, CRC bytes on the wire) from hardware.md section 1.3.
CRC_VECTORS = [
    ("AA AA AA 01 00 00", "E8 10"),
    ("AA AA AA 01 02 00 12 34", "6D 66"),
    ("AA AA AA 20 02 00 00 00", "B3 FD"),
    ("AA AA AA 90 02 00 0E 00", "FD 02"),
    ("AA AA AA 22 00 00", "0E 76"),
    ("AA AA AA 23 00 00", "AC 1C"),
    ("AA AA AA 24 03 00 61 63 6B", "DC B9"),
    ("AA AA AA 20 01 00 02", "CD A3"),
    ("AA AA AA 21 09 00 02 00 00 08 42 00 00 60 42", "95 56"),
    ("AA AA AA 25 08 00 00 00 40 41 00 00 08 42", "A7 F1"),
    ("AA AA AA 26 08 00 00 00 08 42 00 00 60 42", "43 E7"),
    ("AA AA AA 30 04 00 9A 99 99 3F", "F7 D7"),
    ("AA AA AA 32 04 00 9A 99 D9 3F", "45 42"),
    ("AA AA AA 43 03 00 01 34 12", "85 F3"),
    ("AA AA AA 07 00 00", "35 4C"),
    ("AA AA AA 38 00 00", "EA CF"),
    ("AA AA AA 50 00 00", "DB 87"),
    ("AA AA AA 53 00 00", "3D 38"),
]

# Response frames computed in the reference for fake peers: (hex, id, payload hex).
RESPONSE_FRAMES = [
    ("aa aa aa 20 02 00 1a 00 fc 32", 0x20, "1a 00"),
    ("aa aa aa 20 02 00 00 00 b3 fd", 0x20, "00 00"),
    ("aa aa aa 43 06 00 00 00 00 00 5c 42 4e 08", 0x43, "00 00 00 00 5c 42"),
    ("aa aa aa 40 06 00 00 00 41 00 00 00 e4 bf", 0x40, "00 00 41 00 00 00"),
    ("aa aa aa 41 03 00 00 00 04 5a 02", 0x41, "00 00 04"),
    ("aa aa aa 21 02 00 1d 00 de 46", 0x21, "1d 00"),
    ("aa aa aa b0 02 00 0e 00 a9 58", 0xB0, "0e 00"),
]


@pytest.mark.parametrize(("body_hex", "crc_hex"), CRC_VECTORS)
def test_crc_matches_reference_vectors(body_hex, crc_hex):
    body, crc = bytes.fromhex(body_hex), bytes.fromhex(crc_hex)
    assert p.crc16(body).to_bytes(2, "little") == crc
    # Over the whole frame including its CRC the remainder is zero (how receivers check).
    assert p.crc16(body + crc) == 0


@pytest.mark.parametrize(("body_hex", "crc_hex"), CRC_VECTORS)
def test_encode_frame_reproduces_reference_bytes(body_hex, crc_hex):
    body = bytes.fromhex(body_hex)
    payload = body[6:]
    assert p.encode_frame(body[3], payload) == body + bytes.fromhex(crc_hex)


def test_crc_check_value_table_and_preamble_state():
    assert p.crc16(b"123456789") == 0x6EB4
    assert p.CRC_TABLE[1] == 0x1021
    assert p.CRC_TABLE[255] == 0x1EF0
    assert p.crc16(p.PREAMBLE) == 0x50F5
    # Continuing from an intermediate CRC equals one pass over the concatenation.
    assert p.crc16(b"56789", p.crc16(b"1234")) == p.crc16(b"123456789")


@pytest.mark.parametrize(("frame_hex", "command_id", "payload_hex"), RESPONSE_FRAMES)
def test_decoder_reads_reference_responses(frame_hex, command_id, payload_hex):
    frames = FrameDecoder().feed(bytes.fromhex(frame_hex))
    assert frames == [Frame(command_id, bytes.fromhex(payload_hex))]


def test_response_values_decode():
    width = FrameDecoder().feed(bytes.fromhex(RESPONSE_FRAMES[2][0]))[0]
    assert width.status == Status.E_SUCCESS
    assert p.parse_f32(width.values) == pytest.approx(55.0)
    flags = FrameDecoder().feed(bytes.fromhex(RESPONSE_FRAMES[3][0]))[0]
    assert p.parse_system_state(flags.values) == (p.SystemFlag.REFERENCED
                                                  | p.SystemFlag.AXIS_STOPPED)
    grasp = FrameDecoder().feed(bytes.fromhex(RESPONSE_FRAMES[4][0]))[0]
    assert p.parse_grasp_state(grasp.values) == p.GraspState.HOLDING
    blocked = FrameDecoder().feed(bytes.fromhex(RESPONSE_FRAMES[5][0]))[0]
    assert blocked.status == Status.E_AXIS_BLOCKED


def test_decoder_handles_byte_by_byte_input():
    data = b"".join(bytes.fromhex(f) for f, _, _ in RESPONSE_FRAMES)
    decoder = FrameDecoder()
    got = []
    for byte in data:
        got += decoder.feed(bytes([byte]))
    assert [f.command_id for f in got] == [cid for _, cid, _ in RESPONSE_FRAMES]


@pytest.mark.parametrize("garbage", [b"\x00\x01\x02", b"\xaa", b"\xaa\xaa", b"\xaa\xaa\xaa\xaa",
                                     b"\x13\xaa\xaa\x55\xaa", b"\xaa\xaa\xaa\xaa\xaa\xaa\xaa"])
def test_decoder_resyncs_after_garbage(garbage):
    frame = p.encode_response(CommandId.HOMING, Status.E_SUCCESS)
    assert FrameDecoder().feed(garbage + frame) == [Frame(0x20, b"\x00\x00")]


def test_bad_crc_is_reported_and_next_frame_decodes():
    good = p.encode_response(CommandId.GET_WIDTH, Status.E_SUCCESS, p.f32(12.5))
    bad = bytearray(p.encode_response(CommandId.MOVE, Status.E_SUCCESS))
    bad[-1] ^= 0xFF
    out = FrameDecoder().feed(bytes(bad) + good)
    assert isinstance(out[0], CorruptFrame) and out[0].command_id == CommandId.MOVE
    assert out[-1] == Frame(CommandId.GET_WIDTH, good[6:-2])
    assert all(isinstance(item, CorruptFrame) for item in out[:-1])


def test_implausible_length_does_not_stall_the_stream():
    # A corrupt header claiming 60000 bytes must not make the decoder wait for them.
    bogus = p.PREAMBLE + bytes([0x43]) + struct.pack("<H", 60000)
    good = p.encode_response(CommandId.STOP, Status.E_SUCCESS)
    out = FrameDecoder().feed(bogus + good)
    assert isinstance(out[0], CorruptFrame)
    assert out[-1] == Frame(CommandId.STOP, b"\x00\x00")


def test_payload_builders_match_reference_frames():
    assert p.encode_frame(CommandId.MOVE, p.move_payload(34.0, 56.0)).hex(" ") == (
        "aa aa aa 21 09 00 02 00 00 08 42 00 00 60 42 95 56")
    assert p.encode_frame(CommandId.GRASP, p.grasp_payload(12.0, 34.0))[-2:] == bytes.fromhex(
        "A7 F1")
    assert p.encode_frame(CommandId.RELEASE, p.release_payload(34.0, 56.0))[-2:] == (
        bytes.fromhex("43 E7"))
    assert p.encode_frame(CommandId.HOMING, p.homing_payload(p.HomingDirection.NEGATIVE))[
        -2:] == bytes.fromhex("CD A3")
    assert p.encode_frame(CommandId.ACK_FAST_STOP, p.ACK_FAST_STOP_PAYLOAD)[-2:] == (
        bytes.fromhex("DC B9"))
    assert p.encode_frame(CommandId.SET_ACCELERATION, p.f32(1.2))[-2:] == bytes.fromhex("F7 D7")
    assert p.encode_frame(CommandId.SET_FORCE_LIMIT, p.f32(1.7))[-2:] == bytes.fromhex("45 42")
    assert p.getter_payload(0x1234) == bytes.fromhex("01 34 12")
    assert p.getter_payload(0) == b"\x00\x00\x00"
    assert p.move_payload(1.0, 2.0, relative=True, stop_on_block=False)[0] == 0x01


def test_structured_values_round_trip():
    limits = p.SystemLimits(68.0, 5.0, 420.0, 100.0, 5000.0, 5.0, 45.0, 80.0)
    assert p.parse_system_limits(p.encode_system_limits(limits)) == limits
    info = p.SystemInfo(3, 1, 0x4012, 32001)
    decoded = p.parse_system_info(p.encode_system_info(info))
    assert decoded == info and decoded.device_name == "WSG32"
    reading = p.ScriptReading(0x03, 20.0, -5.0, 1.5, 0.0, 0.0)
    values = p.encode_script_reply(reading)
    assert len(values) + 2 == 23  # nalt's cmd_measure.lua reply size, status included
    assert p.parse_script_reply(values) == reading and reading.moving


def test_bad_values_are_refused():
    with pytest.raises(ValueError, match="command id"):
        p.encode_frame(0x100)
    with pytest.raises(ValueError, match="period"):
        p.getter_payload(70000)
    with pytest.raises(ValueError, match="4 bytes"):
        p.parse_f32(b"\x00")
    with pytest.raises(ValueError, match="script reply"):
        p.parse_script_reply(b"\x00" * 17)
    assert p.status_name(29) == "E_AXIS_BLOCKED" and p.status_name(99) == "status 99"
    assert p.command_name(0x21) == "MOVE" and p.command_name(0xB1) == "command 0xB1"
