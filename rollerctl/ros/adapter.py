"""``rollerctl ros``: the hand as a ROS 2 node on the same wire (rmw_zenoh conventions).

Usage::

    rollerctl ros [--namespace /rollerctl] [--node roller_grasper] [--domain-id N]
        [--ros-router tcp/127.0.0.1:7447 | --no-ros-router]
        [--connect EP] [--listen EP] [--zenoh-config FILE] [--prefix rollerctl/hand0]

One Zenoh session joins both the project's network (``--connect`` / ``--listen`` /
``--zenoh-config``, ``--prefix``) and the ROS 2 graph (``--ros-router``: rmw_zenohd's
endpoint, default ``tcp/127.0.0.1:7447``; loopback only, like every command-line endpoint).
The domain is ``--domain-id`` or ``ROS_DOMAIN_ID`` (default 0).

The node ``<namespace>/<node>`` publishes ``/joint_states``, ``object_pose``,
``object_twist``, ``/tf`` (palm -> object), ``/diagnostics`` and ``/robot_description``
(the URDF, transient local) and subscribes ``cmd_twist`` (``TwistStamped`` in ``palm``) and
``cmd_mode`` (``std_msgs/String``), which it re-publishes as the project's ``cmd/twist`` and
``cmd/mode``: the same messages, validation and watchdog as any other client. Inputs that do
not validate are counted (``status/ros``, ``rejected_<reason>``) and not forwarded.

The process is a :class:`rollerctl.transport.Node` (``alive/ros``, ``status/ros``, SIGTERM /
SIGINT stop it) and a systemd notify service (``deploy/systemd/rollerctl-ros.service``).
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
import time
from typing import Any

import msgspec
import zenoh

from rollerctl import messages as m
from rollerctl.arguments import Parser
from rollerctl.exceptions import RollerctlError, ValidationError
from rollerctl.ros import mapping, types
from rollerctl.ros import rmw_zenoh as rz
from rollerctl.ros.graph import RosCallback, RosNode, RosPublisher
from rollerctl.systemd import SystemdNotifier
from rollerctl.transport import (
    Keys,
    MessagePublisher,
    NetworkPolicyError,
    Node,
    add_zenoh_arguments,
    default_endpoint,
    make_config,
)
from rollerctl.urdf import generate as generate_urdf

__all__ = [
    "COMPONENT",
    "DEFAULT_NAMESPACE",
    "DEFAULT_NODE",
    "LOOP_PERIOD_S",
    "STALE_JOINTS_S",
    "Adapter",
    "build_parser",
    "main",
]

COMPONENT = "ros"
DEFAULT_NAMESPACE = "/rollerctl"
DEFAULT_NODE = "roller_grasper"
LOOP_PERIOD_S = 0.05  # [s] main loop: systemd watchdog kicks
STALE_JOINTS_S = 1.0  # [s] no state/joints for this long: status degraded

log = logging.getLogger("rollerctl.ros")


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    parser = Parser(
        prog="rollerctl ros",
        description="Join a ROS 2 graph (rmw_zenoh conventions) as the hand's node.",
    )
    parser.add_argument(
        "--namespace", default=DEFAULT_NAMESPACE, help=f"namespace (default {DEFAULT_NAMESPACE})"
    )
    parser.add_argument("--node", default=DEFAULT_NODE, help=f"node name (default {DEFAULT_NODE})")
    parser.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="ROS domain id (default: ROS_DOMAIN_ID, else 0)",
    )
    router = parser.add_mutually_exclusive_group()
    router.add_argument(
        "--ros-router",
        default=rz.ROUTER_ENDPOINT,
        metavar="ENDPOINT",
        help=f"rmw_zenohd endpoint to connect to (default {rz.ROUTER_ENDPOINT}, loopback only)",
    )
    router.add_argument(
        "--no-ros-router",
        action="store_true",
        help="do not connect to a ROS router (the ROS nodes reach this one some other way)",
    )
    return add_zenoh_arguments(parser)


class Adapter:
    """The mapping between the project's keys and the ROS node's topics, with counters.

    Args:
        keys: The project's key set.
        urdf: The robot description published on ``/robot_description``.
    """

    def __init__(self, keys: Keys, urdf: str) -> None:
        self.keys = keys
        self.urdf = urdf
        self.rejects = m.RejectCounter(logging.getLogger("rollerctl.ros.rejects"))
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        self._last_joints_s = -float("inf")  # [s, monotonic] last state/joints forwarded
        self.stopping = threading.Event()  # set before the ROS endpoints are undeclared

    def _count(self, name: str) -> None:
        with self._lock:
            self._counts[name] = self._counts.get(name, 0) + 1

    def health(self) -> tuple[str, str]:
        """``("ok", "")``, or ``("degraded", why)`` when no joint state came recently."""
        age_s = time.monotonic() - self._last_joints_s
        if age_s > STALE_JOINTS_S:
            return "degraded", f"no {self.keys.state_joints} for {min(age_s, 1e6):.1f} s"
        return "ok", ""

    def counts(self) -> dict[str, int]:
        """Forwarded messages per direction and topic (``to_ros_...``, ``from_ros_...``)."""
        with self._lock:
            return dict(self._counts)

    def start(self, node: Node, ros: RosNode) -> None:
        """Declare the ROS endpoints and the project subscribers and publishers."""
        description = mapping.ROBOT_DESCRIPTION
        ros.publisher(description, types.STRING, mapping.qos_of(description)).put(
            types.TYPES[types.STRING](data=self.urdf)
        )
        for route in mapping.ADAPTER_OUTPUTS:
            pubs = tuple(
                ros.publisher(topic, type_name, mapping.qos_of(topic))
                for topic, type_name in route.topics
            )
            node.subscribe(f"{self.keys.prefix}/{route.key}", self._forwarder(route, pubs))
        for topic, type_name, convert, key in (
            ("cmd_twist", types.TWIST_STAMPED, mapping.twist_from_ros, self.keys.cmd_twist),
            ("cmd_mode", types.STRING, mapping.mode_from_ros, self.keys.cmd_mode),
        ):
            ros.subscription(topic, type_name, self._inbound(convert, node.publisher(key), topic))

    def _forwarder(self, route: mapping.Route, pubs: tuple[RosPublisher, ...]):
        """Zenoh callback: project JSON -> validated message -> ROS messages -> CDR."""

        def forward(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT or self.stopping.is_set():
                return
            key = str(sample.key_expr)
            try:
                msg: msgspec.Struct = m.decode(route.msg_type, sample.payload.to_bytes())
            except ValidationError as error:
                self.rejects.reject_error(error, key)
                return
            try:
                for pub, ros_msg in zip(pubs, route.to_ros(msg), strict=True):
                    pub.put(ros_msg)
                    self._count(f"to_ros{pub.endpoint.topic.replace('/', '_')}")
            except Exception as error:  # a failed encode must not kill the Zenoh thread
                self.rejects.reject("encode_failed", repr(error), key)
                return
            if route.key == "state/joints":
                self._last_joints_s = time.monotonic()

        return forward

    def _inbound(self, convert: Any, project: MessagePublisher, topic: str) -> RosCallback:
        """ROS callback: ROS message -> validated project message -> ``project`` (or a reject)."""

        def forward(msg: Any, attachment: rz.Attachment | None) -> None:
            try:
                converted = convert(msg)
            except ValidationError as error:
                self.rejects.reject_error(error, topic)
                return
            project.put(converted)
            self._count(f"from_ros_{topic}")

        return forward


def _config(args: argparse.Namespace) -> zenoh.Config:
    connect = list(args.connect or [])
    if not (connect or args.listen or args.zenoh_config):
        connect.append(default_endpoint())  # the project's processes started with no flags
    if not args.no_ros_router and args.ros_router not in connect:
        connect.append(args.ros_router)
    return make_config(connect=connect, listen=args.listen or (), config_file=args.zenoh_config)


def _error(text: str) -> None:
    print(f"rollerctl ros: error: {text}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl ros``."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    try:
        domain_id = rz.domain_id_from_env() if args.domain_id is None else args.domain_id
        if not 0 <= domain_id <= rz.MAX_DOMAIN_ID:
            raise rz.RosNameError(f"--domain-id {domain_id}: expected 0..{rz.MAX_DOMAIN_ID}")
        rz.check_namespace(args.namespace)
        rz.check_name(args.node)
        keys = Keys(args.prefix)
        config = _config(args)
    except (rz.RosNameError, NetworkPolicyError, ValueError) as error:
        _error(str(error))
        return 2
    adapter = Adapter(keys, generate_urdf())
    notifier = SystemdNotifier()

    def status() -> m.Status:
        counters: dict[str, float] = dict(adapter.counts())
        counters.update({f"rejected_{r}": n for r, n in adapter.rejects.counts().items()})
        state, why = adapter.health()
        detail = f"node {args.namespace.rstrip('/')}/{args.node}, domain {domain_id}"
        detail = f"{detail}; {why}" if why else detail
        return m.Status(component=COMPONENT, state=state, detail=detail, counters=counters)

    with Node(COMPONENT, config, keys.prefix, status_provider=status) as node:
        if node.session is None:
            raise RollerctlError("the node's session is not open")
        ros = RosNode(node.session, domain_id, args.namespace, args.node, adapter.rejects)
        try:
            adapter.start(node, ros)
            log.info(
                "ROS 2 node %s/%s on domain %d (session %s)",
                args.namespace.rstrip("/"),
                args.node,
                domain_id,
                ros.session_id,
            )
            notifier.ready()
            while not node.stop.wait(LOOP_PERIOD_S):
                notifier.kick(time.monotonic())
            notifier.stopping()
        finally:
            adapter.stopping.set()
            ros.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
