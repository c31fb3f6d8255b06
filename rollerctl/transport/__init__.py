"""Zenoh transport: session configuration, key expressions, typed pub/sub, service nodes.

One module per step of the data flow: :mod:`~rollerctl.transport.config` (a session under
the network rules), :mod:`~rollerctl.transport.keys` (where each message goes),
:mod:`~rollerctl.transport.pubsub` (encode on put; decode, check, keep the latest on
receive), :mod:`~rollerctl.transport.liveliness` (who is alive),
:mod:`~rollerctl.transport.owner` (the one session a receiver follows on a key) and
:mod:`~rollerctl.transport.node` (a service process). Everything is imported from here.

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
  ``state_grasp``, ``cmd_goal``, ``cmd_goal_cancel``, ``state_goal``,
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
- :class:`SessionOwner`: the owner of ``cmd/joints`` (sim, bridge) and of ``state/joints``
  (controller): the first identified sender, others ``foreign`` until its token goes.

Example (a service)::

    with Node("controller", config_from_args(args), args.prefix, status_provider=f) as node:
        twist = node.latest(node.keys.cmd_twist, Twist)
        pub = node.publisher(node.keys.cmd_joints)
        while not node.stop.wait(dt):
            ...
"""

from __future__ import annotations

from rollerctl.transport.config import (
    CONFIG_ENV,
    CONNECT_TIMEOUT_S,
    DEFAULT_ENDPOINT,
    DEFAULT_ENDPOINT_TRIES,
    DEFAULT_LISTEN,
    ENDPOINT_ENV,
    ConnectError,
    DefaultEndpoint,
    NetworkPolicyError,
    SessionConfig,
    ZenohConfigError,
    add_zenoh_arguments,
    bound_endpoints,
    check_loopback,
    config_from_args,
    default_endpoint,
    free_loopback_port,
    make_config,
    open_session,
)
from rollerctl.transport.keys import (
    DEFAULT_PREFIX,
    Keys,
)
from rollerctl.transport.liveliness import (
    NotAliveError,
    alive_components,
    token_up,
    wait_alive,
)
from rollerctl.transport.node import (
    STATUS_PERIOD_S,
    Node,
    StatusProvider,
)
from rollerctl.transport.owner import SessionOwner
from rollerctl.transport.pubsub import (
    Check,
    Latest,
    LatestByKey,
    MessagePublisher,
    publish,
    sender_of,
    subscribe_latest,
)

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
    "SessionOwner",
    "StatusProvider",
    "ZenohConfigError",
    "add_zenoh_arguments",
    "alive_components",
    "bound_endpoints",
    "check_loopback",
    "config_from_args",
    "default_endpoint",
    "free_loopback_port",
    "make_config",
    "open_session",
    "publish",
    "sender_of",
    "subscribe_latest",
    "token_up",
    "wait_alive",
]
