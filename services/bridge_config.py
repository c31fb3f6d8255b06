"""The bridge's configuration file (TOML): devices, bus IDs, offsets, directions, limits.

Loaded with :mod:`tomllib`; every value is checked and a wrong or incomplete file is refused
with a :class:`ConfigError` that names the field (``joints.proximal_2.id: missing``). The
annotated example is ``deploy/bridge.toml``. Limits default to
:func:`rollerctl.params.limits_of` and may only be tightened, never widened.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from rollerctl.services.drivers.base import JointMap

from rollerctl.actuation_limits import DEFAULT_GRIP_EFFORT_MAX_NM
from rollerctl.exceptions import RollerctlError
from rollerctl.params import FINGERS, JOINT_NAMES, ActuatorLimits, limits_of

__all__ = [
    "XM430_MAX_CURRENT_A",
    "BridgeConfig",
    "ConfigError",
    "DynamixelConfig",
    "JointConfig",
    "McuConfig",
    "load_config",
    "parse_config",
]

XM430_MAX_CURRENT_A = 1193 * 2.69e-3  # Current Limit register maximum [A]


class ConfigError(RollerctlError):
    """A configuration value is missing or wrong; ``field`` is its dotted path."""

    def __init__(self, field: str, detail: str) -> None:
        self.field = field
        self.detail = detail
        super().__init__(f"{field}: {detail}")


@dataclass(frozen=True)
class JointConfig:
    """One joint: where it is on its device, how it maps to the actuator, its limits."""

    name: str
    address: int  # Dynamixel ID (proximal) or microcontroller channel 1..3 (pivot, roller)
    mapping: JointMap
    limits: ActuatorLimits


@dataclass(frozen=True)
class DynamixelConfig:
    """The Dynamixel bus (U2D2) of the proximal joints."""

    port: str
    baudrate: int = 1_000_000
    latency_timer_ms: float = 1.0  # FTDI latency timer set by the udev rule; SDK timeouts
    return_delay_time_us: int = 0  # register 9, unit 2 µs
    bus_watchdog_ms: int = 100  # register 98, unit 20 ms; 0 disables (not recommended)
    torque_constant_nm_per_a: float = 1.78  # XM430-W350 at 12 V: 4.1 N·m / 2.3 A
    current_limit_a: float = XM430_MAX_CURRENT_A
    default_effort_nm: float = 0.3  # grip torque when a command carries effort 0
    reboot_on_hardware_error: bool = False  # True: the bridge reboots a servo in error
    max_consecutive_errors: int = 3  # failed sync reads in a row before the bus is faulted


@dataclass(frozen=True)
class McuConfig:
    """The roller/pivot microcontroller's serial line."""

    port: str
    baudrate: int = 1_000_000
    telemetry_timeout_s: float = 0.1  # no valid telemetry for this long = fault
    roller_counts_per_rev: int = 1200  # encoder counts per roller-motor output turn


@dataclass(frozen=True)
class BridgeConfig:
    """Everything the bridge needs besides the Zenoh flags."""

    dynamixel: DynamixelConfig
    mcu: McuConfig
    joints: dict[str, JointConfig]
    rate_hz: float = 200.0
    cmd_timeout_s: float = 0.05
    recover_interval_s: float = 0.5
    grip_effort_max_nm: float = DEFAULT_GRIP_EFFORT_MAX_NM  # ceiling of any proximal effort
    extra: dict[str, Any] = field(default_factory=dict)

    def joints_of(self, kind: str) -> list[JointConfig]:
        """Joint configs of one kind (``proximal``, ``pivot``, ``roller``), finger order."""
        return [self.joints[f"{kind}_{i}"] for i in FINGERS]


