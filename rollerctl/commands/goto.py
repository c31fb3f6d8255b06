"""``rollerctl goto``: send an orientation (and/or centre) goal to ``rollerctl planner``, follow it.

Usage::

    rollerctl goto --rotate z 90                 # relative: 90° about Z of G
    rollerctl goto --quat 0 0 0.7071 0.7071      # an orientation in G (x-y-z-w)
    rollerctl goto --rpy 0 0 45                  # roll, pitch, yaw [deg] (X, Y, Z of G)
    rollerctl goto --position 0 0.002 0.08       # the centre [m] in G (along the pure axes)
    rollerctl goto --rotate x 30 --relative --position 0 0.001 0   # offsets from here
    rollerctl goto --cancel                      # cancel whatever goal runs

``--rotate`` is always relative; ``--quat``, ``--rpy`` and ``--position`` are in the palm
frame G unless ``--relative`` (then a rotation in G applied to the current orientation and
an offset in G from the current centre). The goal goes out on ``{p}/cmd/goal``; the command
follows ``{p}/state/goal`` for it: it prints the plan, a progress bar on stderr (segment,
what is left, time left), and ends with the goal.

Exit codes: 0 succeeded, 1 aborted or canceled (the reason on stderr), or nothing answers;
2 a bad goal (refused here, or by the planner); 130 Ctrl-C (which cancels the goal).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import uuid

import numpy as np
import pinocchio as pin

from rollerctl.configurations import MODES
from rollerctl.exceptions import UsageError, ValidationError
from rollerctl.messages import GoalCancel, GoalCommand, GoalFeedback
from rollerctl.transport import (
    Keys,
    Latest,
    MessagePublisher,
    add_zenoh_arguments,
    config_from_args,
    open_session,
)

__all__ = ["POLL_S", "build_parser", "goal_from_args", "main", "progress_fraction", "progress_line"]

POLL_S = 0.05  # [s]
RESEND_S = 0.5  # [s] the goal is re-sent until the planner accepts it
_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    p = argparse.ArgumentParser(
        prog="rollerctl goto",
        description="Send an orientation and/or centre goal to `rollerctl planner` and follow it.",
    )
    target = p.add_mutually_exclusive_group()
    target.add_argument(
        "--rotate", nargs=2, metavar=("AXIS", "DEG"), help="turn by DEG about x, y or z of G"
    )
    target.add_argument(
        "--quat", nargs=4, type=float, metavar=("QX", "QY", "QZ", "QW"), help="orientation"
    )
    target.add_argument(
        "--rpy", nargs=3, type=float, metavar=("R", "P", "Y"), help="roll pitch yaw [deg]"
    )
    p.add_argument("--position", nargs=3, type=float, metavar=("X", "Y", "Z"), help="centre [m]")
    p.add_argument("--relative", action="store_true", help="relative to the current pose")
    p.add_argument(
        "--tolerance", type=float, default=0.5, metavar="DEG", help="angle tolerance (0.5°)"
    )
    p.add_argument(
        "--position-tolerance", type=float, default=1.0, metavar="MM", help="centre (1 mm)"
    )
    p.add_argument("--final-mode", choices=MODES, help="the configuration to end in")
    p.add_argument("--id", help="the goal's id (default: a random one)")
    p.add_argument(
        "--timeout", type=float, default=120.0, metavar="S", help="give up after S s (120)"
    )
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=5.0,
        metavar="S",
        help="seconds to wait for the planner (5)",
    )
    p.add_argument("--cancel", action="store_true", help="cancel the running goal (or --id)")
    return add_zenoh_arguments(p)


def goal_from_args(args: argparse.Namespace) -> GoalCommand:
    """The wire goal of the arguments.

    Raises:
        UsageError: no target, an unknown axis, or values the goal refuses.
    """
    orientation = None
    frame = "relative" if args.relative else "palm"
    if args.rotate is not None:
        axis, degrees = args.rotate
        if axis.lower() not in _AXES:
            raise UsageError(f"--rotate: axis {axis!r} is not x, y or z")
        try:
            angle = math.radians(float(degrees))
        except ValueError:
            raise UsageError(f"--rotate: {degrees!r} is not a number of degrees") from None
        q = pin.Quaternion(pin.exp3(angle * np.array(_AXES[axis.lower()])))
        orientation, frame = [q.x, q.y, q.z, q.w], "relative"
        if args.position is not None and not args.relative:
            raise UsageError("--rotate is relative: give --position with --relative")
    elif args.quat is not None:
        orientation = list(args.quat)
    elif args.rpy is not None:
        r, pch, y = (math.radians(v) for v in args.rpy)
        q = pin.Quaternion(pin.rpy.rpyToMatrix(r, pch, y))
        orientation = [q.x, q.y, q.z, q.w]
    if orientation is None and args.position is None:
        raise UsageError("give a target: --rotate, --quat, --rpy and/or --position")
    try:
        return GoalCommand(
            id=args.id or f"goto-{uuid.uuid4().hex[:8]}",
            orientation=orientation,
            position=None if args.position is None else list(args.position),
            frame=frame,
            tolerance_rad=math.radians(args.tolerance),
            tolerance_m=1e-3 * args.position_tolerance,
            final_mode=args.final_mode,
        )
    except ValidationError as error:
        raise UsageError(f"bad goal ({error.reason}): {error.detail}") from None


def progress_fraction(fb: GoalFeedback, total_s: float) -> float:
    """How far a goal is, 0–1, by predicted time: ``total_s`` its first plan's time [s].

    1 only once it succeeded (a goal running late stays at 0.99).
    """
    if fb.state == "succeeded":
        return 1.0
    done = 1.0 - fb.time_left_s / total_s if total_s > 0 else 0.0
    return min(max(done, 0.0), 0.99)


def progress_line(fb: GoalFeedback, total_s: float, width: int = 20) -> str:
    """One line of progress: a bar by predicted time, the segment, what is left."""
    done = progress_fraction(fb, total_s)
    bar = "#" * round(done * width) + "-" * (width - round(done * width))
    left = f"{math.degrees(fb.remaining_rad):.1f}° {1e3 * fb.remaining_m:.1f} mm left"
    segment = f"segment {fb.segments_done + 1}: {fb.running}" if fb.running else fb.state
    return f"[{bar}] {100 * done:3.0f}%  {segment}  {left}, ~{fb.time_left_s:.0f} s"


class _Line:
    """A line on stderr rewritten in place on a terminal, one line per change else."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self.last = ""

    def show(self, text: str) -> None:
        if text != self.last:
            self.last = text
            end = "" if self.tty else "\n"
            print(("\r\033[K" if self.tty else "") + text, end=end, file=sys.stderr, flush=True)

    def end(self) -> None:
        if self.tty and self.last:
            print(file=sys.stderr)


