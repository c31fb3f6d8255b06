"""Emulated bus of Dynamixel XM430-W350 servos (Protocol 2.0) on a pty.

Independent of the bridge's driver: the addresses come from the ROBOTIS e-Manual's XM430-W350
control table, the CRC is the bit-by-bit form of the Protocol 2.0 CRC-16 (poly 0x8005).
Implements framing, byte stuffing, PING, READ, WRITE, REBOOT, SYNC READ, SYNC WRITE, the
EEPROM lock while torque is on, indirect addressing (1-20), the Bus Watchdog, Hardware Error
Status with the alert bit, and a first-order current-limited position servo.

Usage: ``python3 tests/emulators/xm430_bus.py --link PATH --ids 1,2,3``; prints
``{"ready": true}`` then one JSON reply per stdin control line: ``state``, ``overload ID``,
``clear ID`` (power-cycle that servo), ``silence ID`` / ``unsilence ID``,
``corrupt N`` (next N status packets get a bad CRC), ``vanish``, ``restore``, ``quit``.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import select
import struct
import sys
import time
from typing import ClassVar

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from pty_device import PtyDevice

# XM430-W350 control table (e-Manual). EEPROM area: < 64 and the indirect addresses.
MODEL_NUMBER, FIRMWARE_VERSION, ID, BAUD_RATE, RETURN_DELAY = 0, 6, 7, 8, 9
OPERATING_MODE, HOMING_OFFSET, CURRENT_LIMIT, VELOCITY_LIMIT = 11, 20, 38, 44
MAX_POSITION_LIMIT, MIN_POSITION_LIMIT, SHUTDOWN = 48, 52, 63
TORQUE_ENABLE, HARDWARE_ERROR_STATUS, BUS_WATCHDOG = 64, 70, 98
GOAL_CURRENT, GOAL_VELOCITY, PROFILE_VELOCITY, GOAL_POSITION = 102, 104, 112, 116
PRESENT_CURRENT, PRESENT_VELOCITY, PRESENT_POSITION, PRESENT_TEMPERATURE = 126, 128, 132, 146
INDIRECT_ADDRESS_1, INDIRECT_DATA_1, N_INDIRECT = 168, 224, 20
TABLE_SIZE = 256
MODEL_XM430_W350 = 1020
HW_OVERLOAD = 0x20
ERR_RESULT, ERR_INSTRUCTION, ERR_CRC, ERR_RANGE, ERR_LENGTH, ERR_LIMIT, ERR_ACCESS = range(1, 8)
ALERT = 0x80
INST_PING, INST_READ, INST_WRITE, INST_REBOOT = 0x01, 0x02, 0x03, 0x08
INST_STATUS, INST_SYNC_READ, INST_SYNC_WRITE = 0x55, 0x82, 0x83
BROADCAST = 0xFE
CURRENT_UNIT_A = 2.69e-3
VELOCITY_UNIT_RAD_S = 0.229 * 2 * math.pi / 60
POSITION_UNIT_RAD = 2 * math.pi / 4096


def crc16(data: bytes) -> int:
    """Protocol 2.0 CRC-16 (CRC-16/BUYPASS: poly 0x8005, init 0, MSB first), bit by bit."""
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def stuff(data: bytes) -> bytes:
    """Insert 0xFD after every FF FF FD in instruction+parameters (the header is added later)."""
    out = bytearray()
    for b in data:
        out.append(b)
        if out[-3:] == b"\xff\xff\xfd":
            out.append(0xFD)
    return bytes(out)


def unstuff(data: bytes) -> bytes:
    """Remove the 0xFD after every FF FF FD."""
    out = bytearray()
    i = 0
    while i < len(data):
        out.append(data[i])
        if out[-3:] == b"\xff\xff\xfd" and i + 1 < len(data) and data[i + 1] == 0xFD:
            i += 1
        i += 1
    return bytes(out)


class Servo:
    """One XM430: control table plus a simple current-limited position servo."""

    RAM_DEFAULTS: ClassVar[dict[int, int]] = {
        BUS_WATCHDOG: 0,
        TORQUE_ENABLE: 0,
        HARDWARE_ERROR_STATUS: 0,
    }

    def __init__(self, dxl_id: int, initial_position: int = 2048) -> None:
        self.table = bytearray(TABLE_SIZE)
        self.set(MODEL_NUMBER, 2, MODEL_XM430_W350)
        self.set(FIRMWARE_VERSION, 1, 48)
        self.set(ID, 1, dxl_id)
        self.set(BAUD_RATE, 1, 1)
        self.set(RETURN_DELAY, 1, 250)
        self.set(OPERATING_MODE, 1, 3)
        self.set(CURRENT_LIMIT, 2, 1193)
        self.set(VELOCITY_LIMIT, 4, 210)
        self.set(MAX_POSITION_LIMIT, 4, 4095)
        self.set(MIN_POSITION_LIMIT, 4, 0)
        self.set(SHUTDOWN, 1, 0x34)  # overload | electrical shock | overheating
        self.set(PRESENT_TEMPERATURE, 1, 30)
        self.position = float(initial_position)  # [pulse]
        self.set(PRESENT_POSITION, 4, initial_position, signed=True)
        self.set(GOAL_POSITION, 4, initial_position, signed=True)
        self.silent = False
        self.last_heard = time.monotonic()
        self.refused_writes: list[str] = []
        self.write_count = {GOAL_POSITION: 0, GOAL_CURRENT: 0}

    @property
    def dxl_id(self) -> int:
        """The servo's ID register."""
        return self.table[ID]

    def get(self, addr: int, size: int, signed: bool = False) -> int:
        """Register value (little-endian)."""
        return int.from_bytes(self.table[addr : addr + size], "little", signed=signed)

    def set(self, addr: int, size: int, value: int, signed: bool = False) -> None:
        """Set a register value (little-endian)."""
        self.table[addr : addr + size] = int(value).to_bytes(size, "little", signed=signed)

    def _resolve(self, addr: int) -> int:
        """Indirect Data n reads/writes the address stored in Indirect Address n."""
        if INDIRECT_DATA_1 <= addr < INDIRECT_DATA_1 + N_INDIRECT:
            return self.get(INDIRECT_ADDRESS_1 + 2 * (addr - INDIRECT_DATA_1), 2)
        return addr

    def read(self, addr: int, length: int) -> tuple[int, bytes]:
        """READ instruction: (error, data), through the indirect mapping."""
        if addr + length > TABLE_SIZE or length == 0:
            return ERR_ACCESS, b""
        return 0, bytes(self.table[self._resolve(a)] for a in range(addr, addr + length))

    @staticmethod
    def _is_eeprom(addr: int) -> bool:
        return addr < TORQUE_ENABLE or INDIRECT_ADDRESS_1 <= addr < INDIRECT_DATA_1

    def write(self, addr: int, data: bytes) -> int:
        """Apply a write as the firmware does; returns the status error code."""
        if addr + len(data) > TABLE_SIZE:
            return ERR_ACCESS
        targets = [self._resolve(a) for a in range(addr, addr + len(data))]
        if self.get(TORQUE_ENABLE, 1) and any(self._is_eeprom(t) for t in targets):
            self.refused_writes.append(f"eeprom@{addr} with torque on")
            return ERR_ACCESS
        staged = bytearray(self.table)
        for t, b in zip(targets, data, strict=True):
            staged[t] = b
        value = lambda a, n, s=False: int.from_bytes(staged[a : a + n], "little", signed=s)  # noqa: E731
        touched = set(targets)
        if GOAL_POSITION in touched or GOAL_CURRENT in touched:
            if self.get(BUS_WATCHDOG, 1) == 0xFF:
                self.refused_writes.append("goal while bus watchdog tripped")
                return ERR_RANGE
            if self.get(HARDWARE_ERROR_STATUS, 1):
                self.refused_writes.append("goal while hardware error")
                return ERR_RESULT
        if GOAL_POSITION in touched:
            goal = value(GOAL_POSITION, 4, True)
            lo, hi = self.get(MIN_POSITION_LIMIT, 4, True), self.get(MAX_POSITION_LIMIT, 4, True)
            if not lo <= goal <= hi:
                self.refused_writes.append(f"goal position {goal} outside [{lo}, {hi}]")
                return ERR_LIMIT
            self.write_count[GOAL_POSITION] += 1
        if GOAL_CURRENT in touched:
            current = value(GOAL_CURRENT, 2, True)
            limit = self.get(CURRENT_LIMIT, 2)
            if abs(current) > limit:
                self.refused_writes.append(f"goal current {current} beyond {limit}")
                return ERR_LIMIT
            self.write_count[GOAL_CURRENT] += 1
        if BUS_WATCHDOG in touched and self.get(BUS_WATCHDOG, 1) == 0xFF and staged[BUS_WATCHDOG]:
            return ERR_RANGE  # a tripped watchdog must be cleared with 0 first
        self.table[:] = staged
        return 0

    def reboot(self) -> None:
        """REBOOT instruction (or a power cycle): RAM back to defaults."""
        for addr, value in self.RAM_DEFAULTS.items():
            self.set(addr, 1, value)

    def step(self, dt: float, now: float) -> None:
        """Bus watchdog and servo dynamics over ``dt`` seconds."""
        watchdog = self.get(BUS_WATCHDOG, 1)
        if 0 < watchdog < 0x80 and self.get(TORQUE_ENABLE, 1):
            if now - self.last_heard > watchdog * 0.020:
                self.set(BUS_WATCHDOG, 1, 0xFF)
                self.set(GOAL_POSITION, 4, round(self.position), signed=True)
        current_a = 0.0
        velocity = 0.0
        if self.get(TORQUE_ENABLE, 1) and not self.get(HARDWARE_ERROR_STATUS, 1):
            goal = self.get(GOAL_POSITION, 4, True)
            limit_a = abs(self.get(GOAL_CURRENT, 2, True)) * CURRENT_UNIT_A
            error = goal - self.position
            current_a = max(-limit_a, min(limit_a, 0.004 * error))  # P gain [A/pulse]
            vmax = self.get(VELOCITY_LIMIT, 4) * VELOCITY_UNIT_RAD_S / POSITION_UNIT_RAD
            velocity = max(-vmax, min(vmax, error / 0.02)) if limit_a > 0 else 0.0
            step = velocity * dt
            if abs(step) > abs(error):
                step = error
            self.position += step
        self.set(PRESENT_POSITION, 4, round(self.position), signed=True)
        self.set(
            PRESENT_VELOCITY,
            4,
            round(velocity * POSITION_UNIT_RAD / VELOCITY_UNIT_RAD_S),
            signed=True,
        )
        self.set(PRESENT_CURRENT, 2, round(current_a / CURRENT_UNIT_A), signed=True)

    def state(self) -> dict:
        """Register summary for the control channel."""
        return {
            "id": self.dxl_id,
            "operating_mode": self.get(OPERATING_MODE, 1),
            "torque_enable": self.get(TORQUE_ENABLE, 1),
            "return_delay": self.get(RETURN_DELAY, 1),
            "bus_watchdog": self.get(BUS_WATCHDOG, 1),
            "hardware_error": self.get(HARDWARE_ERROR_STATUS, 1),
            "goal_current": self.get(GOAL_CURRENT, 2, True),
            "goal_position": self.get(GOAL_POSITION, 4, True),
            "present_position": self.get(PRESENT_POSITION, 4, True),
            "present_current": self.get(PRESENT_CURRENT, 2, True),
            "current_limit": self.get(CURRENT_LIMIT, 2),
            "indirect_address": [
                self.get(INDIRECT_ADDRESS_1 + 2 * k, 2) for k in range(N_INDIRECT)
            ],
            "refused_writes": self.refused_writes[-20:],
            "n_refused": len(self.refused_writes),
            "write_count": {str(k): v for k, v in self.write_count.items()},
            "silent": self.silent,
        }


