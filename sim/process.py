"""``rollerctl sim``: the headless PyBullet stand-in for the bridge, over Zenoh.

Same keys and payloads as the bridge (``DESIGN.md``): subscribes ``{p}/cmd/joints``,
publishes ``{p}/state/joints`` (default 500 Hz) and the ground truth ``{p}/sim/object``
(default 200 Hz, ``source="sim"``, pose and twist of the object's centre in G, which is
PyBullet's world frame), ``{p}/status/sim`` at 2 Hz and the liveliness token
``{p}/alive/sim``. The token appears (and the status says ``ready``) only once the grasp has
settled.

Clocks: physics steps at 1 kHz of *sim* time, paced so that sim time runs ``--speed`` times
as fast as the wall clock (if the machine cannot keep up, the sim slows down rather than
taking bigger steps; the status reports the achieved real-time factor). Publication rates
and the 0.1 s command watchdog are wall-clock, as on the bridge; every ``stamp`` is
``time.time()`` at publication, as on the bridge.

Commands: proximal joints take ``position`` (target [rad]), ``velocity`` (feed-forward
[rad/s]) and ``effort`` (force limit [N·m]: this is the grasp force; 0 means limp);
pivots take ``position`` and ``velocity``; rollers take ``velocity``. The bridge's rule
(:class:`rollerctl.command_gate.CommandGate`): only a complete command (all nine joints)
from the owner of the hand is executed and feeds the watchdog; a partial, empty, anonymous
or foreign one is dropped and counted. Values are clipped to the joint limits, the
proximal efforts to ``--grip-effort-max``, and position targets follow at the joints'
speed limits (:mod:`rollerctl.actuation_limits`). A payload that does not decode or
validate is dropped and counted (``rejected_<reason>`` in the status counters). No accepted
command for 0.1 s: the rollers stop and the joints hold their present positions, keeping
the grasp force. SIGTERM/SIGINT: rollers stopped, a last state published, token dropped,
exit 0.
"""

from __future__ import annotations

import argparse
import logging
import math
import queue
import sys
import threading
import time
from pathlib import Path

import numpy as np
from rollerctl.sim.scene import (
    COMMAND_TIMEOUT_S,
    DEFAULT_SQUEEZE_EFFORT,
    JointTargets,
    ObjectSpec,
    Scene,
)

from rollerctl.actuation_limits import DEFAULT_GRIP_EFFORT_MAX_NM
from rollerctl.arguments import Parser, finite_float, output_dir
from rollerctl.command_gate import OWNER_COMPONENT, CommandGate
from rollerctl.configurations import MODES, nominal_grasp
from rollerctl.control.drawin import resting_centre
from rollerctl.control.lifecycle import PICKUP_CONFIGURATION, open_pose
from rollerctl.exceptions import NoDisplay, RollerctlError, UsageError, ValidationError
from rollerctl.messages import JointCommand, JointState, ObjectState, Status
from rollerctl.model import HandModel
from rollerctl.params import JOINT_NAMES, NOMINAL_SPHERE
from rollerctl.ratelimit import RateLimitedLog
from rollerctl.systemd import SystemdNotifier
from rollerctl.transport import Node, add_zenoh_arguments, config_from_args

__all__ = [
    "COMPONENT",
    "MAX_CATCH_UP_STEPS",
    "SimLoop",
    "build_parser",
    "main",
    "targets_from_command",
]

log = logging.getLogger("rollerctl.sim")

COMPONENT = "sim"
MAX_CATCH_UP_STEPS = 200  # [steps] beyond this lag (a 0.2 s stall) the sim gives up real time


