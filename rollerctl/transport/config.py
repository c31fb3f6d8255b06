"""Session configuration under the network rules: flags, endpoints, the default endpoint.

Every Zenoh session of the project is configured here, obeying the network rules of
``DESIGN.md``: mode ``peer``, UDP multicast scouting **off**, gossip scouting on, listen on
the given endpoints or ``tcp/127.0.0.1:0``, connect to the given endpoints. Endpoints given
on the command line or in code must be loopback (``127.0.0.0/8``, ``::1``, ``localhost``)
or unix sockets; other interfaces only come from an explicit ``--zenoh-config`` file (the
operator's choice, e.g. ``deploy/``). Multicast scouting is forced off even then. With no
endpoint and no config file, processes meet at :data:`DEFAULT_ENDPOINT` (the first listens
there, the others connect: :class:`DefaultEndpoint`, docs/protocol.md).
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import logging
import os
import random
import socket
from collections.abc import Sequence
from dataclasses import dataclass

import zenoh

from rollerctl.exceptions import RollerctlError, UsageError
from rollerctl.transport.keys import DEFAULT_PREFIX

__all__ = [
    "CONFIG_ENV",
    "CONNECT_TIMEOUT_S",
    "DEFAULT_ENDPOINT",
    "DEFAULT_ENDPOINT_TRIES",
    "DEFAULT_LISTEN",
    "ENDPOINT_ENV",
    "ConnectError",
    "DefaultEndpoint",
    "NetworkPolicyError",
    "SessionConfig",
    "ZenohConfigError",
    "add_zenoh_arguments",
    "bound_endpoints",
    "check_loopback",
    "config_from_args",
    "default_endpoint",
    "make_config",
    "open_session",
]

log = logging.getLogger("rollerctl.transport")

DEFAULT_LISTEN = "tcp/127.0.0.1:0"
#: Where processes started with no endpoint meet (docs/protocol.md, "A default loopback
#: endpoint"): not Zenoh's 7447, which a co-located zenohd or ROS 2 rmw_zenohd router holds.
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7457"
ENDPOINT_ENV = "ROLLERCTL_ENDPOINT"  # overrides DEFAULT_ENDPOINT (loopback only)
CONFIG_ENV = "ZENOH_CONFIG"  # a zenoh config file, as --zenoh-config
CONNECT_TIMEOUT_S = 3.0  # [s] a --connect endpoint not reached by then fails the process
DEFAULT_ENDPOINT_TRIES = 3  # listen-else-join rounds on the default endpoint
_CONNECT_RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
_LOCAL_PROTOCOLS = frozenset({"unixsock-stream", "unixpipe", "vsock"})


class NetworkPolicyError(UsageError):
    """An endpoint or configuration that the network rules of DESIGN.md forbid."""


class ZenohConfigError(UsageError):
    """A zenoh config file that cannot be read or parsed."""


class ConnectError(RollerctlError):
    """The session could not reach the endpoints it was told to connect to."""


#: Where the kernel reads its range of ephemeral ports (the source ports of outgoing TCP).
EPHEMERAL_RANGE_FILE = "/proc/sys/net/ipv4/ip_local_port_range"


def free_loopback_port(span: int = 10000) -> int:
    """A TCP port on 127.0.0.1, free now, below the kernel's ephemeral range.

    For a process started to listen on it. A port the OS hands out for ``bind(0)`` lies in
    the ephemeral range, the one outgoing connections take their source ports from: a client
    that retries a connection to it before the listener is up can get that very port as
    its own source port (a TCP self-connect) and hold it, and the listener then fails with
    "address already in use" (seen in CI: a controller started beside its sim). Below the
    range no outgoing connection takes it.

    Raises:
        OSError: no free port among 200 tries.
    """
    try:
        with open(EPHEMERAL_RANGE_FILE) as f:
            low = int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        low = 32768  # Linux's default
    first = max(1024, low - span)
    for _ in range(200):
        port = random.randrange(first, low)
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
            try:
                sock.bind(("127.0.0.1", port))
            except OSError:
                continue
        return port
    raise OSError(f"no free TCP port on 127.0.0.1 in {first}..{low - 1}")


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the connection flags every rollerctl process accepts.

    Args:
        parser: The command's parser.

    Returns:
        The same parser.
    """
    group = parser.add_argument_group(
        "zenoh",
        f"With none of --connect, --listen, --zenoh-config (nor ${CONFIG_ENV}), the process "
        f"meets the others at the default endpoint {DEFAULT_ENDPOINT} (${ENDPOINT_ENV} "
        "overrides it): the first process listens there, the others connect to it.",
    )
    group.add_argument(
        "--connect",
        "-e",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to connect to, e.g. tcp/127.0.0.1:7457 (repeatable, loopback only)",
    )
    group.add_argument(
        "--listen",
        "-l",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable, loopback only; default {DEFAULT_LISTEN})",
    )
    group.add_argument(
        "--wait-connect",
        action="store_true",
        help=f"keep retrying a --connect endpoint that cannot be reached (default: fail after "
        f"{CONNECT_TIMEOUT_S:g} s)",
    )
    group.add_argument(
        "--zenoh-config",
        default=None,
        metavar="FILE",
        help=f"zenoh JSON5 config file (default ${CONFIG_ENV}; the only way to use "
        "non-loopback interfaces)",
    )
    group.add_argument(
        "--prefix",
        default=DEFAULT_PREFIX,
        help=f"key expression prefix (default {DEFAULT_PREFIX})",
    )
    return parser


