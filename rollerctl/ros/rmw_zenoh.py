"""rmw_zenoh's wire conventions: key expressions, liveliness tokens, QoS, GIDs, attachments.

Written from ``ros2/rmw_zenoh``'s ``docs/design.md`` (the version stored at commit
``2feea92b2e423b74ae2a4c0171c56ac851db45af``, the Jazzy/Kilted-era design with advanced
publishers), sections "Topic and Service name mapping to Zenoh key expressions", "Graph
Cache", "Publishers" and "Quality of Service". Where the document defers to code (the QoS
string: "see the ``qos_to_keyexpr`` function"; the GID) this module follows
``rmw_zenoh_cpp/src/detail/liveliness_utils.cpp`` and ``qos.cpp`` of the same era;
``docs/ros2.md`` lists each such inference.

- Data key expression of a topic: ``<domain_id>/<fully_qualified_name>/<type_name>/<type_hash>``
  with the name's leading and trailing ``/`` stripped (:func:`topic_keyexpr`).
- Liveliness token of a node:
  ``@ros2_lv/<domain_id>/<session_id>/<node_id>/<node_id>/NN/<enclave>/<namespace>/<node>``;
  of a publisher (``MP``) or subscription (``MS``): the same with ``<entity_id>`` in place of
  the second ``<node_id>``, then ``/<topic>/<type_name>/<type_hash>/<qos>``. Names are
  *mangled*: each ``/`` becomes ``%`` (:func:`mangle`).
- GID of an entity: the 16 bytes of XXH3-128 of its liveliness token (``low64`` then
  ``high64``, little-endian), :func:`gid_of`.
- Attachment of every sample: int64 sequence number, int64 source timestamp [ns since the
  UNIX epoch], the GID as a length-prefixed byte sequence; all little-endian, 33 bytes.
  Encoded with Zenoh's own serializer (``zenoh.ext.z_serialize``), as rmw_zenoh does with
  ``zenoh::ext::Serializer``.
"""

from __future__ import annotations

import itertools
import os
import re
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass

import zenoh
import zenoh.ext

from rollerctl.exceptions import MissingOptionalDependency, RollerctlError

__all__ = [
    "ADMIN_SPACE",
    "DEFAULT_DOMAIN_ID",
    "GID_SIZE",
    "LATCHED_QOS",
    "MAX_DOMAIN_ID",
    "ROUTER_ENDPOINT",
    "SENSOR_QOS",
    "TF_QOS",
    "Attachment",
    "Endpoint",
    "QoS",
    "RosNameError",
    "Sequencer",
    "check_name",
    "check_namespace",
    "dds_type_name",
    "domain_id_from_env",
    "fully_qualified",
    "gid_of",
    "mangle",
    "node_token",
    "topic_keyexpr",
]

try:
    import xxhash
except ImportError as error:  # pragma: no cover - the ros extra installs it
    raise MissingOptionalDependency(
        "rollerctl.ros needs xxhash: pip install 'rollerctl[ros]'"
    ) from error

ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"  # rmw_zenohd listens on tcp/[::]:7447; sessions connect
ADMIN_SPACE = "@ros2_lv"
DEFAULT_DOMAIN_ID = 0
MAX_DOMAIN_ID = 232  # the largest ROS_DOMAIN_ID any ROS 2 RMW accepts
GID_SIZE = 16  # bytes of RMW_GID_STORAGE_SIZE since Jazzy
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

# rmw/types.h enum values
RELIABLE, BEST_EFFORT = 1, 2  # rmw_qos_reliability_policy_e
TRANSIENT_LOCAL, VOLATILE = 1, 2  # rmw_qos_durability_policy_e
KEEP_LAST, KEEP_ALL = 1, 2  # rmw_qos_history_policy_e


class RosNameError(RollerctlError, ValueError):
    """A ROS name, namespace or domain id that ROS 2 would refuse."""


def domain_id_from_env(env: Mapping[str, str] | None = None) -> int:
    """``ROS_DOMAIN_ID`` (default 0), as rmw_zenoh reads it.

    Raises:
        RosNameError: Not an integer in ``[0, 232]``.
    """
    text = (os.environ if env is None else env).get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return DEFAULT_DOMAIN_ID
    if not text.isdigit() or int(text) > MAX_DOMAIN_ID:
        raise RosNameError(f"ROS_DOMAIN_ID={text!r}: expected an integer in [0, {MAX_DOMAIN_ID}]")
    return int(text)


def check_namespace(namespace: str) -> str:
    """A ROS namespace: ``/`` or ``/a/b`` of name tokens (returned without a trailing ``/``)."""
    if namespace == "/":
        return namespace
    parts = namespace.split("/")
    if parts[0] != "" or not all(_NAME.match(p) for p in parts[1:]):
        raise RosNameError(f"namespace {namespace!r}: expected '/' or '/name[/name...]'")
    return namespace


def check_name(name: str) -> str:
    """A ROS node or topic-name token: letters, digits and ``_``, not starting with a digit."""
    if not _NAME.match(name):
        raise RosNameError(f"name {name!r}: letters, digits and '_', not starting with a digit")
    return name


def fully_qualified(namespace: str, topic: str) -> str:
    """The fully qualified name of ``topic`` in ``namespace`` (absolute names stay as they are).

    >>> fully_qualified("/rollerctl", "cmd_twist"), fully_qualified("/rollerctl", "/tf")
    ('/rollerctl/cmd_twist', '/tf')
    """
    if topic.startswith("/"):
        name = topic
    else:
        name = f"{check_namespace(namespace).rstrip('/')}/{topic}"
    for part in name.split("/")[1:]:
        check_name(part)
    return name


