"""Liveliness: which components are alive under a prefix, and waiting for them."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterable

import zenoh

from rollerctl.exceptions import RollerctlError
from rollerctl.transport.config import (
    DEFAULT_LISTEN,
    DefaultEndpoint,
    SessionConfig,
    make_config,
    open_quietly,
)
from rollerctl.transport.keys import Keys

__all__ = ["NotAliveError", "alive_components", "token_up", "wait_alive"]


class NotAliveError(RollerctlError, TimeoutError):
    """Components whose liveliness token did not appear in time; ``missing`` names them."""

    def __init__(self, missing: Iterable[str], timeout_s: float) -> None:
        self.missing = tuple(sorted(missing))
        self.timeout_s = timeout_s
        super().__init__(f"not alive after {timeout_s:g} s: {', '.join(self.missing)}")


def alive_components(session: zenoh.Session, keys: Keys, timeout_s: float = 1.0) -> set[str]:
    """Components whose liveliness token is present now (one liveliness query)."""
    alive: set[str] = set()
    for reply in session.liveliness().get(keys.alive_all, timeout=timeout_s):
        if reply.ok is not None:
            alive.add(Keys.component_of(reply.ok.key_expr))
    return alive


def token_up(config: SessionConfig, key: str, wait_s: float = 0.5) -> bool:
    """Whether a liveliness token on ``key`` is up, seen from a short-lived session.

    For a process that must not start beside another one (a second controller under the
    same prefix): opens a session with ``config`` (the :class:`DefaultEndpoint` plan: one
    that joins the default endpoint, whoever holds it), watches ``key`` with history for up
    to ``wait_s`` (time for the links and gossip to come up) and closes it.

    Raises:
        ConnectError: A connect endpoint could not be reached in time.
    """
    seen = threading.Event()
    if isinstance(config, DefaultEndpoint):
        config = make_config(connect=[config.endpoint])  # nobody holds it: nothing is up
    # the probe must not take the process's own listening port
    config.insert_json5("listen/endpoints", json.dumps([DEFAULT_LISTEN]))

    def on_token(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            seen.set()

    with open_quietly(config) as session:
        subscriber = session.liveliness().declare_subscriber(key, on_token, history=True)
        try:
            return seen.wait(wait_s)
        finally:
            subscriber.undeclare()


def wait_alive(
    session: zenoh.Session,
    keys: Keys,
    components: Iterable[str],
    timeout_s: float,
) -> None:
    """Wait until every component's liveliness token ``{p}/alive/{component}`` is present.

    Args:
        session: An open session.
        keys: The key set (prefix).
        components: Component names, e.g. ``("sim", "controller")``.
        timeout_s: Maximum wait [s].

    Raises:
        NotAliveError: Some components were not alive within ``timeout_s``.
    """
    wanted = set(components)
    alive: set[str] = set()
    changed = threading.Condition()

    def on_token(sample: zenoh.Sample) -> None:
        name = Keys.component_of(sample.key_expr)
        with changed:
            if sample.kind == zenoh.SampleKind.PUT:
                alive.add(name)
            else:
                alive.discard(name)
            changed.notify_all()

    subscriber = session.liveliness().declare_subscriber(keys.alive_all, on_token, history=True)
    try:
        deadline = time.monotonic() + timeout_s
        with changed:
            while not wanted <= alive:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise NotAliveError(wanted - alive, timeout_s)
                changed.wait(min(remaining, 0.1))
    finally:
        subscriber.undeclare()