class Bus:
    """Instruction-packet parser and dispatcher for a set of servos sharing the line."""

    def __init__(self, servos: dict[int, Servo], device: PtyDevice) -> None:
        self.servos = servos
        self.device = device
        self.buffer = bytearray()
        self.corrupt_next = 0
        self.crc_errors = 0
        self.packets = 0
        self.by_instruction: dict[str, int] = {}
        self.trace: collections.deque[str] = collections.deque(maxlen=40)

    def status(self, dxl_id: int, error: int, params: bytes = b"") -> None:
        """Send a status packet (alert bit set while a hardware error is latched)."""
        servo = self.servos[dxl_id]
        if servo.get(HARDWARE_ERROR_STATUS, 1):
            error |= ALERT
        body = stuff(bytes((INST_STATUS, error)) + params)
        packet = (
            bytearray(b"\xff\xff\xfd\x00")
            + bytes((dxl_id,))
            + struct.pack("<H", len(body) + 2)
            + body
        )
        crc = crc16(bytes(packet))
        if self.corrupt_next > 0:
            self.corrupt_next -= 1
            crc ^= 0x5A5A
        packet += struct.pack("<H", crc)
        self.device.write(bytes(packet))

    def feed(self, data: bytes, now: float) -> None:
        """Parse instruction packets out of the received bytes."""
        self.buffer += data
        buf = self.buffer
        while True:
            start = buf.find(b"\xff\xff\xfd\x00")
            if start < 0:
                del buf[: max(0, len(buf) - 3)]
                return
            del buf[:start]
            if len(buf) < 7:
                return
            length = struct.unpack_from("<H", buf, 5)[0]
            total = 7 + length
            if len(buf) < total:
                return
            packet = bytes(buf[:total])
            if crc16(packet[:-2]) != struct.unpack_from("<H", packet, total - 2)[0]:
                self.crc_errors += 1
                del buf[:1]
                continue
            del buf[:total]
            self.packets += 1
            self.dispatch(packet[4], unstuff(packet[7:-2]), now)

    def dispatch(self, dxl_id: int, body: bytes, now: float) -> None:
        """Execute one instruction packet."""
        inst, params = body[0], body[1:]
        self.by_instruction[hex(inst)] = self.by_instruction.get(hex(inst), 0) + 1
        live = {i: s for i, s in self.servos.items() if not s.silent}
        for servo in live.values():
            if dxl_id in (servo.dxl_id, BROADCAST):
                servo.last_heard = now
        self.trace.append(f"{now:.4f} id={dxl_id} inst={inst:#x} {params.hex()}")
        if inst == INST_SYNC_WRITE:
            addr, size = struct.unpack_from("<HH", params)
            for off in range(4, len(params), size + 1):
                target = params[off]
                if target in live:
                    live[target].last_heard = now
                    live[target].write(addr, params[off + 1 : off + 1 + size])
            return
        if inst == INST_SYNC_READ:
            addr, size = struct.unpack_from("<HH", params)
            for target in params[4:]:
                if target in live:
                    live[target].last_heard = now
                    error, data = live[target].read(addr, size)
                    self.status(target, error, data)
            return
        if dxl_id == BROADCAST:
            if inst == INST_PING:
                for target in live:
                    self.status(target, 0, struct.pack("<HB", MODEL_XM430_W350, 48))
            return
        servo = live.get(dxl_id)
        if servo is None:
            return
        if inst == INST_PING:
            self.status(dxl_id, 0, struct.pack("<HB", MODEL_XM430_W350, 48))
        elif inst == INST_READ:
            addr, size = struct.unpack_from("<HH", params)
            error, data = servo.read(addr, size)
            self.status(dxl_id, error, data)
        elif inst == INST_WRITE:
            addr = struct.unpack_from("<H", params)[0]
            self.status(dxl_id, servo.write(addr, params[2:]))
        elif inst == INST_REBOOT:
            self.status(dxl_id, 0)
            servo.reboot()
        else:
            self.status(dxl_id, ERR_INSTRUCTION)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--link", required=True)
    parser.add_argument("--ids", default="1,2,3")
    parser.add_argument("--period", type=float, default=0.002, help="physics step [s]")
    args = parser.parse_args()
    device = PtyDevice(args.link)
    servos = {int(i): Servo(int(i)) for i in args.ids.split(",")}
    bus = Bus(servos, device)
    stdin_fd = sys.stdin.fileno()
    print(json.dumps({"ready": True, "link": args.link}), flush=True)
    last = last_loop = time.monotonic()
    while True:
        fds = [stdin_fd] + ([device.master_fd] if device.master_fd is not None else [])
        readable, _, _ = select.select(fds, [], [], args.period)
        now = time.monotonic()
        if now - last_loop > 0.01:
            bus.trace.append(f"{now:.4f} loop gap {1e3 * (now - last_loop):.1f} ms")
        last_loop = now
        if device.master_fd is not None and device.master_fd in readable:
            bus.feed(device.read(), now)
        if stdin_fd in readable:
            line = sys.stdin.readline()
            if not line:
                return 0
            cmd = line.split()
            if not cmd:
                continue
            reply: dict = {"ok": True}
            target = servos.get(int(cmd[1])) if len(cmd) > 1 and cmd[0] != "corrupt" else None
            if cmd[0] == "quit":
                device.vanish()
                print(json.dumps(reply), flush=True)
                return 0
            if cmd[0] == "state":
                reply = {
                    "servos": {str(i): s.state() for i, s in servos.items()},
                    "crc_errors": bus.crc_errors,
                    "packets": bus.packets,
                    "by_instruction": bus.by_instruction,
                    "trace": list(bus.trace),
                    "now": now,
                }
            elif cmd[0] == "overload" and target:
                target.set(HARDWARE_ERROR_STATUS, 1, HW_OVERLOAD)
                target.set(TORQUE_ENABLE, 1, 0)  # Shutdown bit 5 set: torque off
            elif cmd[0] == "clear" and target:
                target.reboot()
            elif cmd[0] in ("silence", "unsilence") and target:
                target.silent = cmd[0] == "silence"
            elif cmd[0] == "corrupt":
                bus.corrupt_next = int(cmd[1])
            elif cmd[0] == "vanish":
                device.vanish()
                bus.buffer.clear()
            elif cmd[0] == "restore":
                device.restore()
            else:
                reply = {"ok": False, "error": f"bad command {line.strip()!r}"}
            print(json.dumps(reply), flush=True)
        dt = now - last
        if dt >= args.period:
            for servo in servos.values():
                servo.step(dt, now)
            last = now


if __name__ == "__main__":
    raise SystemExit(main())
