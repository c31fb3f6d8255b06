"""``rollerctl bridge``: the only process that talks to the motors.

Subscribes ``{p}/cmd/joints``, publishes ``{p}/state/joints`` and ``{p}/status/bridge``, the
same keys and payloads as ``rollerctl sim``. Each tick (default 200 Hz):

1. faulted drivers are re-opened every ``recover_interval_s`` (recovery when the device
   returns);
2. if the newest *accepted* command is fresh (younger than ``cmd_timeout_s``, at most
   0.1 s) and no device is faulted, its targets are clamped to the joint limits and the
   grip ceiling again, position targets slewed at the joints' speed limits
   (:mod:`rollerctl.actuation_limits`), and written; otherwise every driver *holds*:
   rollers to zero velocity, positions at their last target;
3. every healthy driver is read and the joints read are published (a faulted device's
   joints are left out: no stale value is ever published as a measurement).

A command is accepted by the rule the sim follows too
(:class:`rollerctl.command_gate.CommandGate`): complete (all nine joints) and from the
owner of the hand; any other is dropped and counted, and never feeds the watchdog.
A device fault in a tick makes the other devices hold in that same tick. SIGTERM, SIGINT and
every error path end with several stop cycles (``Driver.stop``) before the ports close.
Under systemd (``Type=notify``) the loop sends ``READY=1`` once and ``WATCHDOG=1`` as it runs.

``BridgeLoop`` is the loop without the network (tests drive it with commands directly);
``main`` wraps it in a :class:`rollerctl.transport.Node`.
"""

from __future__ import annotations

import dataclasses
import faulthandler
import logging
import math
import signal
import sys
import time

from rollerctl.services.bridge_config import BridgeConfig, ConfigError, load_config
from rollerctl.services.drivers.base import DeviceFault, Driver, JointReading, JointTarget

from rollerctl.actuation_limits import SlewLimiter, clamp_effort
from rollerctl.arguments import Parser
from rollerctl.command_gate import OWNER_COMPONENT, CommandGate
from rollerctl.fixed_rate import FixedRate
from rollerctl.messages import JointCommand, JointState, Status
from rollerctl.systemd import SystemdNotifier
from rollerctl.transport import Node, add_zenoh_arguments, config_from_args

__all__ = [
    "DEFAULT_CONFIG",
    "LOG_INTERVAL_S",
    "STOP_CYCLES",
    "BridgeLoop",
    "Clamped",
    "RateMeter",
    "build_drivers",
    "clamp_command",
    "main",
    "run",
]

log = logging.getLogger("rollerctl.bridge")
DEFAULT_CONFIG = "/etc/rollerctl/bridge.toml"
STOP_CYCLES = 3  # stop commands sent on exit (one may be lost on a noisy line)
LOG_INTERVAL_S = 2.0  # the same fault is logged at most this often


@dataclasses.dataclass
class Clamped:
    """A command after clamping, with how many values had to be clamped."""

    targets: dict[str, JointTarget]
    clamped: int


def clamp_command(command: JointCommand, config: BridgeConfig) -> Clamped:
    """Clamp every target of ``command`` to the joint limits of ``config``.

    Positions to [lower, upper] (not for rollers), velocities to ±velocity limit, effort
    magnitude to [0, effort limit] and, for a proximal, to ``config.grip_effort_max_nm``.
    Joints not in the configuration are ignored.
    """
    targets: dict[str, JointTarget] = {}
    clamped = 0
    for name, (q, qd, tau) in command.as_dict().items():
        joint = config.joints.get(name)
        if joint is None:
            continue
        lim = joint.limits
        q_c = q if lim.continuous else min(lim.upper_rad, max(lim.lower_rad, q))
        qd_c = min(lim.velocity_rad_s, max(-lim.velocity_rad_s, qd))
        tau_c = min(lim.effort, clamp_effort(name, tau, config.grip_effort_max_nm))
        clamped += (q_c != q) + (qd_c != qd) + (tau_c != abs(tau))
        targets[name] = JointTarget(position_rad=q_c, velocity_rad_s=qd_c, effort=tau_c)
    return Clamped(targets, clamped)


