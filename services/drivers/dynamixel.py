"""Proximal joints: Dynamixel XM430-W350 servos on one Protocol 2.0 bus, via dynamixel-sdk.

Per servo at :meth:`DynamixelDriver.open` (torque off first, EEPROM writes need it):
Operating Mode 5 (current-based position: the Goal Current is the grip-force limit),
Return Delay Time 0 (the servo answers at once instead of after 500 µs), Current Limit,
position limits from the joint limits, the indirect mapping of
:mod:`rollerctl.services.drivers.xm430` (one 6-byte write block: Goal Current + Goal Position; one
12-byte read block: Hardware Error Status, Bus Watchdog, Present Current/Velocity/Position), Goal
Position = Present Position, Torque on, Bus Watchdog armed last (so the servo stops by
itself if the bridge goes silent).

Per tick: one GroupSyncWrite (write block, all servos) and one GroupSyncRead (read block,
all servos) — two bus transactions whatever the number of servos. A non-zero Hardware
Error Status, a tripped Bus Watchdog, a serial error, or ``max_consecutive_errors`` failed
sync reads in a row (a servo that does not answer, corrupt replies) raise
:class:`DeviceFault`; a single lost or corrupt reply is counted and that tick measures
nothing (a bus is never perfectly clean; three in a row is 15 ms at 200 Hz).

USB latency: the FTDI chip of the U2D2 buffers for ``latency_timer`` ms (16 by default)
before it sends a USB packet, which caps a read transaction at ~60 Hz. The udev rule in
``deploy/`` sets it to 1 ms; :meth:`open` also tries the sysfs file and logs what it finds.
The SDK's own reply timeout is derived from the configured ``latency_timer_ms``.
"""

from __future__ import annotations

import logging
import os
import select
from pathlib import Path

import dynamixel_sdk
import serial
from dynamixel_sdk import port_handler as sdk_port_handler
from rollerctl.services.bridge_config import DynamixelConfig, JointConfig
from rollerctl.services.drivers import xm430
from rollerctl.services.drivers.base import (
    DeviceFault,
    Driver,
    JointReading,
    JointTarget,
    open_error,
)

__all__ = [
    "COMM_SUCCESS",
    "PROTOCOL_VERSION",
    "READ_WAIT_S",
    "SETUP_ATTEMPTS",
    "DynamixelDriver",
    "usb_latency_timer_path",
]

log = logging.getLogger(__name__)
PROTOCOL_VERSION = 2.0
COMM_SUCCESS = dynamixel_sdk.COMM_SUCCESS
READ_WAIT_S = 0.0005  # [s] longest wait per empty poll of the port
SETUP_ATTEMPTS = 3  # tries of each set-up read/write before the servo is declared absent


def usb_latency_timer_path(port: str) -> Path | None:
    """The sysfs ``latency_timer`` file of a USB serial port (symlinks resolved), if any."""
    tty = Path(os.path.realpath(port)).name
    path = Path("/sys/bus/usb-serial/devices") / tty / "latency_timer"
    return path if path.exists() else None


class _WaitingPortHandler(dynamixel_sdk.PortHandler):
    """The SDK's port, but waiting for bytes in ``select`` instead of spinning a core.

    The SDK polls ``read()`` in a busy loop until a reply or its timeout; on a small robot
    computer that spinning competes with everything else (and, in tests, with the emulator
    that must answer). Waiting up to 0.5 ms per empty poll keeps the latency and frees the CPU.
    """

    def setupPort(self, cflag_baud: int) -> bool:
        """Open the port as the SDK does, but exclusively (``flock``): one bridge per bus."""
        if self.is_open:
            self.closePort()
        self.ser = serial.Serial(
            port=self.port_name,
            baudrate=self.baudrate,
            bytesize=serial.EIGHTBITS,
            timeout=0,
            exclusive=True,
        )
        self.is_open = True
        self.ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def readPort(self, length: int) -> bytes:
        """Read up to ``length`` bytes; when none are there yet, wait ≤ 0.5 ms for some."""
        data = self.ser.read(length)
        if not data:
            select.select([self.ser.fileno()], [], [], READ_WAIT_S)
        return data


