"""``rollerctl controller``: the per-tick QP controller as a Zenoh service.

At a fixed rate (default 500 Hz) the service hands the latest joint state, desired twist,
mode and optional external pose to its :class:`rollerctl.services.control_loop.ControlLoop` (the
timeouts, catch-up, safe holds and message conversion live there) and publishes
``cmd/joints`` and, at ``--object-rate``, ``state/object``. Nothing inside a tick waits on
the network: subscribers only store their latest sample.

``status/controller`` carries the achieved rate, missed deadlines, the QP status and
iterations, the configuration and transition progress, the twist remainder and the reject
counters. SIGTERM: the last command stops the rollers and holds the joints, then the
liveliness token is dropped.

The service follows one ``state/joints`` publisher, the session that owns the hand's
hardware side (:class:`rollerctl.transport.owner.SessionOwner`, the sim's and the bridge's
rule for ``cmd/joints``, with the tokens ``alive/sim`` and ``alive/bridge``): states from
any other session are rejected (``foreign``, ``anonymous``) before the loop sees them.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time

import numpy as np
from rollerctl.services.control_loop import MAX_CATCH_UP_S, ControlLoop, LoopStats

from rollerctl.arguments import Parser, positive_float
from rollerctl.configurations import MODES
from rollerctl.configurations import TWIST_AXES as AXES
from rollerctl.contact import Sphere
from rollerctl.control import Controller
from rollerctl.control.lifecycle import HOLDING, OPEN, PICKUP_CONFIGURATION, GraspLifecycle
from rollerctl.exceptions import ContactError, UsageError
from rollerctl.fixed_rate import FixedRate
from rollerctl.grasp_force import uniform_grip
from rollerctl.messages import (
    GraspCommand,
    JointState,
    ModeCommand,
    ObjectState,
    Status,
    Twist,
)
from rollerctl.model import HandModel
from rollerctl.params import NOMINAL_SPHERE
from rollerctl.systemd import SystemdNotifier
from rollerctl.transport import (
    Keys,
    Node,
    SessionOwner,
    add_zenoh_arguments,
    config_from_args,
    token_up,
)

__all__ = ["COMPONENT", "STATE_OWNERS", "ControllerService", "build_parser", "main"]

COMPONENT = "controller"
#: The components whose session may own ``state/joints``: the hand's hardware side.
STATE_OWNERS = ("sim", "bridge")
log = logging.getLogger("rollerctl.controller")


def build_parser() -> argparse.ArgumentParser:
    """The ``rollerctl controller`` argument parser."""
    p = Parser(prog="rollerctl controller", description=__doc__.split("\n")[0])
    p.add_argument("--object", choices=["sphere"], default="sphere", help="object held")
    p.add_argument(
        "--radius", type=positive_float, default=NOMINAL_SPHERE.radius, help="sphere R [m]"
    )
    p.add_argument(
        "--mass", type=positive_float, default=NOMINAL_SPHERE.mass_kg, help="object mass [kg]"
    )
    p.add_argument("--mode", choices=MODES, default="VVV", help="initial configuration")
    p.add_argument("--rate", type=positive_float, default=500.0, help="control rate [Hz]")
    p.add_argument(
        "--object-rate", type=positive_float, default=100.0, help="state/object rate [Hz]"
    )
    p.add_argument(
        "--twist-timeout",
        type=positive_float,
        default=0.2,
        help="stale cmd/twist after [s] → zero twist",
    )
    p.add_argument(
        "--state-timeout",
        type=positive_float,
        default=0.1,
        help="stale state/joints after [s] → hold",
    )
    p.add_argument(
        "--use-measured-pose",
        action="store_true",
        help="correct the odometry with state/object_measured when it is fresh",
    )
    p.add_argument(
        "--friction", type=positive_float, default=NOMINAL_SPHERE.friction, help="object friction μ"
    )
    p.add_argument(
        "--grip-effort",
        type=positive_float,
        default=None,
        help="proximal effort limit [N·m] (XM430 goal current) for every configuration "
        "(default: the grip-force QP of rollerctl.grasp_force from --mass and --friction)",
    )
    p.add_argument(
        "--start",
        choices=["grasp", "open"],
        default="grasp",
        help="'grasp': holding --mode's nominal grasp (as the sim's default start); 'open': "
        "the hand holds nothing until cmd/grasp closes it (rollerctl grasp)",
    )
    p.add_argument("--log-level", default="INFO", help="logging level")
    add_zenoh_arguments(p)
    return p


class ControllerService:
    """The process around the control loop: Zenoh inputs, the fixed-rate clock, outputs, status."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.dt_s = 1.0 / float(args.rate)
        model = HandModel()
        efforts = None if args.grip_effort is None else uniform_grip(model, args.grip_effort)
        controller = Controller(
            model,
            args.mode,
            shape=Sphere(args.radius),
            object_mass_kg=args.mass,
            friction=args.friction,
            effort_limits=efforts,
        )
        lifecycle = GraspLifecycle(
            model, state=HOLDING if args.start == "grasp" else OPEN, configuration_name=args.mode
        )
        self.loop = ControlLoop(
            controller,
            self.dt_s,
            args.twist_timeout,
            args.state_timeout,
            MAX_CATCH_UP_S,
            lifecycle=lifecycle,
        )
        self.state_owner = SessionOwner("state/joints", STATE_OWNERS, args.state_timeout, COMPONENT)
        #: The loop's schedule: its ``missed`` ticks (more than a period late) are the
        #: status's ``missed_deadlines``.
        self.schedule = FixedRate(self.dt_s)
        self._rate = (time.monotonic(), 0, 0.0)  # (window start, ticks then, rate [Hz])

    @property
    def stats(self) -> LoopStats:
        """The loop's counters."""
        return self.loop.stats

    def rate_hz(self) -> float:
        """The achieved tick rate over the window since the last call (at most every 0.2 s)."""
        now = time.monotonic()
        t0, n0, rate = self._rate
        if now - t0 > 0.2:
            rate = (self.stats.ticks - n0) / (now - t0)
            self._rate = (now, self.stats.ticks, rate)
        return rate

    def status(self) -> Status:
        """``status/controller``: rate, deadlines, QP, configuration, counters."""
        s = self.stats
        counters = {
            "rate_hz": round(self.rate_hz(), 1),
            "ticks": float(s.ticks),
            "missed_deadlines": float(self.schedule.missed),
            "tick_errors": float(s.tick_errors),
            "stale_twist_ticks": float(s.stale_twist_ticks),
            "waiting_state_ticks": float(s.waiting_state_ticks),
            "rejected_incomplete": float(s.rejected_incomplete),
            "rejected_suspect_jump": float(s.rejected_suspect_jump),
            "holds": float(s.holds),
            "state_owner_changes": float(self.state_owner.owner_changes),
            "refused_not_holding": float(s.refused_not_holding),
            "twist_clipped_ticks": float(s.twist_clipped_ticks),
            "mode_changes": float(s.mode_changes),
            "last_tick_us": round(s.last_tick_us, 1),
            "max_tick_us": round(s.max_tick_us, 1),
            "qp_iterations": float(s.qp_iterations),
            "fingers_lost": float(len(s.grasp.lost)) if s.grasp is not None else 0.0,
            "transition_progress": round(s.transition_progress, 3),
            "remainder_norm": round(s.remainder_norm, 6),
        }
        detail = f"{s.detail}; mode {s.configuration}; goal {self.loop.goal}; qp {s.qp_status}"
        if s.detail == "running" and s.limited:
            detail += f"; limited: {s.limited}"
        if s.detail == "running" and s.clipped:
            detail += f"; clipped: {s.clipped} (the speed bound of {self.loop.goal})"
        if s.warning:
            detail += f"; warning: {s.warning}"
        counters |= {
            f"remainder_{a}": round(float(r), 6) for a, r in zip(AXES, s.remainder, strict=True)
        }
        if s.lifecycle != HOLDING:  # open, closing, releasing: nothing held, nothing wrong
            state = "degraded" if "refused" in s.detail else "ok"
        elif s.detail.startswith("fault"):
            state = "fault"
        elif s.detail == "running" and not (s.limited or s.clipped or s.warning):
            state = "ok"
        else:
            state = "degraded"
        return Status(component=COMPONENT, state=state, detail=detail, counters=counters)

    def _grasp_command(self, command: GraspCommand) -> None:
        """A ``cmd/grasp``: close or pick up (from open), release or open (from any state)."""
        if command.action == "close":
            self.loop.grasp(command.configuration, command.radius)
        elif command.action == "pickup":
            self.loop.grasp(PICKUP_CONFIGURATION, command.radius, pickup=True)
        else:
            self.loop.release()

    def run(self, node: Node) -> None:
        """The fixed-rate loop, until ``node.stop``; the last commands hold the grasp."""
        keys, args = node.keys, self.args
        twist_in = node.latest(keys.cmd_twist, Twist)
        mode_in = node.latest(keys.cmd_mode, ModeCommand)
        grasp_in = node.latest(keys.cmd_grasp, GraspCommand)
        state_in = node.latest(keys.state_joints, JointState, check=self.state_owner.check)
        for component in STATE_OWNERS:
            node.watch_alive(component, self.state_owner.on_token)
        pose_in = node.latest(keys.state_object_measured, ObjectState)
        cmd_pub = node.publisher(keys.cmd_joints)
        obj_pub = node.publisher(keys.state_object)
        grasp_pub = node.publisher(keys.state_grasp)
        object_every = max(1, round(args.rate / args.object_rate))
        notifier = SystemdNotifier()
        notifier.ready()
        modes_seen = grasps_seen = 0
        iterations = 0
        self.schedule = FixedRate(self.dt_s, sleep=node.stop.wait)
        while not node.stop.is_set():
            now = self.schedule.wait()
            notifier.kick(now)
            if mode_in.received != modes_seen:
                modes_seen = mode_in.received
                mode = mode_in.get()
                if mode is not None:
                    self.loop.set_mode(mode.mode)
            if grasp_in.received != grasps_seen:
                grasps_seen = grasp_in.received
                grasp_cmd = grasp_in.get()
                if grasp_cmd is not None:
                    self._grasp_command(grasp_cmd)
            state, state_t = state_in.get_with_time()
            twist, twist_t = twist_in.get_with_time()
            twist_G = None if twist is None else np.array([*twist.linear, *twist.angular])
            measured = pose_in.get_fresh(0.1) if args.use_measured_pose else None
            out = self.loop.tick(state, state_t, twist_G, twist_t, measured)
            if out.command is not None:
                cmd_pub.put(out.command)
            iterations += 1
            if iterations % object_every == 0:
                stamp = time.time()
                if out.diagnostics is not None:
                    obj_pub.put(out.object_state(stamp))
                grasp = out.grasp_state(stamp)
                if grasp is not None:
                    grasp_pub.put(grasp)
        notifier.stopping()
        hold = self.loop.hold_command()
        if hold is not None:
            for _ in range(3):  # stop commands on the way out
                cmd_pub.put(hold)


def main(argv: list[str] | None = None) -> int:
    """Run the controller service until SIGTERM/SIGINT."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(
        level=getattr(logging, str(args.log_level).upper(), logging.INFO),
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    if not (math.isfinite(args.rate) and 1.0 <= args.rate <= 5000.0):
        raise UsageError("--rate must be within [1, 5000] Hz")
    config = config_from_args(args)  # a bad endpoint or file: a usage error, before anything
    if token_up(config_from_args(args), Keys(args.prefix).alive(COMPONENT)):
        print(
            f"rollerctl controller: another controller is alive under {args.prefix} "
            "(one owner per hand); not starting",
            file=sys.stderr,
        )
        return 1
    try:
        service = ControllerService(args)
    except ContactError as error:  # e.g. a --radius the fingers cannot hold
        raise UsageError(f"no grasp of a {args.radius:g} m sphere: {error}") from None
    with Node(COMPONENT, config, args.prefix, service.status) as node:
        log.info("controller up: %s at %.0f Hz, prefix %s", args.mode, args.rate, args.prefix)
        service.run(node)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
