"""The ROS 2 message types the project speaks, from rosbags' Jazzy type store.

rosbags (on PyPI) carries the message definitions of ROS 2 Jazzy, encodes and decodes CDR
(little-endian, with the 4-byte encapsulation header ``00 01 00 00``) and computes the
RIHS01 type hashes of REP-2016 without a ROS install. Its ``std_msgs/msg/String`` hash is
the one rmw_zenoh's ``docs/design.md`` prints (``RIHS01_df668c74...``), checked in
``tests/test_ros_types.py``.

Public API: :data:`STORE` (the type store), :data:`TYPES` (type name -> message class),
:func:`type_hash`, :func:`msgdef` (the ``ros2msg`` text of an MCAP schema),
:func:`encode` / :func:`decode` (CDR), :func:`stamp_of` / :func:`seconds_of`.
"""

from __future__ import annotations

import functools
import math
from typing import Any

from rollerctl.exceptions import MissingOptionalDependency

__all__ = [
    "DIAGNOSTIC_ARRAY",
    "JOINT_STATE",
    "POSE_STAMPED",
    "STORE",
    "STRING",
    "TF_MESSAGE",
    "TWIST_STAMPED",
    "TYPES",
    "DiagnosticStatus",
    "Header",
    "KeyValue",
    "Point",
    "Pose",
    "Quaternion",
    "Time",
    "Transform",
    "TransformStamped",
    "Twist",
    "Vector3",
    "decode",
    "encode",
    "header",
    "msgdef",
    "seconds_of",
    "stamp_of",
    "type_hash",
]

try:
    from rosbags.typesys import Stores, get_typestore
except ImportError as error:  # pragma: no cover - the ros extra installs it
    raise MissingOptionalDependency(
        "rollerctl.ros needs rosbags: pip install 'rollerctl[ros]'"
    ) from error

STORE = get_typestore(Stores.ROS2_JAZZY)
TYPES: dict[str, Any] = STORE.types

STRING = "std_msgs/msg/String"
JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"

Header = TYPES["std_msgs/msg/Header"]
Time = TYPES["builtin_interfaces/msg/Time"]
Vector3 = TYPES["geometry_msgs/msg/Vector3"]
Point = TYPES["geometry_msgs/msg/Point"]
Quaternion = TYPES["geometry_msgs/msg/Quaternion"]
Pose = TYPES["geometry_msgs/msg/Pose"]
Twist = TYPES["geometry_msgs/msg/Twist"]
Transform = TYPES["geometry_msgs/msg/Transform"]
TransformStamped = TYPES["geometry_msgs/msg/TransformStamped"]
DiagnosticStatus = TYPES["diagnostic_msgs/msg/DiagnosticStatus"]
KeyValue = TYPES["diagnostic_msgs/msg/KeyValue"]


@functools.cache
def type_hash(type_name: str) -> str:
    """RIHS01 hash of a type, e.g. ``RIHS01_df66...`` for ``std_msgs/msg/String``."""
    return str(STORE.hash_rihs01(type_name))


@functools.cache
def msgdef(type_name: str) -> str:
    """The type's ``ros2msg`` definition with its dependencies (an MCAP schema's data)."""
    text, _ = STORE.generate_msgdef(type_name, ros_version=2)
    return str(text)


def encode(msg: Any, type_name: str) -> bytes:
    """CDR bytes of a message."""
    return bytes(STORE.serialize_cdr(msg, type_name))


def decode(data: bytes | memoryview, type_name: str) -> Any:
    """A message from CDR bytes (raises on truncated or malformed data)."""
    return STORE.deserialize_cdr(bytes(data), type_name)


def stamp_of(seconds: float) -> Any:
    """``builtin_interfaces/Time`` of a UNIX time [s] (negative or non-finite -> 0)."""
    if not math.isfinite(seconds) or seconds < 0.0:
        return Time(sec=0, nanosec=0)
    sec = math.floor(seconds)
    nanosec = round((seconds - sec) * 1e9)  # split first: 1e9 * 1.7e9 s would round to 256 ns
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=sec, nanosec=nanosec)


def seconds_of(stamp: Any) -> float:
    """UNIX time [s] of a ``builtin_interfaces/Time``."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def header(seconds: float, frame_id: str) -> Any:
    """``std_msgs/Header`` stamped ``seconds`` in ``frame_id``."""
    return Header(stamp=stamp_of(seconds), frame_id=frame_id)
