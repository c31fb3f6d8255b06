"""``rollerctl mode NAME``: switch the manipulation configuration and wait until it is in force.

Usage::

    rollerctl mode HHx [--transition-timeout 15] [--no-wait] [--timeout 2]
        [--connect tcp/127.0.0.1:PORT] [--prefix rollerctl/hand0]

The mode is validated locally against :data:`rollerctl.configurations.MODES`, then published on
``{p}/cmd/mode`` as soon as a subscriber (the controller) matches (``--timeout``). The
command then follows ``{p}/status/controller`` (:mod:`rollerctl.controller_status`): the
goal accepted (the controller reports it as its goal; the command is re-sent every 0.5 s
until then), the transition's progress (a progress line on stderr), and the end: the goal
in force with the transition settled (exit 0), or a failure with the reason: a controller
fault, the controller stopping, another client's goal replacing this one, or
``--transition-timeout`` passing with the controller's last words. ``--no-wait`` only sends.

Exit codes: 0 reached (or sent, with ``--no-wait``), 1 not reached or nothing answers,
2 invalid arguments.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

from rollerctl.arguments import Parser, positive_float
from rollerctl.configurations import MODES
from rollerctl.controller_status import ControllerStatus, parse
from rollerctl.exceptions import UsageError, ValidationError
from rollerctl.messages import ModeCommand, Status
from rollerctl.transport import (
    Keys,
    Latest,
    MessagePublisher,
    add_zenoh_arguments,
    alive_components,
    config_from_args,
    open_session,
)

__all__ = ["POLL_S", "RESEND_S", "build_parser", "main"]

RESEND_S = 0.5  # [s] the command is re-sent this often until the controller accepts it
POLL_S = 0.05  # [s] status poll period


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    parser = Parser(
        prog="rollerctl mode",
        description="Switch the manipulation configuration (Table II; x = finger not used) "
        "and wait until it is in force.",
    )
    parser.add_argument("mode", metavar="MODE", help=f"one of {', '.join(MODES)}")
    parser.add_argument(
        "--timeout",
        type=positive_float,
        default=2.0,
        metavar="S",
        help="seconds to wait for a subscriber (default 2)",
    )
    parser.add_argument(
        "--transition-timeout",
        type=positive_float,
        default=15.0,
        metavar="S",
        help="seconds to wait for the configuration to be in force (default 15)",
    )
    parser.add_argument(
        "--no-wait", action="store_true", help="send the command and exit (no acknowledgement)"
    )
    return add_zenoh_arguments(parser)


def _error(text: str) -> None:
    print(f"rollerctl mode: error: {text}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl mode``."""
    args = build_parser().parse_args(argv)
    try:
        command = ModeCommand(mode=args.mode)
        keys = Keys(args.prefix)
        config = config_from_args(args)
    except (UsageError, ValidationError, ValueError) as error:
        _error(str(error))
        return 2
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    with open_session(config) as session:
        status = Latest(Status, source=keys.status("controller"))
        subscriber = session.declare_subscriber(keys.status("controller"), status)
        pub = MessagePublisher(session, keys.cmd_mode)
        try:
            if not pub.wait_matching(args.timeout):
                alive = sorted(alive_components(session, keys, timeout_s=0.5))
                seen = (
                    f"alive under {keys.prefix}: {', '.join(alive)}" if alive else "nothing alive"
                )
                _error(
                    f"nothing subscribes to {keys.cmd_mode} after {args.timeout:g} s ({seen}). "
                    "Is `rollerctl controller` running, with the same connection flags (none: "
                    "the default endpoint) and the same --prefix?"
                )
                return 1
            if args.no_wait:
                pub.put(command)
                time.sleep(0.05)  # let the sample leave before the session closes
                print(f"mode {command.mode} sent to {keys.cmd_mode}")
                return 0
            return _follow(pub, command, status, args.transition_timeout)
        finally:
            subscriber.undeclare()


class _ProgressLine:
    """One progress line on stderr: rewritten in place on a terminal, one line per change else."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self.last = ""

    def show(self, text: str) -> None:
        if text == self.last:
            return
        self.last = text
        print(
            ("\r\033[K" if self.tty else "") + text, end="" if self.tty else "\n", file=sys.stderr
        )
        sys.stderr.flush()

    def end(self) -> None:
        if self.tty and self.last:
            print(file=sys.stderr)


def _describe(mode: str, st: ControllerStatus, accepted: bool) -> str:
    step = "accepted" if accepted else "sent"
    return (
        f"mode {mode}: {step}; in force {st.active}, goal {st.goal}, "
        f"transition {100.0 * st.progress:.0f} %; {st.loop}; qp {st.qp}"
    )


def _follow(
    pub: MessagePublisher, command: ModeCommand, status: Latest[Status], timeout_s: float
) -> int:
    """Send until accepted, then follow the transition to its end; returns the exit code."""
    mode = command.mode
    start = time.monotonic()
    line = _ProgressLine()
    accepted = False
    sent_at = -1.0
    seen = 0  # status samples received before the first send do not count
    try:
        while True:
            now = time.monotonic()
            if not accepted and now - sent_at >= RESEND_S:
                if sent_at < 0:
                    seen = status.received
                pub.put(command)
                sent_at = now
            msg = status.get() if status.received > seen else None
            if msg is not None and msg.detail.startswith("stopped"):
                line.end()
                _error(f"the controller stopped before {mode} was in force: {msg.detail}")
                return 1
            if msg is not None and msg.state == "fault":
                line.end()
                _error(f"controller fault: {msg.detail}")
                return 1
            st = parse(msg) if msg is not None else None
            if msg is not None and st is not None:
                if accepted and st.goal != mode:
                    line.end()
                    _error(f"{mode} was replaced by another client's goal {st.goal}")
                    return 1
                accepted = accepted or st.goal == mode
                line.show(_describe(mode, st, accepted))
                if accepted and st.reached(mode):
                    line.end()
                    print(f"mode {mode} in force after {now - start:.1f} s")
                    return 0
            if now - start > timeout_s:
                line.end()
                last = f"last status/controller: {msg.detail!r}" if msg else "no status/controller"
                step = "was accepted but" if accepted else "was not accepted and"
                _error(f"{mode} {step} is not in force after {timeout_s:g} s ({last})")
                return 1
            time.sleep(POLL_S)
    except KeyboardInterrupt:
        line.end()
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
