"""``rollerctl controller``: the per-tick QP controller as a Zenoh service.

At a fixed rate (default 500 Hz) the loop reads the latest joint state, the latest desired
twist (stale after ``--twist-timeout`` → zero twist, grasp held), the latest mode command and
an optional external pose, runs one :meth:`rollerctl.controller.Controller.step`, and
publishes ``cmd/joints`` and, at ``--object-rate``, ``state/object``. Nothing inside a tick
waits on the network: subscribers only store their latest sample. A tick that raises is
counted and answered with a hold command (rollers stopped, joints where they are). Each
tick integrates (odometry, joint references) the time since the previous one, up to 30 ms:
a tick that comes late after a stall catches the motion up instead of losing it (PPx R_X,
on position-controlled pivots, lost 5–10 % on a machine that descheduled the process).

``status/controller`` carries the achieved rate, missed deadlines, the QP status and
iterations, the configuration and transition progress, the twist remainder and the reject
counters. SIGTERM: the last command stops the rollers and holds the joints, then the
liveliness token is dropped.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from rollerctl.configurations import MODES, coupling_weights
from rollerctl.contact import Sphere, pose_from_position
from rollerctl.controller import Controller, Target
from rollerctl.controller import JointState as MeasuredJoints
from rollerctl.grasp_force import uniform_grip
from rollerctl.messages import JointCommand, JointState, ModeCommand, ObjectState, Status, Twist
from rollerctl.model import HandModel
from rollerctl.params import JOINT_NAMES, NOMINAL_SPHERE
from rollerctl.ratelimit import RateLimitedLog
from rollerctl.systemd import SystemdNotifier
from rollerctl.transport import Keys, Node, add_zenoh_arguments, config_from_args, token_up

COMPONENT = "controller"
#: Longest period [s] a tick integrates over (odometry, joint references): a tick that comes
#: late after a stall integrates the time that passed, up to this. Bounded so that the jump
#: of a proximal reference (≤ 7°/s × 30 ms = 0.2°) stays well inside the 1° preload: with
#: 0.1 s the squeeze let go in VVH.
MAX_TICK_PERIOD_S = 0.03
log = logging.getLogger("rollerctl.controller")


def build_parser() -> argparse.ArgumentParser:
    """The ``rollerctl controller`` argument parser."""
    p = argparse.ArgumentParser(prog="rollerctl controller", description=__doc__.split("\n")[0])
    p.add_argument("--object", choices=["sphere"], default="sphere", help="object held")
    p.add_argument("--radius", type=float, default=NOMINAL_SPHERE.radius, help="sphere R [m]")
    p.add_argument("--mass", type=float, default=NOMINAL_SPHERE.mass_kg, help="object mass [kg]")
    p.add_argument("--mode", choices=MODES, default="VVV", help="initial configuration")
    p.add_argument("--rate", type=float, default=500.0, help="control rate [Hz]")
    p.add_argument("--object-rate", type=float, default=100.0, help="state/object rate [Hz]")
    p.add_argument(
        "--twist-timeout", type=float, default=0.2, help="stale cmd/twist after [s] → zero twist"
    )
    p.add_argument(
        "--state-timeout", type=float, default=0.1, help="stale state/joints after [s] → hold"
    )
    p.add_argument(
        "--use-measured-pose",
        action="store_true",
        help="correct the odometry with state/object_measured when it is fresh",
    )
    p.add_argument(
        "--friction", type=float, default=NOMINAL_SPHERE.friction, help="object friction μ"
    )
    p.add_argument(
        "--grip-effort",
        type=float,
        default=None,
        help="proximal effort limit [N·m] (XM430 goal current) for every configuration "
        "(default: the grip-force QP of rollerctl.grasp_force from --mass and --friction)",
    )
    p.add_argument("--log-level", default="INFO", help="logging level")
    add_zenoh_arguments(p)
    return p


@dataclass
class LoopStats:
    """Counters of the control loop (read by the status thread)."""

    ticks: int = 0
    missed_deadlines: int = 0
    tick_errors: int = 0
    stale_twist_ticks: int = 0
    waiting_state_ticks: int = 0
    mode_changes: int = 0
    last_tick_us: float = 0.0
    max_tick_us: float = 0.0
    rate_hz: float = 0.0
    qp_status: str = "init"
    qp_iterations: int = 0
    configuration: str = ""
    transition_progress: float = 1.0
    remainder_norm: float = 0.0
    detail: str = "starting"
    _window: tuple[float, int] = field(default_factory=lambda: (time.monotonic(), 0))

    def update_rate(self) -> None:
        """Recompute the achieved rate over the window since the last call."""
        now = time.monotonic()
        t0, n0 = self._window
        if now - t0 > 0.2:
            self.rate_hz = (self.ticks - n0) / (now - t0)
            self._window = (now, self.ticks)


def hold_command(state: JointState | None) -> JointCommand | None:
    """Rollers stopped, every other joint held where it is measured."""
    if state is None:
        return None
    by_name = dict(zip(state.name, state.position, strict=True))
    efforts = dict(zip(state.name, state.effort, strict=True))
    names = [n for n in JOINT_NAMES if n in by_name]
    return JointCommand(
        name=names,
        position=[by_name[n] for n in names],
        velocity=[0.0 for _ in names],
        effort=[abs(efforts[n]) if n.startswith("proximal") else 0.0 for n in names],
        stamp=time.time(),
    )


class ControllerService:
    """The loop around the pure controller: inputs, clock, outputs, status."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.dt_s = 1.0 / float(args.rate)
        model = HandModel()
        efforts = None if args.grip_effort is None else uniform_grip(model, args.grip_effort)
        self.controller = Controller(
            model,
            args.mode,
            shape=Sphere(args.radius),
            object_mass_kg=args.mass,
            friction=args.friction,
            effort_limits=efforts,
        )
        self.goal = args.mode
        self.stats = LoopStats(configuration=args.mode)
        self.errors_log = RateLimitedLog(log, 2.0)

    def status(self) -> Status:
        """``status/controller``: rate, deadlines, QP, configuration, counters."""
        s = self.stats
        s.update_rate()
        state = "ok"
        if s.detail != "running":
            state = "degraded"
        counters = {
            "rate_hz": round(s.rate_hz, 1),
            "ticks": float(s.ticks),
            "missed_deadlines": float(s.missed_deadlines),
            "tick_errors": float(s.tick_errors),
            "stale_twist_ticks": float(s.stale_twist_ticks),
            "waiting_state_ticks": float(s.waiting_state_ticks),
            "mode_changes": float(s.mode_changes),
            "last_tick_us": round(s.last_tick_us, 1),
            "max_tick_us": round(s.max_tick_us, 1),
            "qp_iterations": float(s.qp_iterations),
            "transition_progress": round(s.transition_progress, 3),
            "remainder_norm": round(s.remainder_norm, 6),
        }
        detail = f"{s.detail}; mode {s.configuration}; goal {self.goal}; qp {s.qp_status}"
        return Status(component=COMPONENT, state=state, detail=detail, counters=counters)

    def run(self, node: Node) -> None:
        """The fixed-rate loop, until ``node.stop``; the last command holds the grasp."""
        keys, args = node.keys, self.args
        twist_in = node.latest(keys.cmd_twist, Twist)
        mode_in = node.latest(keys.cmd_mode, ModeCommand)
        state_in = node.latest(keys.state_joints, JointState)
        pose_in = node.latest(keys.state_object_measured, ObjectState)
        cmd_pub = node.publisher(keys.cmd_joints)
        obj_pub = node.publisher(keys.state_object)
        object_every = max(1, round(args.rate / args.object_rate))
        notifier = SystemdNotifier()
        notifier.ready()
        modes_seen = 0
        next_tick = time.monotonic()
        last_state: JointState | None = None
        last_step: float | None = None  # monotonic time of the last controller step
        while not node.stop.is_set():
            now = time.monotonic()
            if now < next_tick:
                time.sleep(next_tick - now)
                continue
            late = now - next_tick
            if late > self.dt_s:
                self.stats.missed_deadlines += 1
                next_tick = now  # do not try to catch up with a burst
            next_tick += self.dt_s
            notifier.kick(now)
            t_start = time.perf_counter()
            state = state_in.get_fresh(args.state_timeout)
            if state is None:
                self.stats.waiting_state_ticks += 1
                self.stats.detail = "waiting for state/joints"
                last_step = None
                continue
            last_state = state
            if mode_in.received != modes_seen:
                modes_seen = mode_in.received
                mode = mode_in.get()
                if mode is not None:
                    self._set_mode(mode.mode)
            twist = twist_in.get_fresh(args.twist_timeout)
            if twist is None:
                self.stats.stale_twist_ticks += 1
                twist_G = np.zeros(6)
            else:
                twist_G = np.array([*twist.linear, *twist.angular])
            measured = pose_in.get_fresh(0.1) if args.use_measured_pose else None
            # The period this tick integrates over is the time since the last step, not the
            # nominal one: after a stall (a descheduled process, a slow tick) the joint
            # references and the odometry catch up instead of losing the motion.
            period_s = self.dt_s if last_step is None else min(now - last_step, MAX_TICK_PERIOD_S)
            last_step = now
            try:
                cmd, obj = self._tick(state, twist_G, measured, max(period_s, 1e-4))
            except Exception as error:  # a tick never takes the service down
                self.stats.tick_errors += 1
                self.stats.detail = f"tick error: {error}"
                self.errors_log.error("tick", "tick failed, holding: %r", error)
                hold = hold_command(state)
                if hold is not None:
                    cmd_pub.put(hold)
                continue
            cmd_pub.put(cmd)
            if self.stats.ticks % object_every == 0:
                obj_pub.put(obj)
            self.stats.ticks += 1
            self.stats.detail = "running"
            tick_us = (time.perf_counter() - t_start) * 1e6
            self.stats.last_tick_us = tick_us
            self.stats.max_tick_us = max(self.stats.max_tick_us, tick_us)
        notifier.stopping()
        hold = hold_command(last_state)
        if hold is not None:
            for _ in range(3):  # stop commands on the way out
                cmd_pub.put(hold)

    def _set_mode(self, mode: str) -> None:
        if mode not in MODES:  # already validated on the wire; kept as a guard
            self.errors_log.warning("mode", "mode %r refused", mode)
            return
        if mode != self.goal:
            self.goal = mode
            self.stats.mode_changes += 1
            log.info("configuration goal -> %s", mode)

    def _tick(
        self, state: JointState, twist_G: np.ndarray, measured: ObjectState | None, dt_s: float
    ) -> tuple[JointCommand, ObjectState]:
        by_name = state.as_dict()
        missing = [n for n in JOINT_NAMES if n not in by_name]
        if missing:
            raise ValueError(f"state/joints lacks {missing}")
        theta = np.array([by_name[n][0] for n in JOINT_NAMES])
        theta_dot = np.array([by_name[n][1] for n in JOINT_NAMES])
        if measured is not None:
            self.controller.correct(
                pose_from_position(np.array(measured.position), np.array(measured.orientation))
            )
        weights = coupling_weights(self.controller.active, twist_G)
        cmd_out, diag = self.controller.step(
            MeasuredJoints(theta, theta_dot), Target(twist_G, self.goal, weights), dt_s
        )
        s = self.stats
        if diag.status != "solved" and s.qp_status == "solved":
            log.warning(
                "QP %s at theta=%s theta_dot=%s", diag.status, theta.tolist(), theta_dot.tolist()
            )
        s.qp_status = diag.status
        s.qp_iterations = diag.iterations
        s.configuration = diag.configuration
        s.transition_progress = diag.progress
        s.remainder_norm = float(np.linalg.norm(diag.remainder))
        stamp = time.time()
        cmd = JointCommand(
            name=list(cmd_out.names),
            position=cmd_out.position_rad.tolist(),
            velocity=cmd_out.velocity_rad_s.tolist(),
            effort=cmd_out.effort.tolist(),
            stamp=stamp,
        )
        pose = diag.object_pose_G
        quat = pin.Quaternion(pose.rotation)
        obj = ObjectState(
            position=pose.translation.tolist(),
            orientation=[quat.x, quat.y, quat.z, quat.w],
            linear=diag.twist[:3].tolist(),
            angular=diag.twist[3:].tolist(),
            source="feedback" if measured is not None else "odometry",
            stamp=stamp,
        )
        return cmd, obj


def main(argv: list[str] | None = None) -> int:
    """Run the controller service until SIGTERM/SIGINT."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(
        level=getattr(logging, str(args.log_level).upper(), logging.INFO),
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    if not (math.isfinite(args.rate) and 1.0 <= args.rate <= 5000.0):
        print("rollerctl controller: --rate must be within [1, 5000] Hz", file=sys.stderr)
        return 2
    if token_up(config_from_args(args), Keys(args.prefix).alive(COMPONENT)):
        print(
            f"rollerctl controller: another controller is alive under {args.prefix} "
            "(one owner per hand); not starting",
            file=sys.stderr,
        )
        return 1
    service = ControllerService(args)
    with Node(COMPONENT, config_from_args(args), args.prefix, service.status) as node:
        log.info("controller up: %s at %.0f Hz, prefix %s", args.mode, args.rate, args.prefix)
        service.run(node)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