def build_parser() -> argparse.ArgumentParser:
    """The ``rollerctl sim`` argument parser."""
    parser = Parser(prog="rollerctl sim", description=__doc__.split("\n")[0])
    parser.add_argument("--object", choices=["sphere"], default="sphere", help="object shape")
    parser.add_argument(
        "--radius", type=float, default=NOMINAL_SPHERE.radius, help="sphere radius [m]"
    )
    parser.add_argument("--mass", type=float, default=NOMINAL_SPHERE.mass_kg, help="mass [kg]")
    parser.add_argument(
        "--friction",
        type=float,
        default=NOMINAL_SPHERE.friction,
        help="object-neoprene Coulomb friction coefficient",
    )
    parser.add_argument("--mode", choices=MODES, default="VVV", help="initial configuration")
    parser.add_argument(
        "--start",
        choices=["grasp", "open"],
        default="grasp",
        help="'grasp': the object in --mode's nominal grasp; 'open': the hand open, the object "
        "on a stand (the controller, started with --start open, takes it: rollerctl grasp)",
    )
    parser.add_argument(
        "--object-at",
        type=finite_float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        default=None,
        help="with --start open: the object's centre on its stand [m] (default: --mode's "
        "nominal grasp centre)",
    )
    parser.add_argument(
        "--object-on-table",
        type=finite_float,
        nargs=2,
        metavar=("X", "Y"),
        default=None,
        help="with --start open: the object on a table at X Y [m] instead of a stand, lower "
        "than any grasp holds it (the H rollers of fingers 1 and 2 meet it 20° above its "
        "centre; the hand open in HHH): the controller picks it up (rollerctl pickup)",
    )
    parser.add_argument(
        "--effort",
        type=float,
        default=DEFAULT_SQUEEZE_EFFORT,
        help="proximal force limit of the initial grasp [N·m]",
    )
    parser.add_argument(
        "--grip-effort-max",
        type=float,
        default=DEFAULT_GRIP_EFFORT_MAX_NM,
        help="ceiling of any commanded proximal effort [N·m], whatever cmd/joints says "
        f"(default {DEFAULT_GRIP_EFFORT_MAX_NM})",
    )
    parser.add_argument(
        "--speed", type=float, default=1.0, help="sim time per wall time (faster than real time)"
    )
    parser.add_argument(
        "--state-rate", type=float, default=500.0, help="state/joints rate [Hz, wall]"
    )
    parser.add_argument("--object-rate", type=float, default=200.0, help="sim/object rate [Hz]")
    parser.add_argument("--gui", action="store_true", help="PyBullet GUI instead of DIRECT")
    parser.add_argument(
        "--snapshot", type=output_dir, default=None, metavar="DIR", help="PNG frames"
    )
    parser.add_argument(
        "--snapshot-period", type=float, default=0.5, help="sim seconds between PNG frames"
    )
    parser.add_argument("--log-level", default="INFO", help="logging level")
    add_zenoh_arguments(parser)
    return parser


