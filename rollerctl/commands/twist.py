"""``rollerctl twist``: publish a desired object twist for a duration, then a zero twist.

Usage::

    rollerctl twist --linear 0 0 0 --angular 0 0 0.5 [--duration 2] [--rate 20]
        [--connect tcp/127.0.0.1:PORT] [--prefix rollerctl/hand0]

Without ``--duration`` it publishes until Ctrl-C or SIGTERM. The twist is of the object's
centre in the palm frame G, [m/s] and [rad/s]. It is validated locally (bounds of
:mod:`rollerctl.messages`) before anything is sent. The command first checks that a
controller is alive (liveliness ``{p}/alive/controller``) and exits 1 with an actionable
message otherwise. Zero twists are sent on every exit path (end of duration, Ctrl-C,
SIGTERM).

Exit codes: 0 sent, 1 no controller / nobody subscribed, 2 invalid arguments.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
import threading
import time

from rollerctl.arguments import Parser, positive_float
from rollerctl.exceptions import UsageError, ValidationError
from rollerctl.messages import MAX_ANGULAR_RAD_S, MAX_LINEAR_M_S, Twist
from rollerctl.transport import (
    Keys,
    MessagePublisher,
    NotAliveError,
    add_zenoh_arguments,
    config_from_args,
    open_session,
    wait_alive,
)

__all__ = ["CONTROLLER_STALE_S", "STOP_REPEATS", "build_parser", "main"]

STOP_REPEATS = 3  # zero twists sent at the end (one may be lost; the controller also times out)
CONTROLLER_STALE_S = 0.2  # [s] the controller's default cmd/twist timeout (DESIGN.md, Safety)


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    parser = Parser(
        prog="rollerctl twist",
        description="Publish a desired object twist (palm frame G) for a duration, then zero.",
    )
    parser.add_argument(
        "--linear",
        nargs=3,
        type=float,
        default=[0.0, 0.0, 0.0],
        metavar=("VX", "VY", "VZ"),
        help=f"linear velocity [m/s] (|v| <= {MAX_LINEAR_M_S:g})",
    )
    parser.add_argument(
        "--angular",
        nargs=3,
        type=float,
        default=[0.0, 0.0, 0.0],
        metavar=("WX", "WY", "WZ"),
        help=f"angular velocity [rad/s] (|w| <= {MAX_ANGULAR_RAD_S:g})",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="seconds to publish (default: until Ctrl-C or SIGTERM)",
    )
    parser.add_argument("--rate", type=float, default=20.0, help="publish rate [Hz] (default 20)")
    parser.add_argument(
        "--wait",
        type=positive_float,
        default=2.0,
        metavar="S",
        help="seconds to wait for the controller to be alive (default 2)",
    )
    return add_zenoh_arguments(parser)


def _error(text: str) -> None:
    print(f"rollerctl twist: error: {text}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl twist``."""
    args = build_parser().parse_args(argv)
    if args.duration is not None and not 0.0 < args.duration <= 3600.0:
        _error(f"--duration must be in (0, 3600] s, got {args.duration:g}")
        return 2
    if not 1.0 <= args.rate <= 1000.0:
        _error(f"--rate must be in [1, 1000] Hz, got {args.rate:g}")
        return 2
    if 1.0 / args.rate > CONTROLLER_STALE_S:
        print(
            f"rollerctl twist: warning: at {args.rate:g} Hz the controller sees the twist as "
            f"stale (> {CONTROLLER_STALE_S:g} s) between messages; use --rate 10 or more",
            file=sys.stderr,
        )
    try:
        Twist(linear=args.linear, angular=args.angular)
        keys = Keys(args.prefix)
        config = config_from_args(args)
    except (UsageError, ValidationError, ValueError) as error:
        _error(str(error))
        return 2
    logging.basicConfig(level=logging.INFO, format="%(message)s")

    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with open_session(config) as session:
            try:
                wait_alive(session, keys, ["controller"], args.wait)
            except NotAliveError:
                _error(
                    f"no controller is alive (no liveliness token {keys.alive('controller')} "
                    f"within {args.wait:g} s). Start one (`rollerctl controller ...` or "
                    "`rollerctl demo`) with the same connection flags (none: the default "
                    "endpoint) and the same --prefix."
                )
                return 1
            pub = MessagePublisher(session, keys.cmd_twist)
            if not pub.wait_matching(args.wait):
                _error(f"a controller is alive but nothing subscribes to {keys.cmd_twist}")
                return 1
            until = "until Ctrl-C" if args.duration is None else f"for {args.duration:g} s"
            print(
                f"sending linear {args.linear} m/s, angular {args.angular} rad/s to "
                f"{keys.cmd_twist} at {args.rate:g} Hz {until}",
                file=sys.stderr,
            )
            sent = _stream(pub, args, stop)
            for _ in range(STOP_REPEATS):
                pub.put(Twist.zero())
                time.sleep(0.01)
            time.sleep(0.05)  # let the last samples leave before the session closes
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    print(
        f"sent {sent} twists to {keys.cmd_twist} "
        f"(linear {args.linear} m/s, angular {args.angular} rad/s), then zero"
    )
    return 0


def _stream(pub: MessagePublisher, args: argparse.Namespace, stop: threading.Event) -> int:
    """Publish the twist at ``args.rate`` until ``args.duration`` or ``stop``; count sent."""
    period_s = 1.0 / args.rate
    start = time.monotonic()
    end = math.inf if args.duration is None else start + args.duration
    sent = 0
    while not stop.is_set():
        now = time.monotonic()
        if now >= end:
            break
        pub.put(Twist(linear=args.linear, angular=args.angular))
        sent += 1
        next_s = start + sent * period_s  # deadline schedule: no drift
        stop.wait(max(0.0, min(next_s, end) - time.monotonic()))
    return sent


if __name__ == "__main__":
    raise SystemExit(main())
