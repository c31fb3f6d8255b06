"""The two serial protocols, codec against codec (no processes, no ports)."""

from __future__ import annotations

import random
import struct
from pathlib import Path

import dynamixel_sdk
import pytest
from emulators import mcu_firmware_codec as fw
from emulators import xm430_bus
from rollerctl.services.drivers import mcu_protocol as proto
from rollerctl.services.drivers import xm430


def test_crc16_ccitt_check_value():
    """Both MCU CRC implementations give the CRC-16/CCITT-FALSE check value 0x29B1."""
    assert proto.crc16_ccitt(b"123456789") == 0x29B1
    assert fw.crc16(b"123456789") == 0x29B1


def test_host_frames_decode_in_the_firmware_state_machine():
    """Every host command frame is accepted byte by byte by the reference firmware codec."""
    rx = fw.RxStateMachine()
    frames = [
        proto.encode_pivot(7, (0.5, -1.2, 1.5)),
        proto.encode_roller(8, (3.0, -10.0, 0.0)),
        proto.encode(proto.CMD_STOP, 9),
        proto.encode(proto.CMD_HEARTBEAT, 10),
    ]
    got = [f for b in b"".join(frames) for f in [rx.push(b)] if f is not None]
    assert [(t, s) for t, s, _ in got] == [(0x10, 7), (0x11, 8), (0x12, 9), (0x13, 10)]
    assert struct.unpack("<3h", got[0][2]) == (500, -1200, 1500)
    assert struct.unpack("<3h", got[1][2]) == (3000, -10000, 0)
    assert rx.crc_errors == 0


def test_firmware_telemetry_decodes_on_the_host():
    """A firmware telemetry frame decodes to the same counts, velocities, echo and flags."""
    frame = fw.build_telemetry(200, 9, [123456, -5, 0], [1500, -250, 0], [785, -10, 0], 0x21, 3)
    [parsed] = proto.FrameParser().feed(frame)
    tlm = proto.decode_telemetry(parsed)
    assert tlm.seq == 200 and tlm.ack_seq == 9
    assert tlm.encoder_counts == (123456, -5, 0)
    assert tlm.roller_velocity_rad_s == pytest.approx((1.5, -0.25, 0.0))
    assert tlm.pivot_echo_rad == pytest.approx((0.785, -0.010, 0.0))
    assert proto.fault_names(tlm.fault_flags) == ["heartbeat_lost", "bad_frame"]
    assert tlm.rx_errors == 3


def test_corrupted_and_split_streams_resynchronise():
    """Garbage, a flipped bit and arbitrary splits lose only the damaged frame."""
    good = [fw.build_telemetry(i, i, [i, 0, 0], [0, 0, 0], [0, 0, 0], 0, 0) for i in range(5)]
    bad = bytearray(good[2])
    bad[10] ^= 0x04
    stream = b"\x00\xa5\xff" + good[0] + good[1] + bytes(bad) + b"\xa5" + good[3] + good[4]
    parser = proto.FrameParser()
    rng = random.Random(1)
    frames, i = [], 0
    while i < len(stream):
        n = rng.randint(1, 9)
        frames += parser.feed(stream[i : i + n])
        i += n
    assert [f.seq for f in frames] == [0, 1, 3, 4]
    assert parser.crc_errors >= 1


def test_random_bytes_never_crash_either_decoder():
    """10 kB of random bytes: both decoders survive and accept (almost) nothing."""
    data = random.Random(2).randbytes(10_000)
    frames = proto.FrameParser().feed(data)
    rx = fw.RxStateMachine()
    accepted = sum(rx.push(b) is not None for b in data)
    assert len(frames) <= 1 and accepted <= 1


def test_commands_saturate_instead_of_wrapping():
    """A command beyond the i16 range saturates (never wraps to the opposite sign)."""
    rx = fw.RxStateMachine()
    frame = proto.encode_roller(1, (1e6, -1e6, 0.0))
    [(_, _, payload)] = [f for b in frame for f in [rx.push(b)] if f is not None]
    assert struct.unpack("<3h", payload) == (32767, -32767, 0)


def test_xm430_emulator_crc_matches_dynamixel_sdk():
    """The emulator's bitwise Protocol 2.0 CRC equals the SDK's table CRC."""
    handler = dynamixel_sdk.Protocol2PacketHandler()
    data = random.Random(3).randbytes(300)
    assert xm430_bus.crc16(data) == handler.updateCRC(0, list(data), len(data))


def test_byte_stuffing_round_trip():
    """FF FF FD in parameters is stuffed to FF FF FD FD and restored."""
    raw = b"\x03\x74\x00\xff\xff\xfd\x00\xff\xff\xfd"
    stuffed = xm430_bus.stuff(raw)
    assert stuffed == b"\x03\x74\x00\xff\xff\xfd\xfd\x00\xff\xff\xfd\xfd"
    assert xm430_bus.unstuff(stuffed) == raw


def test_control_table_addresses_agree():
    """The driver's XM430 addresses are the emulator's (both from the e-Manual table)."""
    pairs = {
        "OPERATING_MODE": "OPERATING_MODE",
        "RETURN_DELAY_TIME": "RETURN_DELAY",
        "CURRENT_LIMIT": "CURRENT_LIMIT",
        "TORQUE_ENABLE": "TORQUE_ENABLE",
        "HARDWARE_ERROR_STATUS": "HARDWARE_ERROR_STATUS",
        "BUS_WATCHDOG": "BUS_WATCHDOG",
        "GOAL_CURRENT": "GOAL_CURRENT",
        "GOAL_POSITION": "GOAL_POSITION",
        "PRESENT_CURRENT": "PRESENT_CURRENT",
        "PRESENT_VELOCITY": "PRESENT_VELOCITY",
        "PRESENT_POSITION": "PRESENT_POSITION",
        "INDIRECT_ADDRESS_1": "INDIRECT_ADDRESS_1",
        "INDIRECT_DATA_1": "INDIRECT_DATA_1",
    }
    for ours, theirs in pairs.items():
        assert getattr(xm430, ours) == getattr(xm430_bus, theirs), ours
    assert len(xm430.indirect_addresses()) <= xm430_bus.N_INDIRECT
    assert xm430.READ_BLOCK + xm430.READ_BYTES <= xm430.INDIRECT_DATA_1 + xm430_bus.N_INDIRECT


def test_spec_test_vectors():
    """The frames printed in docs/mcu_protocol.md are what the codecs produce."""
    doc = (Path(__file__).resolve().parent.parent / "docs" / "mcu_protocol.md").read_text()
    vectors = {
        "PIVOT": proto.encode_pivot(7, (0.5, -1.2, 1.5)),
        "ROLLER": proto.encode_roller(8, (3.0, -10.0, 0.0)),
        "STOP": proto.encode(proto.CMD_STOP, 9),
        "HEARTBEAT": proto.encode(proto.CMD_HEARTBEAT, 10),
    }
    for name, frame in vectors.items():
        line = next(ln for ln in doc.splitlines() if ln.startswith(f"{name} "))
        assert line.split(":")[1].strip() == frame.hex(" "), name
    telemetry = fw.build_telemetry(200, 9, [123456, -5, 0], [1500, -250, 0], [785, -10, 0], 0x21, 3)
    assert telemetry.hex(" ")[:71] in doc and telemetry.hex(" ")[72:] in doc
