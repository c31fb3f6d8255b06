"""The one interface every hardware driver of the bridge implements.

A driver owns some joints (wire names of :data:`rollerctl.params.JOINT_NAMES`) on one
device (a serial bus). The bridge calls, once per tick and from one thread only:

- :meth:`Driver.write` with the clamped targets of its joints, or :meth:`Driver.hold`
  when commands are stale or another device is faulted (rollers to zero velocity,
  positions held at their last target);
- :meth:`Driver.read` for the measured state of its joints.

Any device trouble raises :class:`DeviceFault` (never a bare serial or SDK error). The
bridge then marks the driver faulted, calls :meth:`Driver.close` and later
:meth:`Driver.open` again to recover. :meth:`Driver.stop` is the best-effort last command on
every exit path: it must not raise.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

from rollerctl.exceptions import RollerctlError

__all__ = [
    "DeviceFault",
    "Driver",
    "JointMap",
    "JointReading",
    "JointTarget",
    "finite_or",
    "open_error",
]


class DeviceFault(RollerctlError):
    """A device did not do what it was told; ``device`` names it, ``joints`` are affected."""

    def __init__(self, device: str, detail: str, joints: tuple[str, ...] = ()) -> None:
        self.device = device
        self.detail = detail
        self.joints = joints
        super().__init__(f"{device}: {detail}")


def open_error(port: str, error: Exception) -> str:
    """What a failed open of a serial port says; names another holder of the port.

    The drivers open their ports exclusively (pyserial ``exclusive=True``: an advisory
    ``flock``), so a second bridge, or any program that locks the port, is refused.
    """
    if "exclusively lock" in str(error):
        return (
            f"cannot open {port}: another process holds it (a second `rollerctl bridge`?); "
            f"find it with `fuser {port}`"
        )
    return f"cannot open {port}: {error}"


@dataclass(frozen=True)
class JointTarget:
    """What one joint is told to do (already clamped to its limits by the bridge)."""

    position_rad: float  # proximal/pivot position target; ignored for rollers
    velocity_rad_s: float  # roller velocity target; ignored for position joints
    effort: float  # [N·m] proximal: torque (current) limit = grip force; else ignored


@dataclass(frozen=True)
class JointReading:
    """Measured state of one joint, in joint space (after offsets, directions, ratios)."""

    position_rad: float
    velocity_rad_s: float
    effort: float = 0.0  # [N·m]; 0 when the device does not measure it


@dataclass(frozen=True)
class JointMap:
    """Joint space ↔ actuator space: ``actuator = direction·ratio·joint + zero_offset``."""

    zero_offset_rad: float = 0.0
    direction: int = 1
    gear_ratio: float = 1.0  # actuator turns per joint turn

    def to_actuator(self, joint_rad: float) -> float:
        """Actuator angle [rad] for a joint angle [rad]."""
        return self.direction * self.gear_ratio * joint_rad + self.zero_offset_rad

    def to_actuator_rate(self, joint_rad_s: float) -> float:
        """Actuator rate for a joint rate (no offset)."""
        return self.direction * self.gear_ratio * joint_rad_s

    def to_joint(self, actuator_rad: float) -> float:
        """Joint angle [rad] for an actuator angle [rad]."""
        return (actuator_rad - self.zero_offset_rad) / (self.direction * self.gear_ratio)

    def to_joint_rate(self, actuator_rad_s: float) -> float:
        """Joint rate for an actuator rate."""
        return actuator_rad_s / (self.direction * self.gear_ratio)

    def to_joint_effort(self, actuator_effort: float) -> float:
        """Joint torque for an actuator torque (ideal transmission)."""
        return actuator_effort * self.direction * self.gear_ratio

    def to_actuator_effort(self, joint_effort: float) -> float:
        """Actuator torque magnitude needed for a joint torque magnitude."""
        return abs(joint_effort) / self.gear_ratio


class Driver(abc.ABC):
    """One device and the joints it moves."""

    #: Short device name used in status details and counters (``dynamixel``, ``mcu``).
    name: str = "driver"

    @property
    @abc.abstractmethod
    def joints(self) -> tuple[str, ...]:
        """Wire names of the joints this driver owns."""

    @abc.abstractmethod
    def open(self) -> None:
        """Open the device and configure it; raise :class:`DeviceFault` if it is not there."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the device (idempotent, never raises)."""

    @abc.abstractmethod
    def write(self, targets: dict[str, JointTarget]) -> None:
        """Send the targets of (a subset of) this driver's joints."""

    @abc.abstractmethod
    def hold(self) -> None:
        """Rollers to zero velocity, positions held at their last target (safe state)."""

    @abc.abstractmethod
    def read(self) -> dict[str, JointReading]:
        """Measured state of every joint of this driver."""

    def stop(self) -> None:
        """Best-effort safe state before exit or after a fault: :meth:`hold`, never raises."""
        try:
            self.hold()
        except Exception:  # the last command must not mask the exit path
            pass

    def counters(self) -> dict[str, float]:
        """Driver counters for the status message (errors, retries, ...)."""
        return {}


def finite_or(value: float, fallback: float) -> float:
    """``value`` if finite, else ``fallback`` (a device never gets a NaN)."""
    return value if math.isfinite(value) else fallback