class DynamixelDriver(Driver):
    """The proximal joints of the hand on one XM430 bus."""

    name = "dynamixel"

    def __init__(self, config: DynamixelConfig, joints: list[JointConfig]) -> None:
        self.config = config
        self._joints = {j.name: j for j in joints}
        self._ids = {j.name: j.address for j in joints}
        self._port: dynamixel_sdk.PortHandler | None = None
        self._packet: dynamixel_sdk.Protocol2PacketHandler | None = None
        self._sync_write: dynamixel_sdk.GroupSyncWrite | None = None
        self._sync_read: dynamixel_sdk.GroupSyncRead | None = None
        self._goal_pulse: dict[str, int] = {}
        self._goal_current: dict[str, int] = {}
        self._last: dict[str, JointReading] = {}
        self.comm_errors = 0
        self._misses = 0  # consecutive failed sync reads
        self.hardware_errors = 0
        self.transactions = 0
        self.latency_timer_ms: int | None = None
        # The SDK derives every reply timeout from this module global (16 ms by default).
        sdk_port_handler.LATENCY_TIMER = config.latency_timer_ms

    @property
    def joints(self) -> tuple[str, ...]:
        """Proximal joint names."""
        return tuple(self._joints)

    # -- helpers

    def _fault(self, detail: str, names: tuple[str, ...] | None = None) -> DeviceFault:
        return DeviceFault(self.name, detail, names if names is not None else self.joints)

    def _check(self, name: str, what: str, result: int, error: int) -> None:
        assert self._packet is not None
        if result != COMM_SUCCESS:
            self.comm_errors += 1
            raise self._fault(
                f"{name} (id {self._ids[name]}) {what}: {self._packet.getTxRxResult(result)}",
                (name,),
            )
        if error & 0x7F:
            raise self._fault(
                f"{name} (id {self._ids[name]}) {what}: {self._packet.getRxPacketError(error)}",
                (name,),
            )

    def _write(self, name: str, address: int, size: int, value: int) -> None:
        assert self._packet is not None and self._port is not None
        dxl_id = self._ids[name]
        write = {
            1: self._packet.write1ByteTxRx,
            2: self._packet.write2ByteTxRx,
            4: self._packet.write4ByteTxRx,
        }[size]
        for attempt in range(SETUP_ATTEMPTS):  # setup only: a lost reply is retried
            result, error = write(self._port, dxl_id, address, value & ((1 << (8 * size)) - 1))
            if result == COMM_SUCCESS or attempt == SETUP_ATTEMPTS - 1:
                break
        self._check(name, f"write @{address}", result, error)

    def _read(self, name: str, address: int, size: int) -> int:
        assert self._packet is not None and self._port is not None
        read = {
            1: self._packet.read1ByteTxRx,
            2: self._packet.read2ByteTxRx,
            4: self._packet.read4ByteTxRx,
        }[size]
        for attempt in range(SETUP_ATTEMPTS):
            value, result, error = read(self._port, self._ids[name], address)
            if result == COMM_SUCCESS or attempt == SETUP_ATTEMPTS - 1:
                break
        self._check(name, f"read @{address}", result, error)
        return xm430.signed(value, size)

    def _pulse_limits(self, joint: JointConfig) -> tuple[int, int]:
        ends = sorted(
            xm430.rad_to_pulse(joint.mapping.to_actuator(q))
            for q in (joint.limits.lower_rad, joint.limits.upper_rad)
        )
        return max(xm430.POSITION_MIN, ends[0]), min(xm430.POSITION_MAX, ends[1])

    # -- Driver

    def open(self) -> None:
        """Open the port and configure every servo (see the module docstring)."""
        self.close()
        self._misses = 0
        path = usb_latency_timer_path(self.config.port)
        if path is not None:
            try:
                self.latency_timer_ms = int(path.read_text().strip())
                if self.latency_timer_ms > self.config.latency_timer_ms:
                    path.write_text(f"{int(self.config.latency_timer_ms)}\n")
                    self.latency_timer_ms = int(self.config.latency_timer_ms)
            except (OSError, ValueError) as error:
                log.warning(
                    "USB latency timer of %s is %s ms and cannot be set (%s): install the udev "
                    "rule of deploy/ or the loop rate drops to ~60 Hz",
                    self.config.port,
                    self.latency_timer_ms,
                    error,
                )
        port = _WaitingPortHandler(self.config.port)
        try:
            opened = port.openPort() and port.setBaudRate(self.config.baudrate)
        except Exception as error:  # pyserial: SerialException/OSError
            raise self._fault(open_error(self.config.port, error)) from None
        if not opened:
            raise self._fault(f"cannot open {self.config.port} at {self.config.baudrate} baud")
        self._port, self._packet = port, dynamixel_sdk.PacketHandler(PROTOCOL_VERSION)
        try:
            self._configure()
        except DeviceFault:
            self.close()
            raise
        except Exception as error:
            self.close()
            raise self._fault(f"bus error during setup: {error!r}") from None

    def _configure(self) -> None:
        assert self._packet is not None and self._port is not None
        for name, dxl_id in self._ids.items():
            for _ in range(SETUP_ATTEMPTS):
                model, result, error = self._packet.ping(self._port, dxl_id)
                if result == COMM_SUCCESS:
                    break
            self._check(name, "ping", result, error)
            if model != xm430.MODEL_XM430_W350:
                raise self._fault(f"{name} (id {dxl_id}) is model {model}, not XM430-W350", (name,))
            hw_error = self._read(name, xm430.HARDWARE_ERROR_STATUS, 1) & 0xFF
            if hw_error and self.config.reboot_on_hardware_error:
                log.warning("rebooting %s (id %d): hardware error 0x%02x", name, dxl_id, hw_error)
                result, error = self._packet.reboot(self._port, dxl_id)
                self._check(name, "reboot", result, error)
                hw_error = self._read(name, xm430.HARDWARE_ERROR_STATUS, 1) & 0xFF
            if hw_error:
                self.hardware_errors += 1
                raise self._fault(
                    f"{name} (id {dxl_id}) hardware error "
                    f"{','.join(xm430.hardware_error_names(hw_error))}: power-cycle the servo "
                    "(or set reboot_on_hardware_error)",
                    (name,),
                )
            joint = self._joints[name]
            self._write(name, xm430.TORQUE_ENABLE, 1, 0)
            self._write(name, xm430.BUS_WATCHDOG, 1, 0)  # clears a tripped watchdog too
            self._write(name, xm430.OPERATING_MODE, 1, xm430.OPERATING_MODE_CURRENT_BASED_POSITION)
            self._write(name, xm430.RETURN_DELAY_TIME, 1, self.config.return_delay_time_us // 2)
            self._write(
                name, xm430.CURRENT_LIMIT, 2, xm430.amps_to_units(self.config.current_limit_a)
            )
            low, high = self._pulse_limits(joint)
            self._write(name, xm430.MIN_POSITION_LIMIT, 4, low)
            self._write(name, xm430.MAX_POSITION_LIMIT, 4, high)
            for k, target in enumerate(xm430.indirect_addresses()):
                self._write(name, xm430.INDIRECT_ADDRESS_1 + 2 * k, 2, target)
            present = self._read(name, xm430.PRESENT_POSITION, 4)
            self._goal_pulse[name] = min(high, max(low, present))
            self._goal_current[name] = self._effort_to_units(joint, self.config.default_effort_nm)
            self._write(name, xm430.GOAL_CURRENT, 2, self._goal_current[name])
            self._write(name, xm430.GOAL_POSITION, 4, self._goal_pulse[name])
            self._write(name, xm430.TORQUE_ENABLE, 1, 1)
            watchdog = round(self.config.bus_watchdog_ms / xm430.BUS_WATCHDOG_UNIT_MS)
            self._write(name, xm430.BUS_WATCHDOG, 1, min(127, watchdog))
        self._sync_write = dynamixel_sdk.GroupSyncWrite(
            self._port, self._packet, xm430.WRITE_BLOCK, xm430.WRITE_BYTES
        )
        self._sync_read = dynamixel_sdk.GroupSyncRead(
            self._port, self._packet, xm430.READ_BLOCK, xm430.READ_BYTES
        )
        for dxl_id in self._ids.values():
            self._sync_read.addParam(dxl_id)

    def close(self) -> None:
        """Close the port (torque stays on: the servos hold; the bus watchdog backs it up)."""
        port, self._port = self._port, None
        self._sync_write = self._sync_read = None
        if port is not None:
            try:
                port.closePort()
            except Exception:
                pass

    def _effort_to_units(self, joint: JointConfig, effort: float) -> int:
        torque_nm = joint.mapping.to_actuator_effort(effort) or self.config.default_effort_nm
        torque_nm = min(torque_nm, joint.limits.effort)
        current_a = min(
            torque_nm / self.config.torque_constant_nm_per_a, self.config.current_limit_a
        )
        return xm430.amps_to_units(current_a)

    def write(self, targets: dict[str, JointTarget]) -> None:
        """Set goal position and goal current of the given joints, then sync-write all."""
        for name, target in targets.items():
            joint = self._joints.get(name)
            if joint is None:
                continue
            low, high = self._pulse_limits(joint)
            pulse = xm430.rad_to_pulse(joint.mapping.to_actuator(target.position_rad))
            self._goal_pulse[name] = min(high, max(low, pulse))
            self._goal_current[name] = self._effort_to_units(joint, target.effort)
        self._send_goals()

    def hold(self) -> None:
        """Re-send the last goals: the proximal joints keep their position and grip force."""
        self._send_goals()

    def _send_goals(self) -> None:
        if self._port is None or self._sync_write is None:
            raise self._fault("port not open")
        self._sync_write.clearParam()
        for name, dxl_id in self._ids.items():
            current = self._goal_current[name]
            pulse = self._goal_pulse[name]
            data = current.to_bytes(2, "little", signed=True) + pulse.to_bytes(
                4, "little", signed=True
            )
            self._sync_write.addParam(dxl_id, list(data))
        try:
            result = self._sync_write.txPacket()
        except Exception as error:
            self.comm_errors += 1
            raise self._fault(f"sync write failed: {error!r}") from None
        if result != COMM_SUCCESS:
            self.comm_errors += 1
            assert self._packet is not None
            raise self._fault(f"sync write: {self._packet.getTxRxResult(result)}")

    def read(self) -> dict[str, JointReading]:
        """One GroupSyncRead of the read block of every servo."""
        if self._port is None or self._sync_read is None or self._packet is None:
            raise self._fault("port not open")
        replies = self._sync_read.data_dict
        for dxl_id in replies:
            replies[dxl_id] = []
        try:
            result = self._sync_read.txRxPacket()
        except Exception as error:
            self.comm_errors += 1
            raise self._fault(f"sync read failed: {error!r}") from None
        self.transactions += 1
        if result != COMM_SUCCESS:
            self.comm_errors += 1
            # the SDK reads the replies in ID order and gives up at the first bad one
            silent = next(
                (n for n, i in self._ids.items() if len(replies.get(i, [])) != xm430.READ_BYTES),
                None,
            )
            where = f"{silent} (id {self._ids[silent]})" if silent else "a servo"
            self._misses += 1
            if self._misses < self.config.max_consecutive_errors:
                return {}  # one lost or corrupt reply: nothing measured this tick, not a fault
            raise self._fault(
                f"sync read: no valid reply from {where} in {self._misses} consecutive "
                f"reads: {self._packet.getTxRxResult(result)}",
                (silent,) if silent else self.joints,
            )
        self._misses = 0
        readings: dict[str, JointReading] = {}
        for name, dxl_id in self._ids.items():
            joint = self._joints[name]
            get = self._sync_read.getData
            hw_error = get(dxl_id, xm430.READ_BLOCK, 1)
            if hw_error:
                self.hardware_errors += 1
                raise self._fault(
                    f"{name} (id {dxl_id}) hardware error "
                    f"{','.join(xm430.hardware_error_names(hw_error))}",
                    (name,),
                )
            if get(dxl_id, xm430.READ_BLOCK + 1, 1) == xm430.BUS_WATCHDOG_TRIPPED:
                raise self._fault(
                    f"{name} (id {dxl_id}) bus watchdog tripped: goals were refused", (name,)
                )
            current = xm430.signed(get(dxl_id, xm430.READ_BLOCK + 2, 2), 2)
            velocity = xm430.signed(get(dxl_id, xm430.READ_BLOCK + 4, 4), 4)
            position = xm430.signed(get(dxl_id, xm430.READ_BLOCK + 8, 4), 4)
            torque_nm = current * xm430.CURRENT_UNIT_A * self.config.torque_constant_nm_per_a
            readings[name] = JointReading(
                position_rad=joint.mapping.to_joint(xm430.pulse_to_rad(position)),
                velocity_rad_s=joint.mapping.to_joint_rate(velocity * xm430.VELOCITY_UNIT_RAD_S),
                effort=joint.mapping.to_joint_effort(torque_nm),
            )
        self._last = readings
        return readings

    def counters(self) -> dict[str, float]:
        """Bus error counters."""
        return {
            "dxl_comm_errors": self.comm_errors,
            "dxl_hardware_errors": self.hardware_errors,
            "dxl_transactions": self.transactions,
        }
