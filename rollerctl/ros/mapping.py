"""Project messages <-> ROS 2 messages, and the ROS topic each key maps to.

Every pose and twist is of the object's centre in the palm frame G, whose ROS frame is the
URDF's root link ``palm``; the object's own frame is ``object``. Topic names without a
leading ``/`` are relative to the adapter's namespace (default ``/rollerctl``).

=========================  ===================================================
project key                ROS 2 topic (type)
=========================  ===================================================
``state/joints``           ``/joint_states`` (``sensor_msgs/msg/JointState``)
``state/object``           ``object_pose`` (``geometry_msgs/msg/PoseStamped``),
                           ``object_twist`` (``geometry_msgs/msg/TwistStamped``),
                           ``/tf`` (``tf2_msgs/msg/TFMessage``, palm -> object)
``status/*``               ``/diagnostics`` (``diagnostic_msgs/msg/DiagnosticArray``)
``cmd/twist``              ``cmd_twist`` (``TwistStamped`` in ``palm``; an adapter input)
``cmd/mode``               ``cmd_mode`` (``std_msgs/msg/String``; an adapter input)
``cmd/joints``             ``cmd_joints`` (``JointState``)
``sim/object``             ``sim/object_pose``, ``sim/object_twist``
``state/object_measured``  ``object_measured/pose``, ``object_measured/twist``
any other key              its path (``std_msgs/msg/String`` of the JSON text)
=========================  ===================================================

The adapter publishes the first three rows (:data:`ADAPTER_OUTPUTS`); ``rollerctl record``
writes every row.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np

from rollerctl import messages as m
from rollerctl.exceptions import ValidationError
from rollerctl.ros import rmw_zenoh as rz
from rollerctl.ros import types as t

__all__ = [
    "ADAPTER_OUTPUTS",
    "DIAGNOSTIC_LEVELS",
    "OBJECT_FRAME",
    "PALM_FRAME",
    "ROBOT_DESCRIPTION",
    "ROUTES",
    "Route",
    "diagnostics",
    "fallback_topic",
    "joint_state",
    "mode_command",
    "mode_from_ros",
    "object_pose_twist",
    "object_with_tf",
    "qos_of",
    "route_for",
    "twist_command",
    "twist_from_ros",
]

PALM_FRAME = "palm"  # the URDF's root link: the palm frame G
OBJECT_FRAME = "object"
DIAGNOSTIC_LEVELS = {"ok": 0, "degraded": 1, "fault": 2}  # DiagnosticStatus OK / WARN / ERROR
ROBOT_DESCRIPTION = "/robot_description"
_TOPIC_QOS = {"/tf": rz.TF_QOS, ROBOT_DESCRIPTION: rz.LATCHED_QOS}


def qos_of(topic: str) -> rz.QoS:
    """The QoS a topic is offered with (reliable, volatile, depth 10 unless listed).

    ``/tf``: depth 100; ``/robot_description``: transient local, depth 1.
    """
    return _TOPIC_QOS.get(topic, rz.SENSOR_QOS)


def _vector3(values: list[float]) -> Any:
    return t.Vector3(x=float(values[0]), y=float(values[1]), z=float(values[2]))


def _twist(linear: list[float], angular: list[float]) -> Any:
    return t.Twist(linear=_vector3(linear), angular=_vector3(angular))


def _pose(obj: m.ObjectState) -> Any:
    x, y, z = obj.position
    qx, qy, qz, qw = obj.orientation
    return t.Pose(position=t.Point(x=x, y=y, z=z), orientation=t.Quaternion(x=qx, y=qy, z=qz, w=qw))


def joint_state(msg: m.JointState | m.JointCommand) -> tuple[Any]:
    """``sensor_msgs/JointState`` (no frame) of a joint state or command."""
    array = np.asarray  # float64 arrays, as rosbags encodes float64[] sequences
    return (
        t.TYPES[t.JOINT_STATE](
            header=t.header(msg.stamp, ""),
            name=list(msg.name),
            position=array(msg.position, dtype=np.float64),
            velocity=array(msg.velocity, dtype=np.float64),
            effort=array(msg.effort, dtype=np.float64),
        ),
    )


def object_pose_twist(obj: m.ObjectState) -> tuple[Any, Any]:
    """``PoseStamped`` and ``TwistStamped`` of the object's centre, both in ``palm``."""
    head = t.header(obj.stamp, PALM_FRAME)
    return (
        t.TYPES[t.POSE_STAMPED](header=head, pose=_pose(obj)),
        t.TYPES[t.TWIST_STAMPED](header=head, twist=_twist(obj.linear, obj.angular)),
    )


def object_with_tf(obj: m.ObjectState) -> tuple[Any, Any, Any]:
    """:func:`object_pose_twist` and the ``/tf`` transform palm -> object."""
    pose, twist = object_pose_twist(obj)
    position, orientation = pose.pose.position, pose.pose.orientation
    transform = t.TransformStamped(
        header=pose.header,
        child_frame_id=OBJECT_FRAME,
        transform=t.Transform(
            translation=t.Vector3(x=position.x, y=position.y, z=position.z),
            rotation=orientation,
        ),
    )
    return pose, twist, t.TYPES[t.TF_MESSAGE](transforms=[transform])


