"""Shared fixtures: free loopback ports and a Zenoh hub session (multicast off, loopback).

- ``model``: the hand model (one per session).
- ``free_port``: a TCP port on 127.0.0.1 that was free a moment ago.
- ``zenoh_hub``: an open session listening on ``tcp/127.0.0.1:PORT``; other sessions and
  subprocesses join with ``--connect hub.endpoint`` (see :class:`ZenohHub`).
- ``ZenohHub(port)`` / ``open_peer(*connect)``: the same, as plain helpers.
- Every test runs with ``$ROLLERCTL_ENDPOINT`` set to a free port and without
  ``$ZENOH_CONFIG`` (autouse): a process started with no flags never touches the fixed
  default endpoint, so two runs never collide; ``default_endpoint`` is that endpoint.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

import pytest
import zenoh

from rollerctl.control import DEFAULT_SETTINGS, ControllerSettings
from rollerctl.model import HandModel
from rollerctl.transport import CONFIG_ENV, ENDPOINT_ENV, free_loopback_port, make_config


def find_free_port() -> int:
    """A TCP port on 127.0.0.1 that is free now, below the ephemeral range."""
    return free_loopback_port()


def open_peer(*connect: str, listen: tuple[str, ...] = ()) -> zenoh.Session:
    """A peer session (multicast off) connecting to ``connect`` and listening on loopback."""
    return zenoh.open(make_config(connect=connect, listen=listen))


class ZenohHub:
    """A session listening on ``tcp/127.0.0.1:port`` that others connect to."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.endpoint = f"tcp/127.0.0.1:{port}"
        self.session = zenoh.open(make_config(listen=[self.endpoint]))

    def peer(self) -> zenoh.Session:
        """Open another session connected to this hub (close it yourself)."""
        return open_peer(self.endpoint)

    def args(self) -> list[str]:
        """CLI flags that join this hub."""
        return ["--connect", self.endpoint]

    def close(self) -> None:
        """Close the hub session."""
        self.session.close()


@pytest.fixture(scope="session")
def model() -> HandModel:
    """The hand model, loaded once (tests that write its data re-update it first)."""
    return HandModel()


@pytest.fixture
def unshaped() -> ControllerSettings:
    """Controller settings that hand the QP the user's twist as it comes (no bound, no ramp)."""
    return replace(
        DEFAULT_SETTINGS,
        twist_bound_fraction=1e3,
        max_linear_accel_m_s2=1e6,
        max_angular_accel_rad_s2=1e6,
    )


@pytest.fixture
def free_port() -> int:
    """A free TCP port on 127.0.0.1."""
    return find_free_port()


@pytest.fixture
def zenoh_hub(free_port: int) -> Iterator[ZenohHub]:
    """A Zenoh hub session on a free loopback port, closed after the test."""
    hub = ZenohHub(free_port)
    try:
        yield hub
    finally:
        hub.close()


@pytest.fixture(autouse=True)
def default_endpoint(monkeypatch: pytest.MonkeyPatch) -> str:
    """This test's default meeting endpoint (a free port); subprocesses inherit it."""
    endpoint = f"tcp/127.0.0.1:{find_free_port()}"
    monkeypatch.setenv(ENDPOINT_ENV, endpoint)
    monkeypatch.delenv(CONFIG_ENV, raising=False)
    return endpoint
