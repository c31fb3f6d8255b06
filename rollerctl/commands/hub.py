"""``rollerctl hub``: a Zenoh router that holds no keys, the hub of the robot LAN layout.

With ``deploy/zenoh/hub-lan.json5`` (router, TLS, user/password, default-deny access
control) every process of the hand, the bridge or the sim included, is a *client* of this
router and is bound by its role's rules: a router's own session is inside it, and its
publications cross no rule, so the hub must be a process that publishes nothing
(``docs/deploy.md``). It opens the session, tells systemd it is ready, feeds the watchdog
and closes on SIGTERM/SIGINT.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
import time

from rollerctl.systemd import WATCHDOG_PERIOD_S, SystemdNotifier
from rollerctl.transport import make_config, open_session

__all__ = ["build_parser", "main"]

log = logging.getLogger("rollerctl.hub")


def build_parser() -> argparse.ArgumentParser:
    """The ``rollerctl hub`` argument parser."""
    parser = argparse.ArgumentParser(prog="rollerctl hub", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--zenoh-config",
        required=True,
        metavar="FILE",
        help="the router's Zenoh config (deploy/zenoh/hub-lan.json5)",
    )
    parser.add_argument("--log-level", default="INFO", help="logging level")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the router until SIGTERM/SIGINT."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(
        level=getattr(logging, str(args.log_level).upper(), logging.INFO),
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    notifier = SystemdNotifier()
    with open_session(make_config(config_file=args.zenoh_config)):
        log.info("hub up")
        notifier.ready()
        while not stop.wait(WATCHDOG_PERIOD_S):
            notifier.kick(time.monotonic())
        notifier.stopping()
    log.info("hub stopped")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
