"""``rollerctl planner``: orientation goals over Zenoh, run through ``cmd/twist`` and ``cmd/mode``.

The process around :class:`rollerctl.planning.GoalExecutor`: it takes goals on
``{p}/cmd/goal`` (a new one pre-empts the one running) and cancels on
``{p}/cmd/goal_cancel``, observes the controller like any client (``state/object``, its
estimate, or ``state/object_measured`` with ``--use-measured-pose``; ``status/controller``
for the configuration in force, its settling and faults), commands it through
``cmd/twist`` (50 Hz while a goal runs) and ``cmd/mode``, and reports every goal on
``{p}/state/goal`` (10 Hz while it runs, and on each change of state). The controller stays
the one per-tick component: this process only publishes what a user could.
docs/protocol.md, "Goals", has the keys and the states.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import sys
import time

import numpy as np
import pinocchio as pin

from rollerctl.arguments import positive_float
from rollerctl.contact import Sphere
from rollerctl.controller_status import ControllerStatus, parse
from rollerctl.exceptions import PlanningError
from rollerctl.fixed_rate import FixedRate
from rollerctl.messages import (
    GoalCancel,
    GoalCommand,
    GoalFeedback,
    ModeCommand,
    ObjectState,
    Status,
    Twist,
)
from rollerctl.params import NOMINAL_SPHERE
from rollerctl.planning import (
    ExecutionState,
    ExecutorOutput,
    ExecutorSettings,
    GoalExecutor,
    Observation,
    OrientationGoal,
    Planner,
)
from rollerctl.systemd import SystemdNotifier
from rollerctl.transport import Keys, Latest, Node, add_zenoh_arguments, config_from_args
from rollerctl.transport.pubsub import M

__all__ = [
    "COMPONENT",
    "EXECUTOR_SETTINGS",
    "FEEDBACK_PERIOD_S",
    "MODE_RESEND_S",
    "TICK_S",
    "GoalService",
    "build_parser",
    "goal_of",
    "main",
]

COMPONENT = "planner"
TICK_S = 0.02  # [s] the executor's step and the twist's period (50 Hz)
FEEDBACK_PERIOD_S = 0.1  # [s] state/goal while a goal runs
MODE_RESEND_S = 0.5  # [s] cmd/mode is re-sent until status/controller names it as the goal
STATUS_MAX_AGE_S = 1.5  # [s] status/controller older than this is not used (3 periods)
OBJECT_MAX_AGE_S = 0.2  # [s] ... nor state/object
#: [s] without fresh inputs the goal waits at zero twist, and aborts after this long.
INPUT_TIMEOUT_S = 2.0
#: The executor's bounds over the wire: status/controller arrives at 2 Hz (a transition's
#: end is seen up to 0.5 s late) and a loaded machine slows the real-time processes (a
#: VVV → VVH predicted at 2.1 s took over 6 s at a load of 12 on 2 cores), so segments get
#: 3 × their predicted time plus 5 s, and 3 s without progress.
EXECUTOR_SETTINGS = ExecutorSettings(timeout_factor=3.0, timeout_margin_s=5.0, stall_s=3.0)
log = logging.getLogger("rollerctl.planner")


def build_parser() -> argparse.ArgumentParser:
    """The ``rollerctl planner`` argument parser."""
    p = argparse.ArgumentParser(prog="rollerctl planner", description=__doc__.split("\n")[0])
    p.add_argument(
        "--radius", type=positive_float, default=NOMINAL_SPHERE.radius, help="sphere R [m]"
    )
    p.add_argument(
        "--use-measured-pose",
        action="store_true",
        help="close the loop on state/object_measured when it is fresh (else state/object)",
    )
    p.add_argument("--log-level", default="INFO", help="logging level")
    return add_zenoh_arguments(p)


def goal_of(msg: GoalCommand) -> OrientationGoal:
    """The planning goal of a wire goal (validated by its message type)."""
    return OrientationGoal(
        None if msg.orientation is None else tuple(msg.orientation),  # type: ignore[arg-type]
        frame="relative" if msg.frame == "relative" else "palm",
        tolerance_rad=msg.tolerance_rad,
        final_configuration=msg.final_mode,
        position_G=None if msg.position is None else tuple(msg.position),  # type: ignore[arg-type]
        position_tolerance_m=msg.tolerance_m,
    )


def _pose_of(obj: ObjectState) -> pin.SE3:
    x, y, z, w = obj.orientation
    return pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), np.array(obj.position))


@dataclasses.dataclass
class _Running:
    """The goal being run: its id, executor, frame and what was last said about it."""

    id: str
    executor: GoalExecutor
    palm_orientation: bool  # an orientation in G: needs a known orientation
    out: ExecutorOutput | None = None
    announced: str = ""  # the last state published
    fresh_s: float | None = None  # when the inputs were last fresh [s]


class GoalService:
    """Goals in, twists and modes out: one goal at a time, pure logic around the executor.

    :meth:`accept`, :meth:`cancel` and :meth:`step` take the latest inputs and return what
    to publish; the loop in :func:`run` owns the clock and the wire.
    """

    def __init__(self, planner: Planner) -> None:
        self.planner = planner
        self.running: _Running | None = None
        self.counters = {k: 0 for k in ("goals", "succeeded", "aborted", "canceled", "bad_goal")}

    def accept(self, msg: GoalCommand) -> list[GoalFeedback]:
        """A new goal: the running one (if any) is pre-empted; returns the feedback to send.

        A goal with the running goal's id is its sender's re-send: ignored.
        """
        if self.running is not None and self.running.id == msg.id:
            return []
        out = []
        if self.running is not None and self._is_active(self.running):
            out.append(self._stop(self.running, ExecutionState.CANCELED, f"pre-empted by {msg.id}"))
        self.counters["goals"] += 1
        palm = msg.frame == "palm" and msg.orientation is not None
        executor = GoalExecutor(self.planner, goal_of(msg), EXECUTOR_SETTINGS)
        self.running = _Running(msg.id, executor, palm)
        self.running.announced = "accepted"
        out.append(GoalFeedback(id=msg.id, state="accepted"))
        log.info("goal %s accepted", msg.id)
        return out

    def fail(self, reason: str) -> GoalFeedback | None:
        """Abort the running goal (an error outside the plan: the service's own)."""
        r = self.running
        if r is None or not self._is_active(r):
            return None
        return self._stop(r, ExecutionState.ABORTED, reason)

    def cancel(self, msg: GoalCancel) -> list[GoalFeedback]:
        """Cancel the running goal if ``msg`` names it (or names none)."""
        r = self.running
        if r is None or not self._is_active(r) or msg.id not in (None, r.id):
            return []
        return [self._stop(r, ExecutionState.CANCELED, "canceled")]

    @staticmethod
    def _is_active(r: _Running) -> bool:
        return r.out is None or r.out.state is ExecutionState.ACTIVE

    def _stop(
        self, r: _Running, state: ExecutionState, reason: str, bad_goal: bool = False
    ) -> GoalFeedback:
        r.out = r.executor.stop(state, reason, bad_goal)
        return self._changed(r) or self._feedback(r)

    def step(
        self,
        now_s: float,
        obj: ObjectState | None,
        status: ControllerStatus | None,
        fault: str | None,
    ) -> tuple[ExecutorOutput | None, GoalFeedback | None]:
        """One tick of the running goal: (the executor's output, the feedback if it changed).

        Args:
            now_s: the clock [s].
            obj: the latest fresh object pose (estimate or measurement), None if none.
            status: the latest fresh ``status/controller``, read; None if none.
            fault: the controller's fault (its status detail), None if none.
        """
        r = self.running
        if r is None or not self._is_active(r):
            return None, None
        if obj is None or status is None:  # wait at zero twist (a loaded machine's gaps)
            if r.fresh_s is None:
                r.fresh_s = now_s
            if now_s - r.fresh_s > INPUT_TIMEOUT_S:
                what = "state/object" if obj is None else "status/controller"
                reason = f"no fresh {what} for {INPUT_TIMEOUT_S:g} s"
                return r.out, self._stop(r, ExecutionState.ABORTED, reason)
            return _waiting(r.out), None
        r.fresh_s = now_s
        if r.palm_orientation and not obj.orientation_known and r.out is None:
            reason = (
                "bad goal: the controller does not know the orientation (orientation_known "
                "false): give a relative goal, or run it on a measured pose"
            )
            return r.out, self._stop(r, ExecutionState.ABORTED, reason, bad_goal=True)
        # The configuration in force is the status's; a transition is settled when the
        # status says so (its goal in force, progress 1).
        settled = status.reached(status.goal)
        obs = Observation(now_s, _pose_of(obj), status.active, fault, settled)
        r.out = r.executor.step(obs)
        return r.out, self._changed(r)

    def _changed(self, r: _Running) -> GoalFeedback | None:
        """The feedback when the goal's state changed, else None (the loop sends it at 10 Hz)."""
        feedback = self._feedback(r)
        if feedback.state == r.announced:
            return None
        r.announced = feedback.state
        if feedback.state != "active":
            key = "bad_goal" if feedback.bad_goal else feedback.state
            self.counters[key] += 1
            log.info("goal %s %s: %s", r.id, feedback.state, feedback.reason)
        elif r.out is not None and r.out.plan is not None:
            log.info("goal %s active: %s", r.id, r.out.plan.describe())
        return feedback

    def feedback(self) -> GoalFeedback | None:
        """The running (or last) goal's feedback now."""
        return None if self.running is None else self._feedback(self.running)

    @staticmethod
    def _feedback(r: _Running) -> GoalFeedback:
        out = r.out
        if out is None:
            return GoalFeedback(id=r.id, state="accepted")
        plan = [] if out.plan is None else [s.describe() for s in out.plan.segments]
        active = out.state is ExecutionState.ACTIVE
        return GoalFeedback(
            id=r.id,
            state=out.state.value,
            reason=out.reason,
            bad_goal=out.bad_goal,
            plan=plan,
            running=plan[0] if plan and active else "",
            segments_done=out.segment,
            remaining_rad=_finite(out.remaining_rad),
            remaining_m=_finite(out.remaining_m),
            time_left_s=_finite(out.time_left_s),
        )

    def status(self, node: Node) -> Status:
        """``status/planner``: what runs, and the goals' counts."""
        r = self.running
        if r is None:
            detail = "idle"
        else:
            fb = self._feedback(r)
            detail = f"goal {r.id} {fb.state}" + (f": {fb.running}" if fb.running else "")
            if fb.reason:
                detail += f" ({fb.reason})"
        return node.status_message("ok", detail, {k: float(v) for k, v in self.counters.items()})


def _waiting(out: ExecutorOutput | None) -> ExecutorOutput | None:
    """``out`` with zero twist: what to command while the inputs are not fresh."""
    if out is None:
        return None
    return dataclasses.replace(out, twist_G=np.zeros(6))


def _finite(value: float) -> float:
    return float(value) if math.isfinite(value) else 0.0


def _new_sample(latest: Latest[M], seen: int) -> tuple[M | None, int]:
    """The latest sample if one arrived since ``seen`` samples, and the new count."""
    if latest.received == seen:
        return None, seen
    return latest.get(), latest.received


def _fault_of(status: Status | None) -> str | None:
    if status is None or status.state != "fault":
        return None
    return status.detail


def run(
    node: Node, service: GoalService, use_measured: bool, notifier: SystemdNotifier | None = None
) -> None:
    """The loop: every :data:`TICK_S`, new goals and cancels, one executor step, outputs."""
    keys = node.keys
    goal_in = node.latest(keys.cmd_goal, GoalCommand)
    cancel_in = node.latest(keys.cmd_goal_cancel, GoalCancel)
    object_in = node.latest(keys.state_object, ObjectState)
    measured_in = node.latest(keys.state_object_measured, ObjectState)
    status_in = node.latest(keys.status("controller"), Status)
    twist_pub = node.publisher(keys.cmd_twist)
    mode_pub = node.publisher(keys.cmd_mode)
    feedback_pub = node.publisher(keys.state_goal)
    goals_seen = cancels_seen = 0
    mode_sent: tuple[str, float] = ("", -math.inf)
    last_feedback = -math.inf
    stopping = 0  # zero twists still to send after a goal ends
    schedule = FixedRate(TICK_S, sleep=node.stop.wait)
    while not node.stop.is_set():
        now = schedule.wait()
        if notifier is not None:
            notifier.kick(now)
        goal, goals_seen = _new_sample(goal_in, goals_seen)
        if goal is not None:
            for fb in service.accept(goal):
                feedback_pub.put(fb)
            mode_sent = ("", -math.inf)
        cancel, cancels_seen = _new_sample(cancel_in, cancels_seen)
        for fb in service.cancel(cancel) if cancel is not None else ():
            feedback_pub.put(fb)
            stopping = 3
        obj = measured_in.get_fresh(OBJECT_MAX_AGE_S) if use_measured else None
        obj = obj or object_in.get_fresh(OBJECT_MAX_AGE_S)
        status_msg = status_in.get_fresh(STATUS_MAX_AGE_S)
        status = parse(status_msg) if status_msg is not None else None
        try:
            out, changed = service.step(now, obj, status, _fault_of(status_msg))
        except Exception as error:  # a bug must end the goal, never the process
            log.exception("goal step failed")
            out, changed = None, service.fail(f"internal error: {error!r}")
        if changed is not None:
            feedback_pub.put(changed)
            last_feedback = now
        if out is not None and out.state is ExecutionState.ACTIVE:
            twist_pub.put(Twist(linear=out.twist_G[:3].tolist(), angular=out.twist_G[3:].tolist()))
            goal_mode = status.goal if status is not None else ""
            if out.mode != goal_mode and (
                mode_sent[0] != out.mode or now - mode_sent[1] >= MODE_RESEND_S
            ):
                mode_pub.put(ModeCommand(mode=out.mode))
                mode_sent = (out.mode, now)
            if now - last_feedback >= FEEDBACK_PERIOD_S:
                fb = service.feedback()
                if fb is not None:
                    feedback_pub.put(fb)
                last_feedback = now
            stopping = 3
        elif stopping > 0:  # stop commands on the way out of a goal
            twist_pub.put(Twist.zero())
            stopping -= 1
    for _ in range(3 if service.running is not None else 0):
        twist_pub.put(Twist.zero())


def main(argv: list[str] | None = None) -> int:
    """Run the planner service until SIGTERM/SIGINT."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(
        level=getattr(logging, str(args.log_level).upper(), logging.INFO),
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    config = config_from_args(args)
    Keys(args.prefix)  # a bad prefix: a usage error, before the model is built
    t0 = time.perf_counter()
    try:
        planner = Planner(Sphere(args.radius))
    except PlanningError as error:
        print(
            f"rollerctl planner: no model of a {args.radius:g} m sphere: {error}", file=sys.stderr
        )
        return 1
    log.info(
        "planner model built in %.1f s (R %.1f mm)", time.perf_counter() - t0, 1e3 * args.radius
    )
    service = GoalService(planner)
    holder: dict[str, Node] = {}

    def status() -> Status:
        return service.status(holder["node"])

    with Node(COMPONENT, config, args.prefix, status) as node:
        holder["node"] = node
        notifier = SystemdNotifier()
        notifier.ready()
        log.info("planner up: prefix %s", args.prefix)
        run(node, service, args.use_measured_pose, notifier)
        notifier.stopping()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
