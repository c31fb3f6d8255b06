"""``rollerctl mode NAME``: switch the manipulation configuration (paper Table II).

Usage::

    rollerctl mode VVV [--timeout 2] [--connect tcp/127.0.0.1:PORT] [--prefix rollerctl/hand0]

The mode is validated locally against :data:`rollerctl.messages.MODES`, then published
once on ``{p}/cmd/mode`` as soon as a subscriber (the controller) matches. If nothing
subscribes within ``--timeout`` the command exits 1 and says why.

Exit codes: 0 sent, 1 nothing answers, 2 invalid arguments.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

from rollerctl.configurations import MODES
from rollerctl.exceptions import UsageError, ValidationError
from rollerctl.messages import ModeCommand
from rollerctl.transport import (
    Keys,
    MessagePublisher,
    add_zenoh_arguments,
    alive_components,
    config_from_args,
    open_session,
)


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    parser = argparse.ArgumentParser(
        prog="rollerctl mode",
        description="Switch the manipulation configuration (Table II; x = finger not used).",
    )
    parser.add_argument("mode", metavar="MODE", help=f"one of {', '.join(MODES)}")
    parser.add_argument(
        "--timeout",
        type=float,
        default=2.0,
        metavar="S",
        help="seconds to wait for a subscriber (default 2)",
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
        pub = MessagePublisher(session, keys.cmd_mode)
        if not pub.wait_matching(args.timeout):
            alive = sorted(alive_components(session, keys, timeout_s=0.5))
            seen = f"alive under {keys.prefix}: {', '.join(alive)}" if alive else "nothing alive"
            _error(
                f"nothing subscribes to {keys.cmd_mode} after {args.timeout:g} s ({seen}). "
                "Is `rollerctl controller` running, with the same connection flags (none: "
                "the default endpoint) and the same --prefix?"
            )
            return 1
        pub.put(command)
        time.sleep(0.05)  # let the sample leave before the session closes
    print(f"mode {command.mode} sent to {keys.cmd_mode}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