def twist_command(msg: m.Twist) -> tuple[Any]:
    """``TwistStamped`` in ``palm`` of a commanded twist."""
    return (
        t.TYPES[t.TWIST_STAMPED](
            header=t.header(msg.stamp, PALM_FRAME), twist=_twist(msg.linear, msg.angular)
        ),
    )


def mode_command(msg: m.ModeCommand) -> tuple[Any]:
    """``std_msgs/String`` of a mode command."""
    return (t.TYPES[t.STRING](data=msg.mode),)


def diagnostics(status: m.Status, hardware_id: str = "rollerctl") -> tuple[Any]:
    """``DiagnosticArray`` with one ``DiagnosticStatus``: level, detail, counters as values."""
    values = [t.KeyValue(key="state", value=status.state)]
    values += [t.KeyValue(key=k, value=f"{v:g}") for k, v in sorted(status.counters.items())]
    entry = t.DiagnosticStatus(
        level=DIAGNOSTIC_LEVELS[status.state],
        name=status.component,
        message=status.detail or status.state,
        hardware_id=hardware_id,
        values=values,
    )
    return (t.TYPES[t.DIAGNOSTIC_ARRAY](header=t.header(status.stamp, ""), status=[entry]),)


@dataclass(frozen=True)
class Route:
    """One project key (relative to the prefix; ``*`` matches one chunk) and its topics."""

    key: str
    msg_type: type[msgspec.Struct]
    topics: tuple[tuple[str, str], ...]  # (topic name, ROS type name), one per message
    to_ros: Callable[[Any], tuple[Any, ...]]

    def matches(self, suffix: str) -> bool:
        """Whether the key ``{prefix}/{suffix}`` is this route's."""
        if self.key.endswith("/*"):
            head = self.key[:-1]
            return suffix.startswith(head) and "/" not in suffix[len(head) :]
        return suffix == self.key


ROUTES: tuple[Route, ...] = (
    Route("state/joints", m.JointState, (("/joint_states", t.JOINT_STATE),), joint_state),
    Route(
        "state/object",
        m.ObjectState,
        (("object_pose", t.POSE_STAMPED), ("object_twist", t.TWIST_STAMPED), ("/tf", t.TF_MESSAGE)),
        object_with_tf,
    ),
    Route("status/*", m.Status, (("/diagnostics", t.DIAGNOSTIC_ARRAY),), diagnostics),
    Route("cmd/twist", m.Twist, (("cmd_twist", t.TWIST_STAMPED),), twist_command),
    Route("cmd/mode", m.ModeCommand, (("cmd_mode", t.STRING),), mode_command),
    Route("cmd/joints", m.JointCommand, (("cmd_joints", t.JOINT_STATE),), joint_state),
    Route(
        "sim/object",
        m.ObjectState,
        (("sim/object_pose", t.POSE_STAMPED), ("sim/object_twist", t.TWIST_STAMPED)),
        object_pose_twist,
    ),
    Route(
        "state/object_measured",
        m.ObjectState,
        (("object_measured/pose", t.POSE_STAMPED), ("object_measured/twist", t.TWIST_STAMPED)),
        object_pose_twist,
    ),
)
ADAPTER_OUTPUTS: tuple[Route, ...] = ROUTES[:3]


def route_for(suffix: str) -> Route | None:
    """The route of a key ``{prefix}/{suffix}``, or None for a key the table does not name."""
    return next((r for r in ROUTES if r.matches(suffix)), None)


def fallback_topic(suffix: str) -> str:
    """A relative ROS topic name for any key: its path, other characters as ``_``."""
    parts = [re.sub(r"\W", "_", p) or "_" for p in suffix.split("/")]
    return "/".join(p if not p[0].isdigit() else f"_{p}" for p in parts)


# --------------------------------------------------------------------------- inputs


def twist_from_ros(msg: Any) -> m.Twist:
    """The project's ``cmd/twist`` from a ``TwistStamped`` in ``palm``, stamped now.

    The stamp is the time of receipt (``ros2 topic pub`` leaves the header at 0): the
    controller's 0.2 s watchdog then measures the age of the last received command.

    Raises:
        ValidationError: ``bad_frame`` for a frame other than ``palm``, or any reason of
            :class:`rollerctl.messages.Twist` (bounds, non-finite values).
    """
    frame = msg.header.frame_id
    if frame != PALM_FRAME:
        raise ValidationError("bad_frame", f"frame_id {frame!r}, expected {PALM_FRAME!r}")
    lin, ang = msg.twist.linear, msg.twist.angular
    return m.Twist(linear=[lin.x, lin.y, lin.z], angular=[ang.x, ang.y, ang.z])


def mode_from_ros(msg: Any) -> m.ModeCommand:
    """The project's ``cmd/mode`` from a ``std_msgs/String`` (raises ``unknown_mode``)."""
    return m.ModeCommand(mode=msg.data.strip())
