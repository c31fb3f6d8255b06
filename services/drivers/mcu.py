"""Pivot servos and roller gearmotors: one microcontroller on a serial line (pyserial).

Speaks the protocol of ``docs/mcu_protocol.md`` through
:mod:`rollerctl.services.drivers.mcu_protocol`.
Per tick :meth:`McuDriver.write` sends ``CMD_PIVOT`` + ``CMD_ROLLER`` (each also feeds the
firmware's heartbeat watchdog; no PIVOT before the firmware has echoed where the pivots
are, so nothing moves at start-up) and :meth:`McuDriver.hold` sends ``CMD_STOP``;
:meth:`McuDriver.read` drains the line without blocking and keeps the newest telemetry. The
firmware streams telemetry on its own (every 5 ms); none for ``telemetry_timeout_s``, a
severe fault flag, or a serial error raises :class:`DeviceFault`. Nothing here blocks the
loop: :meth:`McuDriver.open` does not wait for the first telemetry.
"""

from __future__ import annotations

import math
import time

import serial
from rollerctl.services.bridge_config import JointConfig, McuConfig
from rollerctl.services.drivers import mcu_protocol as proto
from rollerctl.services.drivers.base import (
    DeviceFault,
    Driver,
    JointReading,
    JointTarget,
    open_error,
)

__all__ = ["McuDriver"]


class McuDriver(Driver):
    """Pivots (position) and rollers (velocity) of the three fingers."""

    name = "mcu"

    def __init__(self, config: McuConfig, pivots: list[JointConfig], rollers: list[JointConfig]):
        self.config = config
        self._pivots = {j.name: j for j in pivots}
        self._rollers = {j.name: j for j in rollers}
        self._serial: serial.Serial | None = None
        self._parser = proto.FrameParser()
        self._seq = 0
        # actuator-space pivot targets per channel; None until commanded or echoed by the
        # firmware (no PIVOT frame is sent before all three are known: nothing moves at start)
        self._pivot_rad: list[float | None] = [None, None, None]
        self._telemetry: proto.Telemetry | None = None
        self._telemetry_time = 0.0
        self._opened_time = 0.0
        self._count_zero: list[int] | None = None
        self.frames_sent = 0
        self.telemetry_frames = 0
        self.serial_errors = 0

    @property
    def joints(self) -> tuple[str, ...]:
        """Pivot and roller joint names."""
        return (*self._pivots, *self._rollers)

    @property
    def telemetry(self) -> proto.Telemetry | None:
        """The newest valid telemetry frame."""
        return self._telemetry

    def _fault(self, detail: str) -> DeviceFault:
        return DeviceFault(self.name, detail, self.joints)

    def open(self) -> None:
        """Open the serial line and send CLEAR_FAULTS + STOP (never waits: see :meth:`read`)."""
        self.close()
        try:
            self._serial = serial.Serial(
                self.config.port,
                self.config.baudrate,
                timeout=0,
                write_timeout=0.05,
                exclusive=True,  # one bridge per line
            )
        except (serial.SerialException, OSError, ValueError) as error:
            raise self._fault(open_error(self.config.port, error)) from None
        self._parser = proto.FrameParser()
        self._telemetry = None
        self._opened_time = time.monotonic()
        self._send(proto.encode(proto.CMD_CLEAR_FAULTS, self._next_seq()))
        self._send(proto.encode(proto.CMD_STOP, self._next_seq()))

    def close(self) -> None:
        """Close the serial line (the firmware's heartbeat stops the rollers)."""
        port, self._serial = self._serial, None
        if port is not None:
            try:
                port.close()
            except Exception:
                pass

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def _send(self, frame: bytes) -> None:
        if self._serial is None:
            raise self._fault("port not open")
        try:
            self._serial.write(frame)
        except (serial.SerialException, OSError) as error:
            self.serial_errors += 1
            raise self._fault(f"write failed: {error}") from None
        self.frames_sent += 1

    def write(self, targets: dict[str, JointTarget]) -> None:
        """Send the pivot angles and roller velocities (missing joints: pivots hold, rollers 0)."""
        for name, joint in self._pivots.items():
            target = targets.get(name)
            if target is not None:
                self._pivot_rad[joint.address - 1] = joint.mapping.to_actuator(target.position_rad)
        rollers = [0.0, 0.0, 0.0]
        for name, joint in self._rollers.items():
            target = targets.get(name)
            if target is not None:
                rollers[joint.address - 1] = joint.mapping.to_actuator_rate(target.velocity_rad_s)
        pivots = self._pivot_rad
        if pivots[0] is not None and pivots[1] is not None and pivots[2] is not None:
            self._send(proto.encode_pivot(self._next_seq(), (pivots[0], pivots[1], pivots[2])))
        self._send(proto.encode_roller(self._next_seq(), tuple(rollers)))

    def hold(self) -> None:
        """``CMD_STOP``: rollers to zero now; the pivots keep their last angle."""
        self._send(proto.encode(proto.CMD_STOP, self._next_seq()))

    def _drain(self) -> None:
        if self._serial is None:
            raise self._fault("port not open")
        try:
            waiting = self._serial.in_waiting
            data = self._serial.read(waiting or 1)
        except (serial.SerialException, OSError) as error:
            self.serial_errors += 1
            raise self._fault(f"read failed: {error}") from None
        for frame in self._parser.feed(data):
            if frame.frame_type != proto.TLM_STATE:
                continue
            try:
                self._telemetry = proto.decode_telemetry(frame)
            except ValueError:
                continue
            self._telemetry_time = time.monotonic()
            self.telemetry_frames += 1
            for ch, echo in enumerate(self._telemetry.pivot_echo_rad):
                if self._pivot_rad[ch] is None:  # hold the pivots where the firmware has them
                    self._pivot_rad[ch] = echo

    def read(self) -> dict[str, JointReading]:
        """Joint state from the newest telemetry."""
        self._drain()
        tlm = self._telemetry
        age_s = time.monotonic() - (self._telemetry_time if tlm else self._opened_time)
        if age_s > self.config.telemetry_timeout_s:
            raise self._fault(f"no valid telemetry for {age_s * 1e3:.0f} ms")
        if tlm is None:
            return {}  # just opened: the first telemetry frame is due within 5 ms
        if tlm.fault_flags & proto.FAULT_SEVERE:
            raise self._fault(f"firmware fault {','.join(proto.fault_names(tlm.fault_flags))}")
        if self._count_zero is None:
            self._count_zero = list(tlm.encoder_counts)
        readings: dict[str, JointReading] = {}
        for name, joint in self._pivots.items():
            angle = tlm.pivot_echo_rad[joint.address - 1]
            readings[name] = JointReading(joint.mapping.to_joint(angle), 0.0)
        for name, joint in self._rollers.items():
            ch = joint.address - 1
            turns = (
                tlm.encoder_counts[ch] - self._count_zero[ch]
            ) / self.config.roller_counts_per_rev
            readings[name] = JointReading(
                joint.mapping.to_joint(2.0 * math.pi * turns),
                joint.mapping.to_joint_rate(tlm.roller_velocity_rad_s[ch]),
            )
        return readings

    def counters(self) -> dict[str, float]:
        """Serial and protocol counters."""
        tlm = self._telemetry
        return {
            "mcu_frames_sent": self.frames_sent,
            "mcu_telemetry": self.telemetry_frames,
            "mcu_crc_errors": self._parser.crc_errors,
            "mcu_serial_errors": self.serial_errors,
            "mcu_fault_flags": tlm.fault_flags if tlm else 0,
            "mcu_firmware_rx_errors": tlm.rx_errors if tlm else 0,
        }
