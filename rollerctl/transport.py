"""Zenoh transport: session configuration, key expressions, typed pub/sub, service nodes.

Every Zenoh session of the project is configured here, obeying the network rules of
``DESIGN.md``: mode ``peer``, UDP multicast scouting **off**, gossip scouting on, listen on
the given endpoints or ``tcp/127.0.0.1:0``, connect to the given endpoints. Endpoints given
on the command line or in code must be loopback (``127.0.0.0/8``, ``::1``, ``localhost``)
or unix sockets; other interfaces only come from an explicit ``--zenoh-config`` file (the
operator's choice, e.g. ``deploy/``). Multicast scouting is forced off even then.

With no endpoint and no config file, processes meet at :data:`DEFAULT_ENDPOINT`
(``tcp/127.0.0.1:7457``, or ``$ROLLERCTL_ENDPOINT``): the first one listens there, the
others connect to it (:class:`DefaultEndpoint`, docs/protocol.md). Every opened session
logs the endpoints it listens on (as bound) and connects to.

Public API:

- ``add_zenoh_arguments(parser)``: ``--connect EP`` / ``--listen EP`` (repeatable),
  ``--wait-connect``, ``--zenoh-config FILE`` (default ``$ZENOH_CONFIG``), ``--prefix P``
  (default :data:`DEFAULT_PREFIX`).
- ``make_config(connect=(), listen=(), config_file=None, connect_timeout_s=None)``;
  ``config_from_args(args) -> zenoh.Config | DefaultEndpoint``;
  ``open_session(config) -> zenoh.Session`` (raises :class:`ConnectError`).
  Raises :class:`NetworkPolicyError` for a non-loopback endpoint,
  :class:`ZenohConfigError` for an unreadable config file.
- ``Keys(prefix)``: every key expression (``cmd_twist``, ``cmd_mode``, ``cmd_joints``,
  ``state_joints``, ``state_object``, ``sim_object``, ``state_object_measured``,
  ``status(component)``, ``alive(component)``, ``status_all``, ``alive_all``).
- ``publish(session, key, msg)`` and :class:`MessagePublisher` (``.put(msg)``): encode
  and send with encoding ``application/json``.
- :class:`Latest`: a subscriber callback that decodes into one message type and keeps the
  latest valid sample with its local receive time (``time.monotonic()``); rejects are counted
  in a :class:`rollerctl.messages.RejectCounter`. Never blocks the Zenoh thread.
  ``get()``, ``get_with_time()``, ``get_fresh(max_age_s)`` (None when stale), ``age_s()``,
  ``wait(timeout_s)``; ``subscribe_latest(session, key, MsgType, rejects) -> (Latest,
  Subscriber)``.
- :class:`LatestByKey`: the same per key expression (for wildcards such as ``status_all``).
- :class:`Node`: context manager for a service process: session, liveliness token
  ``{p}/alive/{component}``, ``{p}/status/{component}`` at ~2 Hz from a status provider,
  SIGTERM/SIGINT handlers that set ``node.stop``, orderly close.
- ``alive_components(session, keys, timeout_s)`` (one liveliness query),
  ``wait_alive(session, keys, components, timeout_s)`` (raises :class:`NotAliveError`) and
  ``token_up(config, key, wait_s)`` (is another process's token up? from a short session).
- ``sender_of(sample)``: the Zenoh id of the publishing session (source info), "" if none.

Example (a service)::

    with Node("controller", config_from_args(args), args.prefix, status_provider=f) as node:
        twist = node.latest(node.keys.cmd_twist, Twist)
        pub = node.publisher(node.keys.cmd_joints)
        while not node.stop.wait(dt):
            ...
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import logging
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from types import FrameType
from typing import Any, Generic, TypeVar

import msgspec
import zenoh

from rollerctl.exceptions import RollerctlError, UsageError, ValidationError
from rollerctl.messages import STAMP_WINDOWS, RejectCounter, Status, decode, encode

__all__ = [
    "CONFIG_ENV",
    "CONNECT_TIMEOUT_S",
    "DEFAULT_ENDPOINT",
    "DEFAULT_ENDPOINT_TRIES",
    "DEFAULT_LISTEN",
    "DEFAULT_PREFIX",
    "ENDPOINT_ENV",
    "STATUS_PERIOD_S",
    "Check",
    "ConnectError",
    "DefaultEndpoint",
    "Keys",
    "Latest",
    "LatestByKey",
    "MessagePublisher",
    "NetworkPolicyError",
    "Node",
    "NotAliveError",
    "SessionConfig",
    "StatusProvider",
    "ZenohConfigError",
    "add_zenoh_arguments",
    "alive_components",
    "bound_endpoints",
    "check_loopback",
    "config_from_args",
    "default_endpoint",
    "make_config",
    "open_session",
    "publish",
    "sender_of",
    "subscribe_latest",
    "token_up",
    "wait_alive",
]

DEFAULT_PREFIX = "rollerctl/hand0"
DEFAULT_LISTEN = "tcp/127.0.0.1:0"
#: Where processes started with no endpoint meet (docs/protocol.md, "A default loopback
#: endpoint"): not Zenoh's 7447, which a co-located zenohd or ROS 2 rmw_zenohd router holds.
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7457"
ENDPOINT_ENV = "ROLLERCTL_ENDPOINT"  # overrides DEFAULT_ENDPOINT (loopback only)
CONFIG_ENV = "ZENOH_CONFIG"  # a zenoh config file, as --zenoh-config
CONNECT_TIMEOUT_S = 3.0  # [s] a --connect endpoint not reached by then fails the process
DEFAULT_ENDPOINT_TRIES = 3  # listen-else-join rounds on the default endpoint
_CONNECT_RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
STATUS_PERIOD_S = 0.5  # [s] status publication period (~2 Hz)
_LOCAL_PROTOCOLS = frozenset({"unixsock-stream", "unixpipe", "vsock"})
_KEY_FORBIDDEN = frozenset("*$#?@ ")

log = logging.getLogger(__name__)

M = TypeVar("M", bound=msgspec.Struct)
#: A receive-side check of a decoded message: ``check(msg, sender, receive_time_s)`` returns
#: None to keep it, or ``(reason, detail)`` to reject it (counted in the RejectCounter).
Check = Callable[[M, str, float], "tuple[str, str] | None"]


class NetworkPolicyError(UsageError):
    """An endpoint or configuration that the network rules of DESIGN.md forbid."""


class ZenohConfigError(UsageError):
    """A zenoh config file that cannot be read or parsed."""


class ConnectError(RollerctlError):
    """The session could not reach the endpoints it was told to connect to."""


class NotAliveError(RollerctlError, TimeoutError):
    """Components whose liveliness token did not appear in time; ``missing`` names them."""

    def __init__(self, missing: Iterable[str], timeout_s: float) -> None:
        self.missing = tuple(sorted(missing))
        self.timeout_s = timeout_s
        super().__init__(f"not alive after {timeout_s:g} s: {', '.join(self.missing)}")


# --------------------------------------------------------------------------- config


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
            first_line = str(error).splitlines()[0] if str(error) else type(error).__name__
            raise ZenohConfigError(f"zenoh config {config_file}: {first_line}") from None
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
    try:
        session = zenoh.open(config)
    except zenoh.ZError as error:
        connect = _endpoint_list(config, "connect/endpoints") or []
        listen = _endpoint_list(config, "listen/endpoints") or []
        hint = " Is the process at the other end running? --wait-connect keeps retrying."
        raise ConnectError(
            f"cannot open the Zenoh session: {_first_line(error)} (listen "
            f"{', '.join(listen) or '-'}; connect {', '.join(connect) or '-'})."
            + (hint if connect else "")
        ) from None
    _log_endpoints(session, config)
    return session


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


# --------------------------------------------------------------------------- keys


class Keys:
    """Every key expression of the protocol, under one prefix."""

    def __init__(self, prefix: str = DEFAULT_PREFIX) -> None:
        prefix = prefix.strip("/")
        if not prefix or _KEY_FORBIDDEN.intersection(prefix) or "//" in prefix:
            raise ValueError(f"invalid key prefix {prefix!r}: no wildcards, spaces or '//'")
        self.prefix = prefix
        self.cmd_twist = f"{prefix}/cmd/twist"
        self.cmd_mode = f"{prefix}/cmd/mode"
        self.cmd_joints = f"{prefix}/cmd/joints"
        self.state_joints = f"{prefix}/state/joints"
        self.state_object = f"{prefix}/state/object"
        self.sim_object = f"{prefix}/sim/object"
        self.state_object_measured = f"{prefix}/state/object_measured"
        self.state_grasp = f"{prefix}/state/grasp"
        self.status_all = f"{prefix}/status/*"
        self.alive_all = f"{prefix}/alive/*"

    def status(self, component: str) -> str:
        """Status key of one component."""
        return f"{self.prefix}/status/{component}"

    def alive(self, component: str) -> str:
        """Liveliness token key of one component."""
        return f"{self.prefix}/alive/{component}"

    @staticmethod
    def component_of(key: str) -> str:
        """Last chunk of a ``status/...`` or ``alive/...`` key: the component name."""
        return str(key).rsplit("/", 1)[-1]

    def __repr__(self) -> str:
        return f"Keys({self.prefix!r})"


# --------------------------------------------------------------------------- pub/sub


def publish(session: zenoh.Session, key: str, msg: msgspec.Struct) -> None:
    """Encode ``msg`` and put it on ``key`` (encoding ``application/json``)."""
    session.put(key, encode(msg), encoding=zenoh.Encoding.APPLICATION_JSON)


class MessagePublisher:
    """A declared publisher that sends typed messages."""

    def __init__(self, session: zenoh.Session, key: str, **options: Any) -> None:
        self.key = key
        self._publisher = session.declare_publisher(
            key, encoding=zenoh.Encoding.APPLICATION_JSON, **options
        )
        self._source_id = self._publisher.id
        self._sequence = 0

    def put(self, msg: msgspec.Struct) -> None:
        """Encode and send one message, with this publisher's source info (see sender_of)."""
        self._sequence += 1
        self._publisher.put(
            encode(msg), source_info=zenoh.SourceInfo(self._source_id, self._sequence)
        )

    @property
    def matching(self) -> bool:
        """Whether at least one subscriber currently matches this key."""
        status = self._publisher.matching_status
        return bool(getattr(status, "matching", status))

    def wait_matching(self, timeout_s: float, poll_s: float = 0.02) -> bool:
        """Wait until a subscriber matches; returns whether one did within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while not self.matching:
            if time.monotonic() >= deadline:
                return False
            time.sleep(poll_s)
        return True

    def undeclare(self) -> None:
        """Undeclare the publisher."""
        self._publisher.undeclare()


def sender_of(sample: zenoh.Sample) -> str:
    """Zenoh id of the session that published ``sample`` ("" when it carries no source info).

    :class:`MessagePublisher` attaches its source info (publisher id and sequence number) to
    every put; the sim and the bridge identify the owner of ``cmd/joints`` by it.
    """
    info = sample.source_info
    if info is None or info.source_id is None:
        return ""
    return str(info.source_id.zid)


def _decode_sample(
    sample: zenoh.Sample, msg_type: type[M], rejects: RejectCounter, source: str = ""
) -> tuple[str, M] | None:
    """``(key, message)`` of a PUT sample, or None (a DELETE, or a counted reject)."""
    if sample.kind != zenoh.SampleKind.PUT:
        return None
    key = str(sample.key_expr)
    try:
        return key, decode(msg_type, sample.payload.to_bytes())
    except ValidationError as error:
        rejects.reject_error(error, source or key)
    except Exception as error:  # decode() wraps its own; this is the last line of defence
        rejects.reject("decode_error", repr(error)[:200], source or key)
    return None


class Latest(Generic[M]):
    """Subscriber callback keeping the latest valid message of one type.

    Pass the instance as the handler of ``session.declare_subscriber``. The callback only
    decodes, applies the optional ``check`` (e.g. :class:`StampWindow`, the sim's and the
    bridge's :class:`rollerctl.command_gate.CommandGate`) and swaps a reference under a
    lock: it never blocks the Zenoh thread. Nothing in it can raise into Zenoh: every
    exception while decoding or checking is a counted reject (``decode_error``,
    ``check_error``).

    Attributes:
        received: Valid samples received so far.
        rejected: Invalid samples so far (also counted by reason in ``rejects``).
    """

    def __init__(
        self,
        msg_type: type[M],
        rejects: RejectCounter | None = None,
        source: str = "",
        check: Check[M] | None = None,
    ) -> None:
        self.msg_type = msg_type
        self.rejects = rejects if rejects is not None else RejectCounter()
        self.source = source
        self.check = check
        self.received = 0
        self.rejected = 0
        self._lock = threading.Lock()
        self._new = threading.Condition(self._lock)
        self._msg: M | None = None
        self._time_s = 0.0
        self._key = ""

    def __call__(self, sample: zenoh.Sample) -> None:
        """Zenoh callback: decode, keep if valid, count if not."""
        decoded = _decode_sample(sample, self.msg_type, self.rejects, self.source)
        if decoded is None:
            if sample.kind == zenoh.SampleKind.PUT:
                with self._lock:
                    self.rejected += 1
            return
        key, msg = decoded
        now = time.monotonic()
        if self.check is not None and self._refused(self.check, msg, sample, now, key):
            return
        with self._lock:
            self._msg, self._time_s, self._key = msg, now, key
            self.received += 1
            self._new.notify_all()

    def _refused(
        self, check: Check[M], msg: M, sample: zenoh.Sample, now_s: float, key: str
    ) -> bool:
        """Apply ``check``; a refusal (or a check that raises) is counted under its reason."""
        try:
            verdict = check(msg, sender_of(sample), now_s)
        except Exception as error:
            verdict = ("check_error", repr(error)[:200])
        if verdict is None:
            return False
        self.rejects.reject(verdict[0], verdict[1], self.source or key)
        with self._lock:
            self.rejected += 1
        return True

    def get(self) -> M | None:
        """The latest valid message, or None if none has arrived."""
        with self._lock:
            return self._msg

    def get_with_time(self) -> tuple[M | None, float]:
        """The latest message and its local receive time [s] (``time.monotonic()``)."""
        with self._lock:
            return self._msg, self._time_s

    def age_s(self, now_s: float | None = None) -> float:
        """Seconds since the latest valid message arrived (``inf`` if none)."""
        with self._lock:
            if self._msg is None:
                return float("inf")
            t = self._time_s
        return (time.monotonic() if now_s is None else now_s) - t

    def get_fresh(self, max_age_s: float, now_s: float | None = None) -> M | None:
        """The latest message if it arrived at most ``max_age_s`` ago, else None (stale)."""
        with self._lock:
            msg, t = self._msg, self._time_s
        if msg is None:
            return None
        now = time.monotonic() if now_s is None else now_s
        return msg if now - t <= max_age_s else None

    def wait(self, timeout_s: float, newer_than: int = 0) -> M | None:
        """Block (not in a Zenoh callback!) until ``received > newer_than``, or timeout.

        Args:
            timeout_s: Maximum wait [s].
            newer_than: Value of ``received`` to exceed; 0 waits for the first message.

        Returns:
            The latest message, or None on timeout.
        """
        with self._new:
            self._new.wait_for(lambda: self.received > newer_than, timeout=timeout_s)
            return self._msg if self.received > newer_than else None


class LatestByKey(Generic[M]):
    """Latest valid message per key expression (use with wildcard keys, e.g. statuses)."""

    def __init__(self, msg_type: type[M], rejects: RejectCounter | None = None) -> None:
        self.msg_type = msg_type
        self.rejects = rejects if rejects is not None else RejectCounter()
        self._lock = threading.Lock()
        self._latest: dict[str, tuple[M, float]] = {}

    def __call__(self, sample: zenoh.Sample) -> None:
        """Zenoh callback: decode, keep per key if valid, count if not."""
        decoded = _decode_sample(sample, self.msg_type, self.rejects)
        if decoded is None:
            return
        key, msg = decoded
        now = time.monotonic()
        with self._lock:
            self._latest[key] = (msg, now)

    def snapshot(self) -> dict[str, tuple[M, float]]:
        """Copy of ``{key: (message, receive time [s, monotonic])}``."""
        with self._lock:
            return dict(self._latest)


def subscribe_latest(
    session: zenoh.Session,
    key: str,
    msg_type: type[M],
    rejects: RejectCounter | None = None,
) -> tuple[Latest[M], zenoh.Subscriber]:
    """Declare a subscriber on ``key`` that keeps the latest valid ``msg_type``.

    Returns:
        The :class:`Latest` holder and the subscriber (keep it; undeclare it to stop).
    """
    latest = Latest(msg_type, rejects, source=key)
    return latest, session.declare_subscriber(key, latest)


# --------------------------------------------------------------------------- liveliness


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

    try:
        session = zenoh.open(config)
    except zenoh.ZError as error:
        connect = ", ".join(_endpoint_list(config, "connect/endpoints") or []) or "-"
        raise ConnectError(
            f"cannot open the Zenoh session: {_first_line(error)} (connect {connect}). Is the "
            "process at the other end running? --wait-connect keeps retrying."
        ) from None
    with session:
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


# --------------------------------------------------------------------------- node


StatusProvider = Callable[[], Status]


class Node:
    """A service process on Zenoh: session, liveliness, status, signals, orderly close.

    On ``__enter__``: opens the session, declares the liveliness token
    ``{p}/alive/{component}``, starts the status thread (``{p}/status/{component}`` every
    ``status_period_s``, from ``status_provider()`` or a plain ``ok``; the node's reject
    counts are merged into the counters as ``rejected_<reason>``), and, from the main
    thread, installs SIGTERM/SIGINT handlers that set :attr:`stop` (a second signal
    raises ``KeyboardInterrupt``). On ``__exit__``: stops the status thread, publishes a
    last status (``detail="stopped"``), undeclares subscribers, publishers and the token,
    closes the session and restores the signal handlers.

    Attributes:
        component: Component name (``controller``, ``sim``, ``bridge``, ...).
        keys: The :class:`Keys` of the prefix.
        session: The open session (inside the ``with`` block).
        stop: Set when the process should exit.
        rejects: The node's :class:`RejectCounter`, shared by :meth:`latest`.
    """

    def __init__(
        self,
        component: str,
        config: SessionConfig,
        prefix: str = DEFAULT_PREFIX,
        status_provider: StatusProvider | None = None,
        status_period_s: float = STATUS_PERIOD_S,
        install_signal_handlers: bool = True,
    ) -> None:
        Status(component=component, state="ok")  # validates the name
        self.component = component
        self.keys = Keys(prefix)
        self.config = config
        self.status_provider = status_provider
        self.status_period_s = status_period_s
        self.stop = threading.Event()
        self.rejects = RejectCounter(logging.getLogger(f"rollerctl.{component}.rejects"))
        self.session: zenoh.Session | None = None
        self._install_signals = install_signal_handlers
        self._token: zenoh.LivelinessToken | None = None
        self._declared: list[Any] = []
        self._status_pub: MessagePublisher | None = None
        self._status_thread: threading.Thread | None = None
        self._previous_handlers: dict[int, Any] = {}

    # -- lifecycle

    def __enter__(self) -> Node:
        self.session = open_session(self.config)
        try:
            self._token = self.session.liveliness().declare_token(self.keys.alive(self.component))
            self._status_pub = MessagePublisher(self.session, self.keys.status(self.component))
            if self._install_signals and threading.current_thread() is threading.main_thread():
                for signum in (signal.SIGTERM, signal.SIGINT):
                    self._previous_handlers[signum] = signal.signal(signum, self._on_signal)
            self._status_thread = threading.Thread(
                target=self._status_loop, name=f"{self.component}-status", daemon=True
            )
            self._status_thread.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the status thread, undeclare everything, close the session (idempotent)."""
        self.stop.set()
        if self._status_thread is not None:
            self._status_thread.join(timeout=2.0)
            self._status_thread = None
            self._publish_status(final=True)
        for entity in reversed(self._declared):
            _quietly(entity.undeclare)
        self._declared.clear()
        if self._status_pub is not None:
            _quietly(self._status_pub.undeclare)
            self._status_pub = None
        if self._token is not None:
            _quietly(self._token.undeclare)
            self._token = None
        if self.session is not None:
            _quietly(self.session.close)
            self.session = None
        for signum, handler in self._previous_handlers.items():
            signal.signal(signum, handler)
        self._previous_handlers.clear()

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        if self.stop.is_set():
            raise KeyboardInterrupt
        log.info("%s: signal %d, stopping", self.component, signum)
        self.stop.set()

    def request_stop(self) -> None:
        """Ask the node's loops to exit (same as SIGTERM)."""
        self.stop.set()

    # -- helpers

    def _session(self) -> zenoh.Session:
        if self.session is None:
            raise RollerctlError(f"node {self.component!r} is not open (use `with Node(...)`)")
        return self.session

    def publisher(self, key: str, **options: Any) -> MessagePublisher:
        """Declare a typed publisher, undeclared when the node closes."""
        pub = MessagePublisher(self._session(), key, **options)
        self._declared.append(pub)
        return pub

    def latest(self, key: str, msg_type: type[M], check: Check[M] | None = None) -> Latest[M]:
        """Subscribe to ``key``, keeping the latest valid ``msg_type`` (rejects counted).

        ``check`` defaults to :data:`rollerctl.messages.STAMP_WINDOWS` for the type (a
        :class:`Twist` outside its stamp window is rejected as ``stale``/``future``).
        """
        if check is None:
            check = STAMP_WINDOWS.get(msg_type)
        latest = Latest(msg_type, self.rejects, source=key, check=check)
        self._declared.append(self._session().declare_subscriber(key, latest))
        return latest

    def watch_alive(
        self, component: str, callback: Callable[[zenoh.Sample], None]
    ) -> zenoh.Subscriber:
        """Liveliness subscriber on ``{p}/alive/{component}`` (history: a token up now is seen)."""
        sub = (
            self._session()
            .liveliness()
            .declare_subscriber(self.keys.alive(component), callback, history=True)
        )
        self._declared.append(sub)
        return sub

    def subscribe(self, key: str, callback: Callable[[zenoh.Sample], None]) -> zenoh.Subscriber:
        """Declare a raw subscriber (the callback must not block)."""
        sub = self._session().declare_subscriber(key, callback)
        self._declared.append(sub)
        return sub

    def wait_alive(self, components: Iterable[str], timeout_s: float) -> None:
        """:func:`wait_alive` on this node's session and prefix (raises NotAliveError)."""
        wait_alive(self._session(), self.keys, components, timeout_s)

    def status_message(
        self, state: str = "ok", detail: str = "", counters: dict[str, float] | None = None
    ) -> Status:
        """A :class:`Status` of this component, stamped now (for status providers)."""
        return Status(
            component=self.component, state=state, detail=detail, counters=dict(counters or {})
        )

    # -- status

    def _current_status(self) -> Status:
        if self.status_provider is None:
            status = self.status_message()
        else:
            try:
                status = self.status_provider()
            except Exception as error:
                status = self.status_message("fault", f"status provider failed: {error!r}")
        for reason, count in self.rejects.counts().items():
            status.counters.setdefault(f"rejected_{reason}", count)
        return status

    def _publish_status(self, final: bool = False) -> None:
        if self._status_pub is None:
            return
        status = self._current_status()
        if final:
            status.detail = "stopped" if not status.detail else f"stopped; {status.detail}"
        try:
            self._status_pub.put(status)
        except Exception as error:
            log.warning("%s: status publish failed: %r", self.component, error)

    def _status_loop(self) -> None:
        while True:
            self._publish_status()
            if self.stop.wait(self.status_period_s):
                return


def _quietly(action: Callable[[], object]) -> None:
    try:
        action()
    except Exception as error:
        log.debug("ignored while closing: %r", error)