def _error(text: str) -> None:
    print(f"rollerctl goto: {text}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl goto``."""
    args = build_parser().parse_args(argv)
    keys = Keys(args.prefix)
    config = config_from_args(args)
    if args.cancel:
        with open_session(config) as session:
            pub = MessagePublisher(session, keys.cmd_goal_cancel)
            if not pub.wait_matching(args.connect_timeout):
                _error(f"nothing subscribes to {keys.cmd_goal_cancel}: is `rollerctl planner` up?")
                return 1
            pub.put(GoalCancel(id=args.id))
            time.sleep(0.05)
            print("cancel sent")
        return 0
    try:
        goal = goal_from_args(args)
    except UsageError as error:
        _error(str(error))
        return 2
    with open_session(config) as session:
        feedback = Latest(GoalFeedback, source=keys.state_goal)
        sub = session.declare_subscriber(keys.state_goal, feedback)
        pub = MessagePublisher(session, keys.cmd_goal)
        cancel = MessagePublisher(session, keys.cmd_goal_cancel)
        try:
            if not pub.wait_matching(args.connect_timeout):
                _error(
                    f"nothing subscribes to {keys.cmd_goal} after {args.connect_timeout:g} s: "
                    "is `rollerctl planner` running, with the same connection flags and --prefix?"
                )
                return 1
            return _follow(pub, cancel, goal, feedback, args.timeout)
        finally:
            sub.undeclare()


def _follow(
    pub: MessagePublisher,
    cancel: MessagePublisher,
    goal: GoalCommand,
    feedback: Latest[GoalFeedback],
    timeout_s: float,
) -> int:
    """Send until accepted, show the plan and the progress; the exit code of the goal's end."""
    line = _Line()
    start = time.monotonic()
    sent_at = -math.inf
    accepted = False
    plan_shown: list[str] = []
    total_s = 0.0
    try:
        while True:
            now = time.monotonic()
            if not accepted and now - sent_at >= RESEND_S:
                goal.stamp = time.time()
                pub.put(goal)
                sent_at = now
            fb = feedback.get()
            if fb is not None and fb.id == goal.id:
                accepted = True
                if fb.plan and fb.plan != plan_shown and fb.state == "active":
                    line.end()
                    line.last = ""
                    if not plan_shown:
                        total_s = fb.time_left_s
                    print(("plan: " if not plan_shown else "re-plan: ") + ", ".join(fb.plan))
                    plan_shown = fb.plan
                if fb.state == "active":
                    line.show(progress_line(fb, total_s))
                elif fb.state == "succeeded":
                    line.end()
                    print(
                        f"goal {goal.id} succeeded in {now - start:.1f} s: "
                        f"{math.degrees(fb.remaining_rad):.2f}° and "
                        f"{1e3 * fb.remaining_m:.2f} mm from the goal (estimate), "
                        f"{fb.segments_done} segments"
                    )
                    return 0
                elif fb.state in ("aborted", "canceled"):
                    line.end()
                    _error(f"goal {goal.id} {fb.state}: {fb.reason}")
                    return 2 if fb.bad_goal else 1
            elif fb is not None and accepted:  # another client's goal pre-empted this one
                line.end()
                _error(f"goal {goal.id} was replaced by goal {fb.id}")
                return 1
            if now - start > timeout_s:
                line.end()
                cancel.put(GoalCancel(id=goal.id))
                _error(f"goal {goal.id} not done after {timeout_s:g} s: canceled")
                return 1
            time.sleep(POLL_S)
    except KeyboardInterrupt:
        cancel.put(GoalCancel(id=goal.id))
        time.sleep(0.05)
        line.end()
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
