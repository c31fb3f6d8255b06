"""Host side of the roller/pivot microcontroller protocol (spec: ``docs/mcu_protocol.md``).

Frame on the wire (all integers little-endian)::

    0xA5 0x5A | LEN (u8) | SEQ (u8) | TYPE (u8) | PAYLOAD (LEN bytes) | CRC16 (u16)

``LEN`` counts the payload bytes only. The CRC is CRC-16/CCITT-FALSE (polynomial 0x1021,
initial value 0xFFFF, no reflection, no final xor) over ``LEN SEQ TYPE PAYLOAD``. A receiver
hunts for the two start bytes, and drops any frame whose CRC, type or length is wrong.

This module is pure (no I/O): :func:`encode` builds frames, :class:`FrameParser` is an
incremental decoder fed with whatever bytes the serial port returned.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

__all__ = [
    "CMD_CLEAR_FAULTS",
    "CMD_HEARTBEAT",
    "CMD_PIVOT",
    "CMD_ROLLER",
    "CMD_STOP",
    "CRC_BYTES",
    "FAULT_BAD_FRAME",
    "FAULT_ENCODER",
    "FAULT_HEARTBEAT_LOST",
    "FAULT_NAMES",
    "FAULT_PIVOT_CLAMPED",
    "FAULT_ROLLER_OVERCURRENT",
    "FAULT_SEVERE",
    "FAULT_STOPPED",
    "HEADER_BYTES",
    "I16_MAX",
    "MAX_PAYLOAD",
    "N_CHANNELS",
    "SOF",
    "TELEMETRY_BYTES",
    "TELEMETRY_FORMAT",
    "TLM_STATE",
    "Frame",
    "FrameParser",
    "Telemetry",
    "crc16_ccitt",
    "decode_telemetry",
    "encode",
    "encode_pivot",
    "encode_roller",
    "fault_names",
]

SOF = b"\xa5\x5a"
HEADER_BYTES = 5  # SOF(2) + LEN + SEQ + TYPE
CRC_BYTES = 2
MAX_PAYLOAD = 64

# Host -> MCU
CMD_PIVOT = 0x10  # 3 x i16 pivot servo angle [mrad]
CMD_ROLLER = 0x11  # 3 x i16 roller output-shaft velocity [mrad/s]
CMD_STOP = 0x12  # no payload: rollers to zero now, pivots hold
CMD_HEARTBEAT = 0x13  # no payload: keeps the firmware watchdog fed
CMD_CLEAR_FAULTS = 0x14  # no payload: clears the latched fault flags
# MCU -> host
TLM_STATE = 0x80  # see TELEMETRY_FORMAT

N_CHANNELS = 3
I16_MAX = 32767
# ack_seq u8, 3 x i32 encoder counts, 3 x i16 roller velocity [mrad/s],
# 3 x i16 pivot echo [mrad], u16 fault flags, u16 rx error count
TELEMETRY_FORMAT = "<B3i3h3hHH"
TELEMETRY_BYTES = struct.calcsize(TELEMETRY_FORMAT)

# Fault flag bits (u16)
FAULT_HEARTBEAT_LOST = 1 << 0  # firmware stopped the rollers: no valid host frame in time
FAULT_ROLLER_OVERCURRENT = 1 << 1  # a roller driver tripped (bits 1..3 = channels 1..3)
FAULT_STOPPED = 1 << 4  # rollers held at zero after CMD_STOP (cleared by the next CMD_ROLLER)
FAULT_BAD_FRAME = 1 << 5  # a frame failed CRC/length since the last CLEAR_FAULTS
FAULT_PIVOT_CLAMPED = 1 << 6  # a pivot command was outside the firmware's travel
FAULT_ENCODER = 1 << 7  # encoder signal lost (bits 7..9 = channels 1..3)

FAULT_NAMES: dict[int, str] = {
    FAULT_HEARTBEAT_LOST: "heartbeat_lost",
    FAULT_ROLLER_OVERCURRENT << 0: "roller1_overcurrent",
    FAULT_ROLLER_OVERCURRENT << 1: "roller2_overcurrent",
    FAULT_ROLLER_OVERCURRENT << 2: "roller3_overcurrent",
    FAULT_STOPPED: "stopped",
    FAULT_BAD_FRAME: "bad_frame",
    FAULT_PIVOT_CLAMPED: "pivot_clamped",
    FAULT_ENCODER << 0: "encoder1_lost",
    FAULT_ENCODER << 1: "encoder2_lost",
    FAULT_ENCODER << 2: "encoder3_lost",
}
# Flags that mean the hardware cannot do what it is told (the others are informational).
FAULT_SEVERE = (
    (FAULT_ROLLER_OVERCURRENT << 0)
    | (FAULT_ROLLER_OVERCURRENT << 1)
    | (FAULT_ROLLER_OVERCURRENT << 2)
    | (FAULT_ENCODER << 0)
    | (FAULT_ENCODER << 1)
    | (FAULT_ENCODER << 2)
)


def crc16_ccitt(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (poly 0x1021, init 0xFFFF); check("123456789") = 0x29B1."""
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def fault_names(flags: int) -> list[str]:
    """Names of the bits set in a fault flag word."""
    return [name for bit, name in FAULT_NAMES.items() if flags & bit]


