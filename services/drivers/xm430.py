"""Dynamixel XM430-W350 control table (Protocol 2.0) and unit conversions.

Addresses and units are the ROBOTIS e-Manual's (XM430-W350-T/R, "Control Table"). EEPROM
fields (address < 64, Indirect Address) can only be written with Torque Enable = 0.
"""

from __future__ import annotations

import math

__all__ = [
    "BUS_WATCHDOG",
    "BUS_WATCHDOG_TRIPPED",
    "BUS_WATCHDOG_UNIT_MS",
    "CURRENT_LIMIT",
    "CURRENT_UNIT_A",
    "GOAL_CURRENT",
    "GOAL_POSITION",
    "HARDWARE_ERRORS",
    "HARDWARE_ERROR_STATUS",
    "INDIRECT_ADDRESS_1",
    "INDIRECT_DATA_1",
    "MAX_POSITION_LIMIT",
    "MIN_POSITION_LIMIT",
    "MODEL_NUMBER",
    "MODEL_XM430_W350",
    "OPERATING_MODE",
    "OPERATING_MODE_CURRENT_BASED_POSITION",
    "POSITION_CENTER",
    "PRESENT_CURRENT",
    "PRESENT_POSITION",
    "PRESENT_VELOCITY",
    "PULSES_PER_REV",
    "READ_BLOCK",
    "READ_BYTES",
    "READ_FIELDS",
    "RETURN_DELAY_TIME",
    "TORQUE_ENABLE",
    "VELOCITY_UNIT_RAD_S",
    "WRITE_BLOCK",
    "WRITE_BYTES",
    "WRITE_FIELDS",
    "amps_to_units",
    "hardware_error_names",
    "indirect_addresses",
    "pulse_to_rad",
    "rad_to_pulse",
    "signed",
]

# EEPROM area
MODEL_NUMBER = 0  # 2 bytes; XM430-W350 = 1020
RETURN_DELAY_TIME = 9  # 1 byte, unit 2 µs (default 250 = 500 µs)
OPERATING_MODE = 11  # 1 byte
CURRENT_LIMIT = 38  # 2 bytes, unit 2.69 mA, max 1193
MAX_POSITION_LIMIT = 48  # 4 bytes [pulse]
MIN_POSITION_LIMIT = 52  # 4 bytes [pulse]
INDIRECT_ADDRESS_1 = 168  # 2 bytes each, Indirect Address 1..20 at 168..206
# RAM area
TORQUE_ENABLE = 64
HARDWARE_ERROR_STATUS = 70  # 1 byte, bit field below
BUS_WATCHDOG = 98  # 1 byte, unit 20 ms, 1..127 armed, 0 off, 255 (-1) tripped
GOAL_CURRENT = 102  # 2 bytes signed, unit 2.69 mA
GOAL_POSITION = 116  # 4 bytes signed [pulse]
PRESENT_CURRENT = 126  # 2 bytes signed
PRESENT_VELOCITY = 128  # 4 bytes signed, unit 0.229 rpm
PRESENT_POSITION = 132  # 4 bytes signed [pulse]
INDIRECT_DATA_1 = 224  # 1 byte each, Indirect Data 1..20 at 224..243

MODEL_XM430_W350 = 1020
OPERATING_MODE_CURRENT_BASED_POSITION = 5
BUS_WATCHDOG_UNIT_MS = 20
BUS_WATCHDOG_TRIPPED = 0xFF

CURRENT_UNIT_A = 2.69e-3  # [A] per Goal/Present Current unit
VELOCITY_UNIT_RAD_S = 0.229 * 2.0 * math.pi / 60.0  # [rad/s] per Present Velocity unit
PULSES_PER_REV = 4096
POSITION_CENTER = 2048  # [pulse] actuator angle 0 rad
POSITION_MIN, POSITION_MAX = 0, 4095  # position-mode range (one turn)

HARDWARE_ERRORS = {
    0x01: "input_voltage",
    0x04: "overheating",
    0x08: "motor_encoder",
    0x10: "electrical_shock",
    0x20: "overload",
}

# The bridge's indirect mapping: one contiguous block to write and one to read per tick.
# Write block (6 bytes at INDIRECT_DATA_1): Goal Current (2) + Goal Position (4).
WRITE_FIELDS = ((GOAL_CURRENT, 2), (GOAL_POSITION, 4))
# Read block (12 bytes right after): Hardware Error Status (1) + Bus Watchdog (1) +
# Present Current (2) + Present Velocity (4) + Present Position (4).
READ_FIELDS = (
    (HARDWARE_ERROR_STATUS, 1),
    (BUS_WATCHDOG, 1),
    (PRESENT_CURRENT, 2),
    (PRESENT_VELOCITY, 4),
    (PRESENT_POSITION, 4),
)
WRITE_BYTES = sum(n for _, n in WRITE_FIELDS)
READ_BYTES = sum(n for _, n in READ_FIELDS)
WRITE_BLOCK = INDIRECT_DATA_1
READ_BLOCK = INDIRECT_DATA_1 + WRITE_BYTES


def indirect_addresses() -> list[int]:
    """Target address of Indirect Address 1, 2, ... for the write then the read block."""
    targets: list[int] = []
    for addr, size in WRITE_FIELDS + READ_FIELDS:
        targets += [addr + k for k in range(size)]
    return targets


def rad_to_pulse(angle_rad: float) -> int:
    """Goal Position [pulse] of an actuator angle [rad] (0 rad = 2048)."""
    return POSITION_CENTER + round(angle_rad * PULSES_PER_REV / (2.0 * math.pi))


def pulse_to_rad(pulse: int) -> float:
    """Actuator angle [rad] of a Present Position [pulse]."""
    return (pulse - POSITION_CENTER) * 2.0 * math.pi / PULSES_PER_REV


def amps_to_units(current_a: float) -> int:
    """Goal Current units of a current [A]."""
    return round(current_a / CURRENT_UNIT_A)


def hardware_error_names(status: int) -> list[str]:
    """Names of the Hardware Error Status bits set."""
    return [name for bit, name in HARDWARE_ERRORS.items() if status & bit] or (
        [f"0x{status:02x}"] if status else []
    )


def signed(value: int, size: int) -> int:
    """Two's complement of an unsigned register value of ``size`` bytes."""
    bits = 8 * size
    return value - (1 << bits) if value & (1 << (bits - 1)) else value