class BridgeLoop:
    """The bridge's per-tick logic over a set of drivers (no network, no sleeping)."""

    def __init__(self, config: BridgeConfig, drivers: list[Driver]) -> None:
        self.config = config
        self.drivers = drivers
        self.faults: dict[str, DeviceFault] = {}
        self._retry_at: dict[str, float] = {}
        self._last_log: dict[str, float] = {}
        self.counters: dict[str, float] = {
            "ticks": 0,
            "commands_applied": 0,
            "stale_holds": 0,
            "clamped_values": 0,
            "faults": 0,
            "recoveries": 0,
        }
        self.gate = CommandGate(config.joints, config.cmd_timeout_s, "bridge")
        self.commanding = False
        self.slew = SlewLimiter(
            (n for n, j in config.joints.items() if not j.limits.continuous),
            {n: j.limits.velocity_rad_s for n, j in config.joints.items()},
        )
        self._measured_rad: dict[str, float] = {}
        self._last_tick_s: float | None = None

    # -- lifecycle

    def open(self, now: float) -> None:
        """Open every driver; a device that is not there is a fault to recover from."""
        for driver in self.drivers:
            self._try_open(driver, now)

    def _try_open(self, driver: Driver, now: float) -> bool:
        try:
            driver.open()
        except DeviceFault as fault:
            self._mark(driver, fault, now)
            return False
        if driver.name in self.faults:
            log.warning("%s recovered", driver.name)
            self.counters["recoveries"] += 1
            del self.faults[driver.name]
        return True

    def _mark(self, driver: Driver, fault: DeviceFault, now: float) -> None:
        if driver.name not in self.faults:
            self.counters["faults"] += 1
        self.faults[driver.name] = fault
        self._retry_at[driver.name] = now + self.config.recover_interval_s
        if now - self._last_log.get(driver.name, -math.inf) >= LOG_INTERVAL_S:
            self._last_log[driver.name] = now
            log.error(
                "fault: %s (holding; retry every %g s)", fault, self.config.recover_interval_s
            )
        driver.stop()
        driver.close()

    def stop(self) -> None:
        """Stop commands to every driver, several times, then close them (never raises)."""
        for _ in range(STOP_CYCLES):
            for driver in self.drivers:
                if driver.name not in self.faults:
                    driver.stop()
        for driver in self.drivers:
            driver.close()

    # -- tick

    def tick(self, command: JointCommand | None, age_s: float, now: float) -> JointState | None:
        """One cycle: recover, write or hold, read. Returns the state to publish (or None)."""
        self.counters["ticks"] += 1
        for driver in self.drivers:
            if driver.name in self.faults and now >= self._retry_at[driver.name]:
                self._try_open(driver, now)
        fresh = command is not None and age_s <= self.config.cmd_timeout_s and not self.faults
        clamped = clamp_command(command, self.config) if fresh and command is not None else None
        dt_s = 0.0 if self._last_tick_s is None else now - self._last_tick_s
        self._last_tick_s = now
        if clamped is not None:
            clamped = self._slewed(clamped, dt_s)
        else:
            self.slew.stop()
        if clamped is not None:
            self.counters["commands_applied"] += 1
            self.counters["clamped_values"] += clamped.clamped
        elif self.commanding:
            self.counters["stale_holds"] += 1
        self.commanding = clamped is not None
        readings: dict[str, JointReading] = {}
        new_fault = False
        for driver in self.drivers:
            if driver.name in self.faults:
                continue
            try:
                if clamped is not None:
                    driver.write({n: t for n, t in clamped.targets.items() if n in driver.joints})
                else:
                    driver.hold()
                readings.update(driver.read())
            except DeviceFault as fault:
                self._mark(driver, fault, now)
                new_fault = True
        if new_fault:  # the other devices hold now, not one tick later
            for driver in self.drivers:
                if driver.name not in self.faults:
                    driver.stop()
            self.commanding = False
        self._measured_rad.update({n: r.position_rad for n, r in readings.items()})
        if not readings:
            return None
        names = [n for n in self.config.joints if n in readings]
        return JointState(
            name=names,
            position=[readings[n].position_rad for n in names],
            velocity=[readings[n].velocity_rad_s for n in names],
            effort=[readings[n].effort for n in names],
        )

    def _slewed(self, clamped: Clamped, dt_s: float) -> Clamped | None:
        """Position targets moved toward the command at the speed limits; None: no reference.

        A joint's first target starts at its measured position; until every position joint
        has been measured once the bridge holds instead.
        """
        self.slew.seed(self._measured_rad)
        if any(n not in self.slew.target_rad for n in self.slew.names):
            return None
        self.slew.command({n: t.position_rad for n, t in clamped.targets.items()})
        self.slew.advance(dt_s)
        targets = {
            n: dataclasses.replace(t, position_rad=self.slew.target_rad.get(n, t.position_rad))
            for n, t in clamped.targets.items()
        }
        return Clamped(targets, clamped.clamped)

    def health(self) -> tuple[str, str]:
        """(state, detail) for the status message."""
        faults = tuple(self.faults.values())  # called from the status thread: one snapshot
        if faults:
            return "fault", "; ".join(str(f) for f in faults) + " — rollers stopped, joints holding"
        if not self.commanding:
            return "ok", "no fresh cmd/joints: rollers stopped, joints holding"
        return "ok", "commanding"