class _Section:
    """Typed access to one TOML table; every error names the full field path."""

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, dict):
            raise ConfigError(path, f"expected a table, got {type(data).__name__}")
        self.data = data
        self.path = path
        self.used: set[str] = set()

    def _field(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def get(self, key: str, kind: type, default: Any = ..., check: Any = None) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise ConfigError(self._field(key), "missing")
            return default
        value = self.data[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise ConfigError(
                self._field(key), f"expected {kind.__name__}, got {type(value).__name__} {value!r}"
            )
        if kind is float and not math.isfinite(value):
            raise ConfigError(self._field(key), f"must be finite, got {value!r}")
        if check is not None:
            problem = check(value)
            if problem:
                raise ConfigError(self._field(key), f"{problem} (got {value!r})")
        return value

    def section(self, key: str) -> _Section:
        self.used.add(key)
        if key not in self.data:
            raise ConfigError(self._field(key), "missing section")
        return _Section(self.data[key], self._field(key))

    def no_unknown(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise ConfigError(self._field(unknown[0]), "unknown field (typo?)")


def _positive(v: float) -> str:
    return "" if v > 0 else "must be > 0"


def _non_negative(v: float) -> str:
    return "" if v >= 0 else "must be >= 0"


def _joint(section: _Section, name: str) -> JointConfig:
    kind = name.rsplit("_", 1)[0]
    default = limits_of(name)
    if kind == "proximal":
        address = section.get("id", int, check=lambda v: "" if 0 <= v <= 252 else "not 0..252")
    else:
        address = section.get("channel", int, check=lambda v: "" if 1 <= v <= 3 else "not 1..3")
    mapping = JointMap(
        zero_offset_rad=section.get("zero_offset_rad", float, 0.0),
        direction=section.get(
            "direction", int, 1, check=lambda v: "" if v in (-1, 1) else "must be 1 or -1"
        ),
        gear_ratio=section.get("gear_ratio", float, 1.0, check=_positive),
    )
    limits = default
    if not default.continuous:
        lower = section.get("lower_rad", float, default.lower_rad)
        upper = section.get("upper_rad", float, default.upper_rad)
        if lower < default.lower_rad - 1e-9:
            raise ConfigError(
                f"{section.path}.lower_rad", f"{lower} is below the hand's {default.lower_rad:.4f}"
            )
        if upper > default.upper_rad + 1e-9:
            raise ConfigError(
                f"{section.path}.upper_rad", f"{upper} is above the hand's {default.upper_rad:.4f}"
            )
        if lower >= upper:
            raise ConfigError(f"{section.path}.upper_rad", f"{upper} is not above {lower}")
        limits = replace(limits, lower_rad=lower, upper_rad=upper)
    velocity = section.get("velocity_rad_s", float, default.velocity_rad_s, check=_positive)
    effort = section.get("effort", float, default.effort, check=_positive)
    if velocity > default.velocity_rad_s + 1e-9:
        raise ConfigError(f"{section.path}.velocity_rad_s", f"above {default.velocity_rad_s:.3f}")
    if effort > default.effort + 1e-9:
        raise ConfigError(f"{section.path}.effort", f"above the actuator's {default.effort:.3f}")
    section.no_unknown()
    return JointConfig(
        name, address, mapping, replace(limits, velocity_rad_s=velocity, effort=effort)
    )


def parse_config(data: dict[str, Any]) -> BridgeConfig:
    """Validate a parsed TOML document; raises :class:`ConfigError` naming the bad field."""
    root = _Section(data, "")
    bridge = root.section("bridge") if "bridge" in data else _Section({}, "bridge")
    rate_hz = bridge.get("rate_hz", float, 200.0, check=_positive)
    cmd_timeout_s = bridge.get("cmd_timeout_s", float, 0.05, check=_positive)
    if cmd_timeout_s > 0.1:
        raise ConfigError("bridge.cmd_timeout_s", "must be <= 0.1 s (stale commands stop rollers)")
    recover_interval_s = bridge.get("recover_interval_s", float, 0.5, check=_positive)
    grip_effort_max_nm = bridge.get(
        "grip_effort_max_nm", float, DEFAULT_GRIP_EFFORT_MAX_NM, check=_positive
    )
    bridge.no_unknown()

    dxl = root.section("dynamixel")
    dynamixel = DynamixelConfig(
        port=dxl.get("port", str, check=lambda v: "" if v else "empty"),
        baudrate=dxl.get("baudrate", int, 1_000_000, check=_positive),
        latency_timer_ms=dxl.get("latency_timer_ms", float, 1.0, check=_positive),
        return_delay_time_us=dxl.get(
            "return_delay_time_us", int, 0, check=lambda v: "" if 0 <= v <= 508 else "not 0..508"
        ),
        bus_watchdog_ms=dxl.get(
            "bus_watchdog_ms", int, 100, check=lambda v: "" if 0 <= v <= 2540 else "not 0..2540"
        ),
        torque_constant_nm_per_a=dxl.get("torque_constant_nm_per_a", float, 1.78, check=_positive),
        current_limit_a=dxl.get(
            "current_limit_a",
            float,
            XM430_MAX_CURRENT_A,
            check=lambda v: "" if 0 < v <= XM430_MAX_CURRENT_A + 1e-9 else "not in (0, 3.21]",
        ),
        default_effort_nm=dxl.get(
            "default_effort_nm",
            float,
            min(0.3, grip_effort_max_nm),
            check=lambda v: (
                ""
                if 0 <= v <= grip_effort_max_nm
                else f"not in [0, bridge.grip_effort_max_nm = {grip_effort_max_nm:g}]"
            ),
        ),
        reboot_on_hardware_error=dxl.get("reboot_on_hardware_error", bool, False),
        max_consecutive_errors=dxl.get(
            "max_consecutive_errors", int, 3, check=lambda v: "" if 1 <= v <= 20 else "not 1..20"
        ),
    )
    dxl.no_unknown()

    mcu_s = root.section("mcu")
    mcu = McuConfig(
        port=mcu_s.get("port", str, check=lambda v: "" if v else "empty"),
        baudrate=mcu_s.get("baudrate", int, 1_000_000, check=_positive),
        telemetry_timeout_s=mcu_s.get("telemetry_timeout_s", float, 0.1, check=_positive),
        roller_counts_per_rev=mcu_s.get("roller_counts_per_rev", int, 1200, check=_positive),
    )
    mcu_s.no_unknown()

    joints_s = root.section("joints")
    joints = {name: _joint(joints_s.section(name), name) for name in JOINT_NAMES}
    joints_s.no_unknown()
    root.no_unknown()
    for kind in ("proximal", "pivot", "roller"):
        seen: dict[int, str] = {}
        for name in JOINT_NAMES:
            if name.startswith(kind):
                address = joints[name].address
                key = "id" if kind == "proximal" else "channel"
                if address in seen:
                    raise ConfigError(
                        f"joints.{name}.{key}", f"{address} already used by {seen[address]}"
                    )
                seen[address] = name
    return BridgeConfig(
        dynamixel=dynamixel,
        mcu=mcu,
        joints=joints,
        rate_hz=rate_hz,
        cmd_timeout_s=cmd_timeout_s,
        recover_interval_s=recover_interval_s,
        grip_effort_max_nm=grip_effort_max_nm,
    )


def load_config(path: str | Path) -> BridgeConfig:
    """Read and validate a bridge TOML file."""
    try:
        text = Path(path).read_bytes()
    except OSError as error:
        raise ConfigError(str(path), f"cannot read: {error.strerror}") from None
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise ConfigError(str(path), f"not valid TOML: {error}") from None
    return parse_config(data)