def mangle(name: str) -> str:
    """A name with each ``/`` replaced by ``%`` (liveliness tokens)."""
    return name.replace("/", "%")


def dds_type_name(type_name: str) -> str:
    """The DDS name of a ROS type: ``pkg/msg/Name`` -> ``pkg::msg::dds_::Name_``."""
    package, kind, name = type_name.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def topic_keyexpr(domain_id: int, topic: str, type_name: str, type_hash: str) -> str:
    """Data key expression ``<domain_id>/<fully_qualified_name>/<type_name>/<type_hash>``.

    Args:
        domain_id: ``ROS_DOMAIN_ID``.
        topic: Fully qualified topic name, e.g. ``/joint_states``.
        type_name: ROS type name ``pkg/msg/Name`` (written in its DDS form).
        type_hash: ``RIHS01_<64 hex>``.
    """
    return f"{domain_id}/{topic.strip('/')}/{dds_type_name(type_name)}/{type_hash}"


@dataclass(frozen=True)
class QoS:
    """The QoS a liveliness token carries (rmw's enum values; depth in samples)."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 10

    def keyexpr(self) -> str:
        """rmw_zenoh's compact form: each field left empty when equal to its default.

        ``<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:
        <liveliness>,<lease s>,<ns>`` against the defaults RELIABLE, VOLATILE, KEEP_LAST, 42,
        infinite durations and AUTOMATIC liveliness; deadline, lifespan and liveliness are
        always the defaults here. E.g. depth 10, all else default: ``::,10:,:,:,,``.
        """
        default = QoS(depth=42)

        def field(value: int, default_value: int) -> str:
            return "" if value == default_value else str(value)

        return (
            f"{field(self.reliability, default.reliability)}:"
            f"{field(self.durability, default.durability)}:"
            f"{field(self.history, default.history)},{field(self.depth, default.depth)}"
            ":,:,:,,"
        )


SENSOR_QOS = QoS()  # reliable, volatile, keep last 10: the rclcpp/rclpy default
LATCHED_QOS = QoS(durability=TRANSIENT_LOCAL, depth=1)  # /robot_description
TF_QOS = QoS(depth=100)  # tf2_ros::DynamicBroadcasterQoS


def node_token(domain_id: int, session_id: str, node_id: int, namespace: str, node: str) -> str:
    """Liveliness token of a node (enclave ``/``, mangled to ``%``)."""
    return (
        f"{ADMIN_SPACE}/{domain_id}/{session_id}/{node_id}/{node_id}/{NODE}/%/"
        f"{mangle(check_namespace(namespace))}/{check_name(node)}"
    )


@dataclass(frozen=True)
class Endpoint:
    """A publisher or subscription of a node: what its liveliness token says."""

    kind: str  # PUBLISHER | SUBSCRIPTION
    topic: str  # fully qualified
    type_name: str  # pkg/msg/Name
    type_hash: str  # RIHS01_...
    qos: QoS

    def token(
        self,
        domain_id: int,
        session_id: str,
        node_id: int,
        entity_id: int,
        namespace: str,
        node: str,
    ) -> str:
        """Liveliness token of this endpoint."""
        return (
            f"{ADMIN_SPACE}/{domain_id}/{session_id}/{node_id}/{entity_id}/{self.kind}/%/"
            f"{mangle(check_namespace(namespace))}/{check_name(node)}/{mangle(self.topic)}/"
            f"{dds_type_name(self.type_name)}/{self.type_hash}/{self.qos.keyexpr()}"
        )

    def keyexpr(self, domain_id: int) -> str:
        """Data key expression of this endpoint's topic."""
        return topic_keyexpr(domain_id, self.topic, self.type_name, self.type_hash)


def gid_of(token: str) -> bytes:
    """GID of an entity: XXH3-128 of its liveliness token, ``low64`` then ``high64`` (LE)."""
    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(GID_SIZE, "little")


@dataclass(frozen=True)
class Attachment:
    """What every rmw_zenoh sample carries besides its payload."""

    sequence_number: int
    source_timestamp_ns: int  # [ns] since the UNIX epoch
    source_gid: bytes

    def encode(self) -> bytes:
        """33 bytes: int64 LE, int64 LE, length-prefixed GID (Zenoh's serializer)."""
        return zenoh.ext.z_serialize(
            (
                zenoh.ext.Int64(self.sequence_number),
                zenoh.ext.Int64(self.source_timestamp_ns),
                self.source_gid,
            )
        ).to_bytes()

    @classmethod
    def decode(cls, data: bytes | zenoh.ZBytes) -> Attachment:
        """Parse an attachment.

        Raises:
            RosNameError: Not an rmw_zenoh attachment (wrong length or GID size).
        """
        zbytes = data if isinstance(data, zenoh.ZBytes) else zenoh.ZBytes(data)
        try:
            seq, stamp, gid = zenoh.ext.z_deserialize(
                tuple[zenoh.ext.Int64, zenoh.ext.Int64, bytes], zbytes
            )
        except zenoh.ext.ZDeserializeError as error:
            raise RosNameError(f"not an rmw_zenoh attachment: {error}") from None
        if len(gid) != GID_SIZE:
            raise RosNameError(f"attachment GID has {len(gid)} bytes, expected {GID_SIZE}")
        return cls(int(seq), int(stamp), bytes(gid))


class Sequencer:
    """Per-publisher attachments: sequence numbers from 1, stamped with the system clock."""

    def __init__(self, gid: bytes) -> None:
        self.gid = gid
        self._count = itertools.count(1)
        self._lock = threading.Lock()

    def next(self) -> bytes:
        """The attachment of the next sample (thread-safe)."""
        with self._lock:
            seq = next(self._count)
        return Attachment(seq, time.time_ns(), self.gid).encode()