def build_drivers(config: BridgeConfig) -> list[Driver]:
    """The hand's two devices from the configuration."""
    from rollerctl.services.drivers.dynamixel import DynamixelDriver
    from rollerctl.services.drivers.mcu import McuDriver

    return [
        DynamixelDriver(config.dynamixel, config.joints_of("proximal")),
        McuDriver(config.mcu, config.joints_of("pivot"), config.joints_of("roller")),
    ]


class RateMeter:
    """Loop rate over the last status period."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()
        self._n0 = 0
        self.rate_hz = 0.0

    def update(self, ticks: float) -> float:
        """Rate since the previous call [Hz]."""
        now = time.monotonic()
        if now - self._t0 > 0.2:
            self.rate_hz = (ticks - self._n0) / (now - self._t0)
            self._t0, self._n0 = now, ticks
        return self.rate_hz


def run(config: BridgeConfig, node: Node, loop: BridgeLoop) -> int:
    """The bridge's main loop inside an open node; returns the exit code."""
    notifier = SystemdNotifier()
    commands = node.latest(node.keys.cmd_joints, JointCommand, check=loop.gate.check)
    node.watch_alive(OWNER_COMPONENT, loop.gate.on_owner_token)
    state_pub = node.publisher(node.keys.state_joints)
    period_s = 1.0 / config.rate_hz
    exit_code = 0
    tick_ms_mean = window_max_ms = 0.0  # tick work time: running mean, max over 1 s
    window_start = time.monotonic()
    try:
        loop.open(time.monotonic())
        notifier.ready()
        schedule = FixedRate(period_s, sleep=node.stop.wait)
        while not node.stop.is_set():
            now = schedule.wait()
            command, received_s = commands.get_with_time()
            state = loop.tick(command, now - received_s, now)
            if state is not None:
                state_pub.put(state)
            work_ms = (time.monotonic() - now) * 1e3
            tick_ms_mean += 0.02 * (work_ms - tick_ms_mean)
            window_max_ms = max(window_max_ms, work_ms)
            if now - window_start >= 1.0:
                loop.counters["tick_ms_max"] = window_max_ms
                window_max_ms, window_start = 0.0, now
            loop.counters["tick_ms_mean"] = tick_ms_mean
            notifier.kick(now)
            loop.counters["overruns"] = schedule.late  # ticks that started late
    except Exception:  # any bug: stop the motors first, then report and exit non-zero
        log.exception("bridge loop failed; stopping the motors")
        exit_code = 1
    finally:
        notifier.stopping()
        loop.stop()
    return exit_code


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl bridge``."""
    parser = Parser(
        prog="rollerctl bridge",
        description="Hardware bridge: executes cmd/joints on the motors, publishes state/joints.",
    )
    parser.add_argument(
        "--config", default=DEFAULT_CONFIG, help=f"bridge TOML file (default {DEFAULT_CONFIG})"
    )
    parser.add_argument("--rate-hz", type=float, default=None, help="override bridge.rate_hz")
    parser.add_argument("--log-level", default="INFO")
    add_zenoh_arguments(parser)
    args = parser.parse_args(argv)
    faulthandler.register(signal.SIGUSR1)  # `kill -USR1 <pid>` dumps every thread's stack
    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    session_config = config_from_args(args)
    try:
        config = load_config(args.config)
    except ConfigError as error:
        print(f"rollerctl bridge: configuration refused: {error}", file=sys.stderr)
        return 2
    if args.rate_hz is not None:
        if not (math.isfinite(args.rate_hz) and args.rate_hz > 0):
            print("rollerctl bridge: --rate-hz must be > 0", file=sys.stderr)
            return 2
        config = _with_rate(config, args.rate_hz)
    loop = BridgeLoop(config, build_drivers(config))
    meter = RateMeter()

    def status() -> Status:
        state, detail = loop.health()
        counters = dict(loop.counters)
        counters["loop_hz"] = meter.update(counters["ticks"])
        counters["owner_changes"] = loop.gate.owner_changes
        for driver in loop.drivers:
            counters.update(driver.counters())
        return Status(component="bridge", state=state, detail=detail, counters=counters)

    with Node("bridge", session_config, args.prefix, status_provider=status) as node:
        return run(config, node, loop)


def _with_rate(config: BridgeConfig, rate_hz: float) -> BridgeConfig:
    return dataclasses.replace(config, rate_hz=rate_hz)


if __name__ == "__main__":
    raise SystemExit(main())
