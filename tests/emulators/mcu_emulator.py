"""Emulated roller/pivot microcontroller on a pty, running the firmware logic of the spec.

Usage: ``python3 tests/emulators/mcu_emulator.py --link /tmp/x/ttyMCU [--heartbeat-timeout 0.1]``.
Prints ``{"ready": true}`` then answers one JSON line per control line on stdin:
``state``, ``vanish``, ``restore``, ``corrupt N`` (next N telemetry frames get a bad CRC),
``mute`` / ``unmute`` (telemetry off/on), ``overcurrent CH``, ``quit``.
Times in replies are ``time.monotonic()`` (CLOCK_MONOTONIC: comparable across processes).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import struct
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import mcu_firmware_codec as fw
from pty_device import PtyDevice

FAULT_HEARTBEAT_LOST, FAULT_OVERCURRENT, FAULT_STOPPED = 1 << 0, 1 << 1, 1 << 4
FAULT_BAD_FRAME, FAULT_PIVOT_CLAMPED = 1 << 5, 1 << 6
PIVOT_TRAVEL_MRAD = 1650  # the servo's mechanical travel, ±94.5°


class Firmware:
    """The firmware's state and its reaction to host frames and to time."""

    def __init__(self, heartbeat_timeout_s: float, counts_per_rev: int) -> None:
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.counts_per_rev = counts_per_rev
        self.rx = fw.RxStateMachine()
        self.pivot_mrad = [0, 0, 0]
        self.roller_cmd_mrad_s = [0, 0, 0]
        self.counts_f = [0.0, 0.0, 0.0]
        self.flags = 0
        self.ack_seq = 0
        self.tx_seq = 0
        self.last_rx = time.monotonic()
        self.frames_rx = 0
        self.by_type: dict[str, int] = {}
        self.last_stop_time: float | None = None  # when rollers last went from moving to zero
        self.heartbeat_trips = 0

    def _set_rollers(self, values: list[int], now: float) -> None:
        if any(self.roller_cmd_mrad_s) and not any(values):
            self.last_stop_time = now
        self.roller_cmd_mrad_s = values

    def on_bytes(self, data: bytes, now: float) -> None:
        """Feed received bytes through the frame receiver and apply valid commands."""
        for b in data:
            frame = self.rx.push(b)
            if frame is None:
                continue
            ftype, seq, payload = frame
            self.frames_rx += 1
            self.by_type[hex(ftype)] = self.by_type.get(hex(ftype), 0) + 1
            self.ack_seq = seq
            self.last_rx = now
            self.flags &= ~FAULT_HEARTBEAT_LOST
            if ftype == fw.CMD_PIVOT:
                values = list(struct.unpack("<3h", payload))
                clamped = [max(-PIVOT_TRAVEL_MRAD, min(PIVOT_TRAVEL_MRAD, v)) for v in values]
                if clamped != values:
                    self.flags |= FAULT_PIVOT_CLAMPED
                self.pivot_mrad = clamped
            elif ftype == fw.CMD_ROLLER:
                values = list(struct.unpack("<3h", payload))
                for ch in range(3):  # a tripped channel stays off
                    if self.flags & (FAULT_OVERCURRENT << ch):
                        values[ch] = 0
                self.flags &= ~FAULT_STOPPED
                self._set_rollers(values, now)
            elif ftype == fw.CMD_STOP:
                self.flags |= FAULT_STOPPED
                self._set_rollers([0, 0, 0], now)
            elif ftype == fw.CMD_CLEAR_FAULTS:
                self.flags &= FAULT_STOPPED
        if self.rx.crc_errors or self.rx.format_errors:
            self.flags |= FAULT_BAD_FRAME

    def tick(self, now: float, dt: float) -> None:
        """Heartbeat watchdog and encoder integration over ``dt`` seconds."""
        if now - self.last_rx > self.heartbeat_timeout_s and not self.flags & FAULT_HEARTBEAT_LOST:
            self.flags |= FAULT_HEARTBEAT_LOST
            self.heartbeat_trips += 1
            self._set_rollers([0, 0, 0], now)
        for ch in range(3):
            self.counts_f[ch] += (
                self.roller_cmd_mrad_s[ch] * 1e-3 * dt * self.counts_per_rev / (2 * math.pi)
            )

    def telemetry(self) -> bytes:
        """The next telemetry frame."""
        self.tx_seq = (self.tx_seq + 1) & 0xFF
        counts = [round(c) for c in self.counts_f]
        return fw.build_telemetry(
            self.tx_seq,
            self.ack_seq,
            counts,
            list(self.roller_cmd_mrad_s),
            list(self.pivot_mrad),
            self.flags,
            self.rx.crc_errors + self.rx.format_errors,
        )

    def state(self) -> dict:
        """Firmware state for the control channel."""
        return {
            "pivot_mrad": self.pivot_mrad,
            "roller_cmd_mrad_s": self.roller_cmd_mrad_s,
            "counts": [round(c) for c in self.counts_f],
            "flags": self.flags,
            "frames_rx": self.frames_rx,
            "by_type": self.by_type,
            "crc_errors": self.rx.crc_errors,
            "format_errors": self.rx.format_errors,
            "last_rx": self.last_rx,
            "last_stop_time": self.last_stop_time,
            "heartbeat_trips": self.heartbeat_trips,
            "now": time.monotonic(),
        }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--link", required=True)
    parser.add_argument("--heartbeat-timeout", type=float, default=0.1)
    parser.add_argument("--telemetry-period", type=float, default=0.005)
    parser.add_argument("--counts-per-rev", type=int, default=1200)
    args = parser.parse_args()

    device = PtyDevice(args.link)
    firmware = Firmware(args.heartbeat_timeout, args.counts_per_rev)
    corrupt_next, muted = 0, False
    stdin_fd = sys.stdin.fileno()
    print(json.dumps({"ready": True, "link": args.link}), flush=True)
    last = next_tlm = time.monotonic()
    while True:
        fds = [stdin_fd] + ([device.master_fd] if device.master_fd is not None else [])
        timeout = max(0.0, next_tlm - time.monotonic())
        readable, _, _ = select.select(fds, [], [], timeout)
        now = time.monotonic()
        if device.master_fd is not None and device.master_fd in readable:
            firmware.on_bytes(device.read(), now)
        if stdin_fd in readable:
            line = sys.stdin.readline()
            if not line:
                return 0
            cmd = line.split()
            reply: dict = {"ok": True}
            if not cmd:
                continue
            if cmd[0] == "quit":
                device.vanish()
                print(json.dumps(reply), flush=True)
                return 0
            if cmd[0] == "vanish":
                device.vanish()
            elif cmd[0] == "restore":
                device.restore()
            elif cmd[0] == "corrupt":
                corrupt_next = int(cmd[1])
            elif cmd[0] in ("mute", "unmute"):
                muted = cmd[0] == "mute"
            elif cmd[0] == "overcurrent":
                ch = int(cmd[1]) - 1
                firmware.flags |= FAULT_OVERCURRENT << ch
                values = list(firmware.roller_cmd_mrad_s)
                values[ch] = 0
                firmware._set_rollers(values, now)
            elif cmd[0] == "state":
                reply = firmware.state()
            else:
                reply = {"ok": False, "error": f"unknown command {cmd[0]!r}"}
            print(json.dumps(reply), flush=True)
        firmware.tick(now, now - last)
        last = now
        if now >= next_tlm:
            next_tlm = now + args.telemetry_period
            frame = firmware.telemetry()
            if corrupt_next > 0:
                corrupt_next -= 1
                frame = frame[:-1] + bytes((frame[-1] ^ 0xFF,))
            if not muted:
                device.write(frame)


if __name__ == "__main__":
    raise SystemExit(main())
