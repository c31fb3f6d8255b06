"""Reference firmware-side codec of the microcontroller protocol (``docs/mcu_protocol.md``).

Written the way the C firmware does it, independently of the host codec in
``services/drivers/mcu_protocol.py``: a byte-at-a-time receive state machine and a
table-driven CRC-16/CCITT-FALSE. Tests run both against each other, so a mistake in one
shows up as a disagreement rather than being copied into both.
"""

from __future__ import annotations

import struct

SOF0, SOF1 = 0xA5, 0x5A
MAX_PAYLOAD = 64

CMD_PIVOT, CMD_ROLLER, CMD_STOP, CMD_HEARTBEAT, CMD_CLEAR_FAULTS = 0x10, 0x11, 0x12, 0x13, 0x14
TLM_STATE = 0x80
HOST_PAYLOAD_LEN = {CMD_PIVOT: 6, CMD_ROLLER: 6, CMD_STOP: 0, CMD_HEARTBEAT: 0, CMD_CLEAR_FAULTS: 0}


def _make_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
        table.append(crc)
    return table


CRC_TABLE = _make_table()


def crc16(data: bytes) -> int:
    """Table-driven CRC-16/CCITT-FALSE, as ``crc16_update()`` in the firmware."""
    crc = 0xFFFF
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ CRC_TABLE[((crc >> 8) ^ b) & 0xFF]
    return crc


class RxStateMachine:
    """Byte-at-a-time receiver: ``push(byte)`` returns (type, seq, payload) or None."""

    WAIT_SOF0, WAIT_SOF1, LEN, SEQ, TYPE, PAYLOAD, CRC_LO, CRC_HI = range(8)

    def __init__(self) -> None:
        self.state = self.WAIT_SOF0
        self.crc_errors = 0
        self.format_errors = 0
        self._len = self._seq = self._type = self._crc_lo = 0
        self._payload = bytearray()

    def push(self, b: int) -> tuple[int, int, bytes] | None:
        """Consume one byte."""
        s = self.state
        if s == self.WAIT_SOF0:
            if b == SOF0:
                self.state = self.WAIT_SOF1
        elif s == self.WAIT_SOF1:
            self.state = (
                self.LEN if b == SOF1 else (self.WAIT_SOF1 if b == SOF0 else self.WAIT_SOF0)
            )
        elif s == self.LEN:
            if b > MAX_PAYLOAD:
                self.format_errors += 1
                self.state = self.WAIT_SOF0
            else:
                self._len, self.state = b, self.SEQ
        elif s == self.SEQ:
            self._seq, self.state = b, self.TYPE
        elif s == self.TYPE:
            self._type = b
            self._payload = bytearray()
            self.state = self.PAYLOAD if self._len else self.CRC_LO
        elif s == self.PAYLOAD:
            self._payload.append(b)
            if len(self._payload) == self._len:
                self.state = self.CRC_LO
        elif s == self.CRC_LO:
            self._crc_lo, self.state = b, self.CRC_HI
        else:  # CRC_HI
            self.state = self.WAIT_SOF0
            body = bytes((self._len, self._seq, self._type)) + bytes(self._payload)
            if (self._crc_lo | (b << 8)) != crc16(body):
                self.crc_errors += 1
                return None
            expected = HOST_PAYLOAD_LEN.get(self._type)
            if expected is None or expected != self._len:
                self.format_errors += 1
                return None
            return self._type, self._seq, bytes(self._payload)
        return None


def build_telemetry(
    seq: int,
    ack_seq: int,
    counts: list[int],
    roller_mrad_s: list[int],
    pivot_mrad: list[int],
    flags: int,
    rx_errors: int,
) -> bytes:
    """A ``TLM_STATE`` frame as the firmware sends it."""
    payload = struct.pack(
        "<B3i3h3hHH",
        ack_seq & 0xFF,
        *counts,
        *roller_mrad_s,
        *pivot_mrad,
        flags & 0xFFFF,
        rx_errors & 0xFFFF,
    )
    body = bytes((len(payload), seq & 0xFF, TLM_STATE)) + payload
    crc = crc16(body)
    return bytes((SOF0, SOF1)) + body + bytes((crc & 0xFF, crc >> 8))