class _SnapshotWriter:
    """Renders on the caller's thread (PyBullet is not thread-safe), encodes/writes on its own."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        directory.mkdir(parents=True, exist_ok=True)
        self.written = 0
        self.dropped = 0
        self._queue: queue.Queue = queue.Queue(maxsize=4)
        self._thread = threading.Thread(target=self._run, name="sim-snapshots", daemon=True)
        self._thread.start()

    def submit(self, scene: Scene, index: int) -> None:
        from rollerctl.sim.snapshot import render_scene

        try:
            self._queue.put_nowait((self.directory / f"frame_{index:06d}.png", render_scene(scene)))
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        from rollerctl.sim.snapshot import write_png

        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                write_png(*item)
                self.written += 1
            except OSError as error:
                log.warning("snapshot not written: %s", error)

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join(timeout=1.0)


def targets_from_command(cmd: JointCommand) -> JointTargets:
    """Map a wire command to scene targets: which fields each joint kind uses."""
    targets = JointTargets()
    for name, position, velocity, effort in zip(
        cmd.name, cmd.position, cmd.velocity, cmd.effort, strict=True
    ):
        if name.startswith("roller"):
            targets.velocity_rad_s[name] = velocity
            continue
        targets.position_rad[name] = position
        targets.velocity_rad_s[name] = velocity
        if name.startswith("proximal"):
            targets.effort[name] = effort
    return targets


class SimLoop:
    """The paced physics loop with its publications; counters feed ``status/sim``."""

    def __init__(self, scene: Scene, args: argparse.Namespace) -> None:
        self.scene = scene
        self.args = args
        self.speed = float(args.speed)
        self.node: Node | None = None
        self.steps = 0
        self.lag_resets = 0
        self.cmd_applied = 0
        self.published = {"state_joints": 0, "sim_object": 0}
        self._window = (time.monotonic(), 0, scene.time_s, dict(self.published))
        self._rates = {"steps_per_s": 0.0, "real_time_factor": 0.0}
        self._rates.update({f"{k}_hz": 0.0 for k in self.published})
        self.snapshots = _SnapshotWriter(args.snapshot) if args.snapshot else None
        self._cmd_age_s = math.inf
        self.unpublishable: dict[str, int] = {}  # states beyond the protocol's bounds
        self.errors_log = RateLimitedLog(log, interval_s=1.0)
        self.gate = CommandGate(JOINT_NAMES, COMMAND_TIMEOUT_S, COMPONENT)

    # -- status (called from the node's status thread)
    def status(self) -> Status:
        """The ``status/sim`` message: rates over the last period, counters, "ready"."""
        now = time.monotonic()
        t0, steps0, sim0, pub0 = self._window
        dt = now - t0
        if dt > 0.2:
            self._rates["steps_per_s"] = (self.steps - steps0) / dt
            self._rates["real_time_factor"] = (self.scene.time_s - sim0) / dt
            for k, n in self.published.items():
                self._rates[f"{k}_hz"] = (n - pub0[k]) / dt
            self._window = (now, self.steps, self.scene.time_s, dict(self.published))
        rtf = self._rates["real_time_factor"]
        state = "ok" if rtf == 0.0 or rtf > 0.8 * self.speed else "degraded"
        counters = {
            "sim_time_s": round(self.scene.time_s, 4),
            "physics_steps": float(self.steps),
            "speed": self.speed,
            "lag_resets": float(self.lag_resets),
            "cmd_applied": float(self.cmd_applied),
            "owner_changes": float(self.gate.owner_changes),
            "cmd_age_s": round(min(self._cmd_age_s, 1e9), 4),
            "holding": float(self.scene.held),
            "fingers_in_grasp": float(len(self.scene.fingers_in_grasp)),
            **{k: round(v, 2) for k, v in self._rates.items()},
        }
        counters.update({f"unpublishable_{k}": float(v) for k, v in self.unpublishable.items()})
        if self.unpublishable:
            state = "degraded"
        if self.snapshots is not None:
            counters["snapshots"] = float(self.snapshots.written)
        return Status(component=COMPONENT, state=state, detail="ready", counters=counters)

    # -- messages
    def joint_state(self) -> JointState:
        """The ``state/joints`` message now."""
        s = self.scene.joint_state()
        return JointState(
            name=list(JOINT_NAMES),
            position=s.position_rad.tolist(),
            velocity=s.velocity_rad_s.tolist(),
            effort=s.effort.tolist(),
            stamp=time.time(),
        )

    def object_state(self) -> ObjectState:
        """The ``sim/object`` ground-truth message now."""
        o = self.scene.object_state()
        return ObjectState(
            position=o.position_m.tolist(),
            orientation=o.orientation_xyzw.tolist(),
            linear=o.linear_m_s.tolist(),
            angular=o.angular_rad_s.tolist(),
            source="sim",
            stamp=time.time(),
        )

    # -- loop
    def run(self, node: Node) -> None:
        """Step, command, publish and snapshot until ``node.stop`` is set, then shut down."""
        self.node = node
        scene, dt = self.scene, self.scene.timestep_s
        state_pub = node.publisher(node.keys.state_joints)
        object_pub = node.publisher(node.keys.sim_object)
        cmd = node.latest(node.keys.cmd_joints, JointCommand, check=self.gate.check)
        node.watch_alive(OWNER_COMPONENT, self.gate.on_owner_token)
        state_period = 1.0 / self.args.state_rate
        object_period = 1.0 / self.args.object_rate
        snapshot_period = self.args.snapshot_period
        seen = 0
        t0 = time.monotonic()
        sim0 = 0  # steps since t0
        next_state = next_object = t0
        next_snapshot = scene.time_s
        snapshot_index = 0
        notifier = SystemdNotifier()
        notifier.ready()
        while not node.stop.is_set():
            now = time.monotonic()
            notifier.kick(now)
            due = int((now - t0) * self.speed / dt) - sim0
            if due > MAX_CATCH_UP_STEPS:
                self.lag_resets += 1
                t0 = now - sim0 * dt / self.speed
                due = 1
            if cmd.received != seen:
                msg, received_s = cmd.get_with_time()
                seen = cmd.received
                if msg is not None:
                    scene.command(targets_from_command(msg), received_s)
                    self.cmd_applied += 1
            if due > 0:
                self._cmd_age_s = now - scene.last_command_s
                scene.enforce_watchdog(now)
                scene.step(due)
                sim0 += due
                self.steps += due
            if now >= next_state:
                self._publish(state_pub, self.joint_state, "state_joints")
                next_state = max(next_state + state_period, now - state_period)
            if now >= next_object:
                self._publish(object_pub, self.object_state, "sim_object")
                next_object = max(next_object + object_period, now - object_period)
            if self.snapshots is not None and scene.time_s >= next_snapshot:
                snapshot_index += 1
                self.snapshots.submit(scene, snapshot_index)
                next_snapshot += snapshot_period
            wake = min(t0 + (sim0 + 1) * dt / self.speed, next_state, next_object)
            delay = wake - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        notifier.stopping()
        self.shutdown(state_pub)

    def _publish(self, pub, make, key: str) -> None:
        """Publish ``make()``; a state the wire protocol cannot carry is counted, not fatal.

        A ball flung off the hand (a physics event: the grasp lost) moves faster or farther
        than the protocol's bounds; the sim goes on, says so in ``status/sim`` and the log.
        """
        try:
            msg = make()
        except ValidationError as error:
            self.unpublishable[key] = self.unpublishable.get(key, 0) + 1
            self.errors_log.warning(key, "%s not published: %s", key, error)
            return
        pub.put(msg)
        self.published[key] += 1

    def shutdown(self, state_pub) -> None:
        """Stop the rollers, let them spin down, publish a last joint state."""
        self.scene.hold()
        self.scene.step(20)
        try:
            state_pub.put(self.joint_state())
        except Exception as error:
            log.debug("last state not published: %r", error)
        if self.snapshots is not None:
            self.snapshots.close()


def main(argv: list[str] | None = None) -> int:
    """Run the sim until SIGTERM/SIGINT."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(
        level=getattr(logging, str(args.log_level).upper(), logging.INFO),
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    for flag in ("radius", "mass", "speed", "state_rate", "object_rate", "snapshot_period"):
        value = getattr(args, flag)
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"--{flag.replace('_', '-')} must be a finite number > 0")
    if not (0.0 < args.grip_effort_max <= 4.1):
        raise UsageError("--grip-effort-max must be in (0, 4.1] N·m")
    if not (0.0 <= args.effort <= args.grip_effort_max and 0.0 < args.friction <= 5.0):
        raise UsageError("--effort must be in [0, --grip-effort-max] N·m, --friction in (0, 5]")
    config = config_from_args(args)  # a bad endpoint or file fails before the grasp settles
    try:
        grasp = nominal_grasp(args.mode, radius=args.radius)
    except RollerctlError as error:
        raise UsageError(f"no nominal grasp: {error}") from None
    if args.object_on_table is not None:
        if args.start != "open" or args.object_at is not None:
            raise UsageError("--object-on-table needs --start open and no --object-at")
        model = HandModel()
        try:
            at = resting_centre(model, args.radius, tuple(args.object_on_table))
            hhh = nominal_grasp(PICKUP_CONFIGURATION, args.radius, model)
        except RollerctlError as error:
            raise UsageError(f"no pick-up of a {args.radius:g} m sphere: {error}") from None
        q_open = open_pose(model, hhh.q, PICKUP_CONFIGURATION, args.radius)
    try:
        scene = Scene(ObjectSpec.sphere(args.radius, args.mass, args.friction), gui=args.gui)
    except NoDisplay as error:
        raise UsageError(str(error)) from None
    try:
        if args.object_on_table is not None:
            scene.place_on_table(dict(zip(JOINT_NAMES, q_open, strict=True)), at)
        elif args.start == "open":
            at = grasp.object_position_G if args.object_at is None else np.array(args.object_at)
            q_open = open_pose(HandModel(), grasp.q, args.mode, args.radius)
            scene.place_on_stand(dict(zip(JOINT_NAMES, q_open, strict=True)), at)
        if args.start == "open":
            fingers: tuple[int, ...] = ()
            drop_m = float(abs(scene.object_state().position_m - at).max())
            if drop_m > 0.005:
                support = "stand" if args.object_on_table is None else "table"
                print(
                    f"rollerctl sim: the object did not rest on its {support} at "
                    f"{at.tolist()} (it moved {drop_m * 1e3:.1f} mm)",
                    file=sys.stderr,
                )
                return 1
        else:
            fingers = scene.close_on_object(
                grasp.q_by_name,
                grasp.object_position_G,
                grasp.object_orientation_xyzw,
                effort=args.effort,
            )
            drop_m = float(abs(scene.object_state().position_m - grasp.object_position_G).max())
            if len(fingers) < 2 or drop_m > 0.01:
                print(
                    f"rollerctl sim: the {args.mode} grasp did not settle (fingers {fingers}, "
                    f"object moved {drop_m * 1e3:.1f} mm)",
                    file=sys.stderr,
                )
                return 1
        loop = SimLoop(scene, args)
        scene.command_timeout_s = COMMAND_TIMEOUT_S
        scene.grip_effort_max_nm = args.grip_effort_max
        with Node(COMPONENT, config, args.prefix, status_provider=loop.status) as node:
            if args.start == "open":
                log.info(
                    "ready: the hand open, a %.3f m sphere on its %s at %s, speed %g",
                    args.radius,
                    "stand" if args.object_on_table is None else "table",
                    np.round(scene.object_state().position_m, 4).tolist(),
                    args.speed,
                )
            else:
                log.info(
                    "ready: %s grasp of a %.3f m sphere by fingers %s (settled %.2f mm from "
                    "nominal), speed %g",
                    args.mode,
                    args.radius,
                    ",".join(map(str, fingers)),
                    drop_m * 1e3,
                    args.speed,
                )
            loop.run(node)
        log.info("stopped after %.2f s of sim time", scene.time_s)
        return 0
    finally:
        scene.close()


if __name__ == "__main__":
    raise SystemExit(main())