def check_loopback(endpoint: str) -> str:
    """Return ``endpoint`` if it is a loopback (or local socket) endpoint.

    Args:
        endpoint: A Zenoh endpoint ``proto/address[?metadata][#config]``.

    Returns:
        The endpoint, unchanged.

    Raises:
        NetworkPolicyError: Malformed, or not loopback.
    """
    locator = endpoint.split("#", 1)[0].split("?", 1)[0]
    protocol, sep, address = locator.partition("/")
    if not sep or not protocol or not address:
        raise NetworkPolicyError(f"malformed endpoint {endpoint!r}; expected e.g. {DEFAULT_LISTEN}")
    if protocol in _LOCAL_PROTOCOLS:
        return endpoint
    host, colon, port = address.rpartition(":")
    if not colon or not port.isdigit():
        raise NetworkPolicyError(f"endpoint {endpoint!r} has no port; e.g. {DEFAULT_LISTEN}")
    host = host.strip("[]")
    if host != "localhost":
        try:
            loopback = ipaddress.ip_address(host).is_loopback
        except ValueError:
            loopback = False
        if not loopback:
            raise NetworkPolicyError(
                f"endpoint {endpoint!r} is not loopback: only 127.0.0.1/::1 on the command "
                "line; other interfaces go in an explicit --zenoh-config file"
            )
    return endpoint


def default_endpoint() -> str:
    """The default meeting endpoint: ``$ROLLERCTL_ENDPOINT`` or :data:`DEFAULT_ENDPOINT`.

    Raises:
        NetworkPolicyError: ``$ROLLERCTL_ENDPOINT`` is not a loopback endpoint.
    """
    return check_loopback(os.environ.get(ENDPOINT_ENV) or DEFAULT_ENDPOINT)


def _endpoint_list(config: zenoh.Config, key: str) -> list[str] | None:
    try:
        value = json.loads(config.get_json(key))
    except Exception:
        return None
    return value if isinstance(value, list) else None


def make_config(
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: str | None = None,
    connect_timeout_s: float | None = None,
) -> zenoh.Config:
    """Build a session configuration that obeys the network rules.

    Args:
        connect: Endpoints to connect to (loopback only).
        listen: Endpoints to listen on (loopback only); ``tcp/127.0.0.1:0`` when empty and
            the config file lists none.
        config_file: Optional zenoh JSON5 file; its endpoints may be non-loopback. Its
            mode and endpoints are kept; multicast scouting is forced off.
        connect_timeout_s: With ``connect`` endpoints: opening the session fails (a
            ``zenoh.ZError``) if they cannot all be reached within this time. None: the
            session opens at once and keeps retrying them in the background.

    Returns:
        The configuration.

    Raises:
        NetworkPolicyError: A non-loopback endpoint in ``connect`` or ``listen``.
        ZenohConfigError: The config file cannot be read or parsed.
    """
    connect = [check_loopback(e) for e in connect]
    listen = [check_loopback(e) for e in listen]
    if config_file:
        try:
            config = zenoh.Config.from_file(config_file)
        except zenoh.ZError as error:
            raise ZenohConfigError(f"zenoh config {config_file}: {_first_line(error)}") from None
    else:
        config = zenoh.Config()
        config.insert_json5("mode", json.dumps("peer"))
        config.insert_json5("adminspace/enabled", "true")  # read back the bound endpoints
    file_listen = _endpoint_list(config, "listen/endpoints") if config_file else []
    file_connect = _endpoint_list(config, "connect/endpoints") if config_file else []
    if listen or file_listen == []:
        # file_listen None: a per-mode dict in the file, kept unless endpoints are given
        listen = (file_listen or []) + (listen or [DEFAULT_LISTEN])
        config.insert_json5("listen/endpoints", json.dumps(listen))
    if connect or file_connect == []:
        config.insert_json5("connect/endpoints", json.dumps((file_connect or []) + connect))
    if connect and connect_timeout_s is not None:
        config.insert_json5("connect/timeout_ms", str(round(connect_timeout_s * 1000)))
        config.insert_json5("connect/exit_on_failure", "true")
        config.insert_json5("connect/retry", json.dumps(_CONNECT_RETRY))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "true")
    return config


@dataclass(frozen=True)
class DefaultEndpoint:
    """The session plan when no endpoint is given: meet the others at one fixed endpoint.

    :func:`open_session` first listens on ``endpoint`` (the first process on the machine
    becomes the meeting point); if another process already holds it, the session listens
    on ``tcp/127.0.0.1:0`` and connects to it instead (gossip then links every pair of
    processes directly, so they keep talking if the first one exits, and reconnect to
    whichever process listens there next).
    """

    endpoint: str

    def listener(self) -> zenoh.Config:
        """The configuration of the process that holds the endpoint."""
        return make_config(listen=[self.endpoint])

    def joiner(self) -> zenoh.Config:
        """The configuration of a process that joins the one holding the endpoint."""
        return make_config(connect=[self.endpoint], connect_timeout_s=CONNECT_TIMEOUT_S)


