"""``rollerctl grasp`` / ``pickup`` / ``release`` / ``open``: take the object, let go, open.

Usage::

    rollerctl grasp [--mode VVV] [--radius M] [--wait-timeout 10]
    rollerctl pickup [--radius M] [--wait-timeout 10]
    rollerctl release [--wait-timeout 10]
    rollerctl open [--wait-timeout 10]
        [--connect tcp/127.0.0.1:PORT] [--prefix rollerctl/hand0]

Each publishes ``{p}/cmd/grasp`` (docs/protocol.md, "The grasp") once the controller
subscribes, then follows the lifecycle in ``{p}/state/grasp`` with a progress line: a close
ends when the hand holds the object (exit 0) or when the controller refuses it, with why
(no object met, the hand not open; exit 1); a pick-up (a ball resting on a table below the
grasp, drawn in by the H rollers of fingers 1 and 2, held in HHH) likewise, refused when
nothing is on the table, the ball is not drawn in in time or is lost; a release or an open
ends when the hand is open. The controller must run with ``--start open`` for a hand that
starts empty.

Exit codes: 0 done, 1 refused, not done in time or nothing answers, 2 invalid arguments.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable

from rollerctl.arguments import Parser, positive_float
from rollerctl.configurations import MODES
from rollerctl.control.lifecycle import PICKUP_CONFIGURATION
from rollerctl.exceptions import UsageError, ValidationError
from rollerctl.messages import GraspCommand, GraspState
from rollerctl.transport import (
    Keys,
    Latest,
    MessagePublisher,
    add_zenoh_arguments,
    config_from_args,
    open_session,
)

__all__ = ["build_parser", "follow", "main", "run"]

POLL_S = 0.05  # [s]
#: What each action waits for in state/grasp's lifecycle.
DONE = {"close": "holding", "release": "open", "open": "open", "pickup": "holding"}
COMMAND = {"close": "grasp", "release": "release", "open": "open", "pickup": "pickup"}
#: The actions that take the object (done once the lifecycle has moved, then holds).
TAKING = ("close", "pickup")
#: The lifecycle states on the way (the command has been taken up).
MOVING = ("closing", "drawing", "releasing")


def build_parser(action: str) -> argparse.ArgumentParser:
    """The argument parser of the command that sends ``action``."""
    name = COMMAND[action]
    parser = Parser(
        prog=f"rollerctl {name}",
        description={
            "close": "Close the hand on the object and wait until it holds it.",
            "release": "Let go of the object and wait until the hand is open.",
            "open": "Open the hand and wait until it is open.",
            "pickup": "Draw a ball up from a table into the grasp (the H rollers of fingers "
            "1 and 2, then finger 3: held in HHH) and wait until the hand holds it.",
        }[action],
    )
    if action == "close":
        parser.add_argument(
            "--mode", choices=MODES, default="VVV", help="the configuration to grasp in"
        )
    if action in TAKING:
        parser.add_argument(
            "--radius",
            type=positive_float,
            default=None,
            metavar="M",
            help="the object's radius [m] (must be the controller's --radius)",
        )
    parser.add_argument(
        "--timeout",
        type=positive_float,
        default=2.0,
        metavar="S",
        help="seconds to wait for a controller",
    )
    parser.add_argument(
        "--wait-timeout",
        type=positive_float,
        default=10.0,
        metavar="S",
        help="seconds to wait for the hand to hold (or to be open)",
    )
    return add_zenoh_arguments(parser)


def _error(name: str, text: str) -> None:
    print(f"rollerctl {name}: error: {text}", file=sys.stderr)


def run(action: str, argv: list[str] | None = None) -> int:
    """Send ``action`` and follow the lifecycle to its end; the exit code."""
    name = COMMAND[action]
    args = build_parser(action).parse_args(argv)
    try:
        command = GraspCommand(
            action=action,
            configuration=getattr(
                args, "mode", PICKUP_CONFIGURATION if action == "pickup" else "VVV"
            ),
            radius=getattr(args, "radius", None),
        )
        keys = Keys(args.prefix)
        config = config_from_args(args)
    except (UsageError, ValidationError, ValueError) as error:
        _error(name, str(error))
        return 2
    with open_session(config) as session:
        grasp = Latest(GraspState, source=keys.state_grasp)
        subscriber = session.declare_subscriber(keys.state_grasp, grasp)
        pub = MessagePublisher(session, keys.cmd_grasp)
        try:
            if not pub.wait_matching(args.timeout):
                _error(
                    name,
                    f"nothing subscribes to {keys.cmd_grasp} after {args.timeout:g} s: is "
                    "`rollerctl controller` running (same connection flags and --prefix)?",
                )
                return 1
            ok, text = follow(
                pub,
                command,
                grasp,
                args.wait_timeout,
                show=lambda state: print(f"{name}: {state}", file=sys.stderr),
            )
            if not ok:
                _error(name, text)
                return 1
            print(f"{name}: {text}")
            return 0
        finally:
            subscriber.undeclare()


def follow(
    pub: MessagePublisher,
    command: GraspCommand,
    grasp: Latest[GraspState],
    timeout_s: float,
    show: Callable[[str], None] = lambda text: None,
) -> tuple[bool, str]:
    """Send ``command`` once, then read state/grasp until its lifecycle is done or refused.

    Args:
        pub: the ``cmd/grasp`` publisher.
        command: the command.
        grasp: the latest ``state/grasp``.
        timeout_s: how long to wait.
        show: called with each new lifecycle state (and its reason).

    Returns:
        (done, "holding after 1.7 s" / the refusal's reason / "not holding after 10 s ...").
    """
    done = DONE[command.action]
    start = time.monotonic()
    seen = grasp.received
    pub.put(command)
    moving = False  # the lifecycle has left the state it was in (closing, releasing)
    last = ""
    stale: str | None = None  # the reason the first sample carried (from before the command)
    while time.monotonic() - start <= timeout_s:
        msg = grasp.get() if grasp.received > seen else None
        if msg is not None:
            stale = msg.reason if stale is None else stale
            text = msg.lifecycle + (f" ({msg.reason})" if msg.reason else "")
            if text != last:
                show(text)
                last = text
            moving = moving or msg.lifecycle in MOVING
            if "refused" in msg.reason and (moving or msg.reason != stale):
                return False, msg.reason
            if msg.lifecycle == done and (moving or command.action not in TAKING):
                return True, f"{msg.lifecycle} after {time.monotonic() - start:.1f} s"
        time.sleep(POLL_S)
    return False, f"not {done} after {timeout_s:g} s (last state/grasp: {last or 'none'})"


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl grasp``."""
    return run("close", argv)


def main_release(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl release``."""
    return run("release", argv)


def main_open(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl open``."""
    return run("open", argv)


def main_pickup(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl pickup``."""
    return run("pickup", argv)


if __name__ == "__main__":
    raise SystemExit(main())