def encode(frame_type: int, seq: int, payload: bytes = b"") -> bytes:
    """One frame, ready to write to the serial line."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    body = bytes((len(payload), seq & 0xFF, frame_type)) + payload
    return SOF + body + struct.pack("<H", crc16_ccitt(body))


def _saturate_i16(value: float) -> int:
    return max(-I16_MAX, min(I16_MAX, round(value)))


def encode_pivot(seq: int, angles_rad: tuple[float, float, float]) -> bytes:
    """``CMD_PIVOT`` frame: pivot servo angles [rad], sent as milliradians."""
    return encode(CMD_PIVOT, seq, struct.pack("<3h", *(_saturate_i16(a * 1e3) for a in angles_rad)))


def encode_roller(seq: int, velocities_rad_s: tuple[float, float, float]) -> bytes:
    """``CMD_ROLLER`` frame: roller output-shaft velocities [rad/s], sent as mrad/s."""
    payload = struct.pack("<3h", *(_saturate_i16(v * 1e3) for v in velocities_rad_s))
    return encode(CMD_ROLLER, seq, payload)


@dataclass(frozen=True)
class Telemetry:
    """Decoded ``TLM_STATE`` frame."""

    seq: int  # the MCU's own frame counter
    ack_seq: int  # SEQ of the last valid host frame the firmware accepted
    encoder_counts: tuple[int, int, int]
    roller_velocity_rad_s: tuple[float, float, float]
    pivot_echo_rad: tuple[float, float, float]
    fault_flags: int
    rx_errors: int


@dataclass(frozen=True)
class Frame:
    """A frame that passed the CRC check."""

    frame_type: int
    seq: int
    payload: bytes


def decode_telemetry(frame: Frame) -> Telemetry:
    """Telemetry from a ``TLM_STATE`` frame; ``ValueError`` if the payload length is wrong."""
    if frame.frame_type != TLM_STATE or len(frame.payload) != TELEMETRY_BYTES:
        raise ValueError(f"not a telemetry frame (type 0x{frame.frame_type:02x})")
    f = struct.unpack(TELEMETRY_FORMAT, frame.payload)
    return Telemetry(
        seq=frame.seq,
        ack_seq=f[0],
        encoder_counts=(f[1], f[2], f[3]),
        roller_velocity_rad_s=(f[4] * 1e-3, f[5] * 1e-3, f[6] * 1e-3),
        pivot_echo_rad=(f[7] * 1e-3, f[8] * 1e-3, f[9] * 1e-3),
        fault_flags=f[10],
        rx_errors=f[11],
    )


class FrameParser:
    """Incremental frame decoder: feed bytes, get the valid frames; counts the bad ones."""

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.crc_errors = 0
        self.length_errors = 0
        self.dropped_bytes = 0

    def feed(self, data: bytes) -> list[Frame]:
        """Append ``data`` and return every complete valid frame found, in order."""
        self._buffer += data
        frames: list[Frame] = []
        buf = self._buffer
        while True:
            start = buf.find(SOF)
            if start < 0:
                # keep a trailing 0xA5: it may be the first half of the next SOF
                keep = 1 if buf[-1:] == SOF[:1] else 0
                self.dropped_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if start:
                self.dropped_bytes += start
                del buf[:start]
            if len(buf) < HEADER_BYTES:
                break
            length = buf[2]
            if length > MAX_PAYLOAD:
                self.length_errors += 1
                del buf[:1]
                continue
            total = HEADER_BYTES + length + CRC_BYTES
            if len(buf) < total:
                break
            body = bytes(buf[2 : HEADER_BYTES + length])
            (crc,) = struct.unpack_from("<H", buf, HEADER_BYTES + length)
            if crc != crc16_ccitt(body):
                self.crc_errors += 1
                del buf[:1]  # resynchronise on the next SOF
                continue
            frames.append(Frame(frame_type=body[2], seq=body[1], payload=body[3:]))
            del buf[:total]
        return frames