#: What :func:`open_session` takes: a configuration, or the default-endpoint plan.
SessionConfig = zenoh.Config | DefaultEndpoint


def config_from_args(args: argparse.Namespace) -> SessionConfig:
    """The session plan of the flags of :func:`add_zenoh_arguments`.

    ``--zenoh-config`` (else ``$ZENOH_CONFIG``) gives the file; with no endpoint and no
    file, the :class:`DefaultEndpoint` plan. Command-line ``--connect`` endpoints must be
    reachable within :data:`CONNECT_TIMEOUT_S` unless ``--wait-connect``.

    Raises:
        NetworkPolicyError: A non-loopback endpoint.
        ZenohConfigError: An unreadable config file.
    """
    connect = list(getattr(args, "connect", None) or ())
    listen = list(getattr(args, "listen", None) or ())
    config_file = getattr(args, "zenoh_config", None) or os.environ.get(CONFIG_ENV) or None
    if not (connect or listen or config_file):
        return DefaultEndpoint(default_endpoint())
    wait = bool(getattr(args, "wait_connect", False))
    return make_config(
        connect=connect,
        listen=listen,
        config_file=config_file,
        connect_timeout_s=None if wait else CONNECT_TIMEOUT_S,
    )


def open_session(config: SessionConfig) -> zenoh.Session:
    """Open a Zenoh session and log the endpoints it listens on and connects to.

    Args:
        config: A configuration from :func:`make_config`, or a :class:`DefaultEndpoint`.

    Raises:
        ConnectError: A connect endpoint could not be reached in time, or the default
            endpoint is held by something that does not answer as Zenoh.
    """
    if isinstance(config, DefaultEndpoint):
        return _open_default(config)
    session = open_quietly(config)
    _log_endpoints(session, config)
    return session


def open_quietly(config: zenoh.Config) -> zenoh.Session:
    """:func:`open_session` for a configuration, without logging its endpoints (probes).

    Raises:
        ConnectError: A connect endpoint could not be reached in time.
    """
    try:
        return zenoh.open(config)
    except zenoh.ZError as error:
        connect = _endpoint_list(config, "connect/endpoints") or []
        listen = _endpoint_list(config, "listen/endpoints") or []
        hint = " Is the process at the other end running? --wait-connect keeps retrying."
        raise ConnectError(
            f"cannot open the Zenoh session: {_first_line(error)} (listen "
            f"{', '.join(listen) or '-'}; connect {', '.join(connect) or '-'})."
            + (hint if connect else "")
        ) from None


def _open_default(plan: DefaultEndpoint) -> zenoh.Session:
    """Listen on the default endpoint, or join the process that does (a few tries)."""
    errors: list[str] = []
    for _ in range(DEFAULT_ENDPOINT_TRIES):
        try:
            session = zenoh.open(plan.listener())
        except zenoh.ZError as error:  # held by another process: join it
            errors.append(_first_line(error))
        else:
            log.info("zenoh: listening on the default endpoint %s", plan.endpoint)
            return session
        config = plan.joiner()
        try:
            session = zenoh.open(config)
        except zenoh.ZError as error:  # its holder just exited, or it is not Zenoh
            errors.append(_first_line(error))
            continue
        _log_endpoints(session, config, "joined the default endpoint; ")
        return session
    raise ConnectError(
        f"the default endpoint {plan.endpoint} can neither be listened on nor joined "
        f"({'; '.join(errors[-2:])}). Another program may hold the port: set "
        f"{ENDPOINT_ENV}=tcp/127.0.0.1:PORT for every process, or pass --listen/--connect."
    )


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0].split(" at /", 1)[0] if text else type(error).__name__


def bound_endpoints(session: zenoh.Session) -> list[str]:
    """The locators the session listens on, as bound (a ``:0`` port resolved).

    Read from the session's own admin space (``@/<zid>/peer``); empty if the admin space
    is off (a config file that does not enable it).
    """
    zid = str(session.info.zid())
    for reply in session.get(f"@/{zid}/*", timeout=1.0):
        if reply.ok is None:
            continue
        try:
            info = json.loads(reply.ok.payload.to_bytes())
        except (ValueError, UnicodeDecodeError):
            continue  # metrics and graphs are not JSON
        if isinstance(info, dict) and isinstance(info.get("locators"), list):
            return [str(locator) for locator in info["locators"]]
    return []


def _log_endpoints(session: zenoh.Session, config: zenoh.Config, what: str = "") -> None:
    listening = bound_endpoints(session) or _endpoint_list(config, "listen/endpoints") or []
    connect = _endpoint_list(config, "connect/endpoints") or []
    log.info(
        "zenoh: %slistening on %s; connecting to %s",
        what,
        ", ".join(listening) or "-",
        ", ".join(connect) or "-",
    )
