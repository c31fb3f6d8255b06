"""Typed wire messages of the protocol table in ``DESIGN.md``, and their validation.

Every payload on the wire is a JSON object (UTF-8). One :mod:`msgspec` struct per payload:

- :class:`Twist` (``cmd/twist``): ``linear[3]`` [m/s], ``angular[3]`` [rad/s], ``stamp`` [s];
  desired twist of the object's centre in the palm frame G. ``Twist.zero()`` stops.
- :class:`ModeCommand` (``cmd/mode``): ``mode`` in :data:`MODES`.
- :class:`GraspCommand` (``cmd/grasp``): ``action`` in :data:`GRASP_ACTIONS` (``close``
  with a ``configuration`` and optionally the object's ``radius``; ``pickup``, the draw-in
  from a table, optionally with the ``radius``).
- :class:`JointCommand` (``cmd/joints``) and :class:`JointState` (``state/joints``):
  ``name[]``, ``position[]`` [rad], ``velocity[]`` [rad/s], ``effort[]``, ``stamp``;
  ``as_dict() -> {name: (position, velocity, effort)}``.
- :class:`ObjectState` (``state/object``, ``sim/object``, ``state/object_measured``):
  ``position[3]`` [m], ``orientation[4]`` unit quaternion x-y-z-w, ``linear[3]`` [m/s],
  ``angular[3]`` [rad/s], ``source`` (``odometry``/``feedback``/``sim``/sensor), ``stamp``.
- :class:`Status` (``status/{component}``): ``component``, ``state`` in :data:`STATES`,
  ``detail``, ``counters{str: number}``, ``stamp``.
- :class:`GoalCommand` (``cmd/goal``), :class:`GoalCancel` (``cmd/goal_cancel``) and
  :class:`GoalFeedback` (``state/goal``): orientation goals for ``rollerctl planner``
  (docs/protocol.md, "Goals").

Public API:

- ``encode(msg) -> bytes``: JSON UTF-8.
- ``decode(MsgType, payload) -> MsgType``: parse and validate; raises
  :class:`rollerctl.exceptions.ValidationError` whose ``reason`` is one of :data:`REASONS`
  (a short, stable counter key) and ``detail`` a human-readable explanation.
- Constructing a message in code validates it too (``__post_init__``): ``Twist(linear=[nan,
  0, 0], ...)`` raises the same ``ValidationError``. ``stamp`` defaults to ``time.time()``
  when omitted (in code and on the wire).
- :class:`RejectCounter`: thread-safe count of rejected payloads per reason, logging at most
  one line per reason per ``log_interval_s`` with the running count. Every service uses one.
- Bounds as module constants (``MAX_LINEAR_M_S`` ...). Magnitude bounds on the wire only
  reject absurd values; the joint limits of :mod:`rollerctl.params` are enforced (clamped)
  by whoever moves a motor, not here.

Unknown extra fields are ignored (forward compatibility); missing required fields, wrong
types, wrong lengths, NaN/Inf, absurd magnitudes, unknown modes and joints are rejected.
Joint messages may carry any subset of :data:`rollerctl.params.JOINT_NAMES`, in any order,
without duplicates; ``name``, ``position``, ``velocity`` and ``effort`` have equal lengths.
(Whoever acts on one decides whether a subset is enough: the sim and the bridge execute only
complete commands, :mod:`rollerctl.command_gate`.) Parsing never raises anything but
:class:`ValidationError`: nesting too deep is ``too_deep``, any other exception of a parser
``decode_error``. :class:`StampWindow` is the receive-side stamp check (``stale``,
``future``) that :class:`rollerctl.transport.Node` applies to ``cmd/twist``.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Sequence
from typing import Any, TypeVar

import msgspec

from rollerctl.configurations import MODES
from rollerctl.exceptions import ValidationError
from rollerctl.params import JOINT_NAMES, limits_of

__all__ = [
    "CHECK_REASONS",
    "CONTACT_STATES",
    "GOAL_FRAMES",
    "GOAL_MAX_AGE_S",
    "GOAL_STATES",
    "GRASP_ACTIONS",
    "LIFECYCLE_STATES",
    "MAX_ANGULAR_RAD_S",
    "MAX_CONTINUOUS_POSITION_RAD",
    "MAX_FUTURE_SKEW_S",
    "MAX_GOAL_OFFSET_M",
    "MAX_GOAL_TOLERANCE_M",
    "MAX_JOINT_EFFORT",
    "MAX_JOINT_POSITION_RAD",
    "MAX_JOINT_VELOCITY_RAD_S",
    "MAX_LINEAR_M_S",
    "MAX_NAME_LENGTH",
    "MAX_OBJECT_ANGULAR_RAD_S",
    "MAX_OBJECT_LINEAR_M_S",
    "MAX_OBJECT_POSITION_M",
    "MAX_PAYLOAD_BYTES",
    "QUATERNION_NORM_TOLERANCE",
    "REASONS",
    "SOURCES",
    "STAMP_WINDOWS",
    "STATES",
    "TWIST_MAX_AGE_S",
    "GoalCancel",
    "GoalCommand",
    "GoalFeedback",
    "GraspCommand",
    "GraspState",
    "JointCommand",
    "JointState",
    "ModeCommand",
    "ObjectState",
    "RejectCounter",
    "StampWindow",
    "Status",
    "Twist",
    "decode",
    "encode",
]

# Component health states carried by Status.
STATES: tuple[str, ...] = ("ok", "degraded", "fault")
# Object-state sources with a fixed meaning; any other non-empty name is a sensor.
SOURCES: tuple[str, ...] = ("odometry", "feedback", "sim")

# Every reason key ``decode`` can produce (stable: services use them as counter names).
REASONS: tuple[str, ...] = (
    "too_large",  # payload longer than MAX_PAYLOAD_BYTES
    "malformed_json",  # not UTF-8 JSON at all
    "schema",  # not an object, missing field, wrong type
    "wrong_length",  # vector of the wrong size, joint lists of unequal length
    "non_finite",  # NaN or +-Inf
    "out_of_range",  # absurd magnitude
    "unknown_mode",  # mode not in MODES
    "unknown_joint",  # joint name not in JOINT_NAMES
    "duplicate_joint",  # the same joint twice in one message
    "not_unit_quaternion",  # |q| differs from 1 by more than QUATERNION_NORM_TOLERANCE
    "unknown_state",  # status state not in STATES (or goal state not in GOAL_STATES)
    "bad_name",  # empty/too long/wildcard component or source name
    "too_deep",  # nesting beyond what the parser's recursion allows
    "decode_error",  # any other exception while parsing (a bug in a parser, never a crash)
)
#: Reasons of receive-side checks (stamps: :class:`StampWindow`; joint commands:
#: :class:`rollerctl.command_gate.CommandGate`; ``check_error``: a check that raised).
CHECK_REASONS: tuple[str, ...] = (
    "stale",
    "future",
    "incomplete",
    "foreign",
    "anonymous",
    "departed",  # the last samples of an owner whose token went (rollerctl.transport.owner)
    "check_error",
)

MAX_PAYLOAD_BYTES = 65536
MAX_LINEAR_M_S = 0.5  # [m/s] norm of a commanded object linear velocity
MAX_ANGULAR_RAD_S = 20.0  # [rad/s] norm of a commanded object angular velocity
MAX_OBJECT_POSITION_M = 10.0  # [m] per component, object position in G
MAX_OBJECT_LINEAR_M_S = 10.0  # [m/s] norm, estimated/measured object velocity
MAX_OBJECT_ANGULAR_RAD_S = 200.0  # [rad/s] norm, estimated/measured object angular velocity
QUATERNION_NORM_TOLERANCE = 1e-3  # [-] allowed | |q| - 1 |
MAX_JOINT_POSITION_RAD = 2.0 * math.pi  # [rad] |q| of a bounded (non-continuous) joint
MAX_CONTINUOUS_POSITION_RAD = 1e7  # [rad] |q| of a continuous joint (roller odometry)
MAX_JOINT_VELOCITY_RAD_S = 100.0  # [rad/s] |q̇| of any joint
MAX_JOINT_EFFORT = 100.0  # [N·m] |effort| of any joint
MAX_NAME_LENGTH = 64  # characters of a component or source name
TWIST_MAX_AGE_S = 0.2  # [s] a cmd/twist stamped longer ago is stale (the twist timeout)
MAX_FUTURE_SKEW_S = 0.05  # [s] a stamp at most this far ahead of the receiver's clock
_FORBIDDEN_NAME_CHARS = frozenset("/*$#?@ \t\r\n")
_CONTINUOUS = frozenset(n for n in JOINT_NAMES if limits_of(n).continuous)

M = TypeVar("M", bound=msgspec.Struct)


def _finite(field: str, values: Sequence[float]) -> None:
    for v in values:
        if not math.isfinite(v):
            raise ValidationError("non_finite", f"{field} contains {v!r}")


def _vector(field: str, values: Sequence[float], length: int) -> None:
    if len(values) != length:
        raise ValidationError(
            "wrong_length", f"{field} has {len(values)} values, expected {length}"
        )
    _finite(field, values)


def _norm_at_most(field: str, values: Sequence[float], bound: float, unit: str) -> None:
    norm = math.sqrt(sum(v * v for v in values))
    if norm > bound:
        raise ValidationError("out_of_range", f"|{field}| = {norm:.4g} {unit} > {bound:g} {unit}")


def _stamp(stamp: float) -> None:
    if not math.isfinite(stamp):
        raise ValidationError("non_finite", f"stamp is {stamp!r}")


def _name(field: str, name: str) -> None:
    if not name or len(name) > MAX_NAME_LENGTH or _FORBIDDEN_NAME_CHARS.intersection(name):
        raise ValidationError(
            "bad_name", f"{field} {name!r}: 1-{MAX_NAME_LENGTH} chars, no '/', wildcards, spaces"
        )


class Twist(msgspec.Struct, kw_only=True):
    """Desired object twist at the object's centre, in the palm frame G (``cmd/twist``)."""

    linear: list[float]  # [m/s] vx, vy, vz
    angular: list[float]  # [rad/s] wx, wy, wz
    stamp: float = msgspec.field(default_factory=time.time)  # [s]

    def __post_init__(self) -> None:
        _vector("linear", self.linear, 3)
        _vector("angular", self.angular, 3)
        _stamp(self.stamp)
        _norm_at_most("linear", self.linear, MAX_LINEAR_M_S, "m/s")
        _norm_at_most("angular", self.angular, MAX_ANGULAR_RAD_S, "rad/s")

    @classmethod
    def zero(cls) -> Twist:
        """The zero twist (stop), stamped now."""
        return cls(linear=[0.0, 0.0, 0.0], angular=[0.0, 0.0, 0.0])


class ModeCommand(msgspec.Struct, kw_only=True):
    """Switch to a manipulation configuration of Table II (``cmd/mode``)."""

    mode: str

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValidationError("unknown_mode", f"{self.mode!r} is not one of {', '.join(MODES)}")


#: ``cmd/grasp`` actions: close on the object, let go of it, open the hand, draw a ball
#: up from a table (the pick-up of the paper's Fig. 8).
GRASP_ACTIONS = ("close", "release", "open", "pickup")


class GraspCommand(msgspec.Struct, kw_only=True):
    """Take, let go of, or open the hand (``cmd/grasp``; docs/protocol.md, "The grasp")."""

    action: str
    configuration: str = "VVV"  # the configuration a close grasps in (a pickup: HHH, always)
    radius: float | None = None  # the object's radius [m] (the controller's, if given)
    stamp: float = msgspec.field(default_factory=time.time)  # [s]

    def __post_init__(self) -> None:
        if self.action not in GRASP_ACTIONS:
            raise ValidationError(
                "schema", f"action {self.action!r} is not one of {', '.join(GRASP_ACTIONS)}"
            )
        if self.configuration not in MODES:
            raise ValidationError(
                "unknown_mode", f"{self.configuration!r} is not one of {', '.join(MODES)}"
            )
        if self.radius is not None:
            _finite("radius", [self.radius])
            if not 0.005 <= self.radius <= 0.1:
                raise ValidationError("out_of_range", f"radius {self.radius} m")
        _stamp(self.stamp)


class _Joints(msgspec.Struct, kw_only=True):
    name: list[str]
    position: list[float]  # [rad]
    velocity: list[float]  # [rad/s]
    effort: list[float]  # [N·m]
    stamp: float = msgspec.field(default_factory=time.time)  # [s]

    def __post_init__(self) -> None:
        n = len(self.name)
        for field in ("position", "velocity", "effort"):
            values = getattr(self, field)
            if len(values) != n:
                raise ValidationError(
                    "wrong_length", f"{field} has {len(values)} values for {n} names"
                )
            _finite(field, values)
        _stamp(self.stamp)
        seen: set[str] = set()
        for name, q, qd, tau in zip(
            self.name, self.position, self.velocity, self.effort, strict=True
        ):
            if name not in JOINT_NAMES:
                raise ValidationError(
                    "unknown_joint", f"{name!r} is not one of {', '.join(JOINT_NAMES)}"
                )
            if name in seen:
                raise ValidationError("duplicate_joint", f"{name!r} appears twice")
            seen.add(name)
            q_max = MAX_CONTINUOUS_POSITION_RAD if name in _CONTINUOUS else MAX_JOINT_POSITION_RAD
            if abs(q) > q_max:
                raise ValidationError("out_of_range", f"{name} position {q:.4g} rad")
            if abs(qd) > MAX_JOINT_VELOCITY_RAD_S:
                raise ValidationError("out_of_range", f"{name} velocity {qd:.4g} rad/s")
            if abs(tau) > MAX_JOINT_EFFORT:
                raise ValidationError("out_of_range", f"{name} effort {tau:.4g}")

    def as_dict(self) -> dict[str, tuple[float, float, float]]:
        """Map joint name to ``(position, velocity, effort)``."""
        return {
            n: (q, qd, tau)
            for n, q, qd, tau in zip(
                self.name, self.position, self.velocity, self.effort, strict=True
            )
        }


class JointCommand(_Joints, kw_only=True):
    """Joint targets from the controller to the bridge/sim (``cmd/joints``).

    Proximal joints: position target [rad] (effort = current/force limit); pivots: position
    [rad]; rollers: velocity [rad/s]. A subset decodes; the sim and the bridge execute only
    a complete command (:mod:`rollerctl.command_gate`).
    """


class JointState(_Joints, kw_only=True):
    """Measured joint state from the bridge/sim (``state/joints``)."""


class ObjectState(msgspec.Struct, kw_only=True):
    """Object pose and twist in the palm frame G (``state/object``, ``sim/object``, ...)."""

    position: list[float]  # [m] x, y, z of the object's centre
    orientation: list[float]  # [-] unit quaternion qx, qy, qz, qw
    linear: list[float]  # [m/s]
    angular: list[float]  # [rad/s]
    source: str  # "odometry" | "feedback" | "sim" | a sensor name
    stamp: float = msgspec.field(default_factory=time.time)  # [s]
    #: False while the sender does not know the orientation (the controller's estimate
    #: after a start or restart, until a measured pose or a reset sets it): the orientation
    #: field is then only where the integration started.
    orientation_known: bool = True
    #: How far the orientation may be off [rad] (the controller's estimate: the slip its
    #: joints see and its model's drift since the orientation was last set); None: not
    #: stated (a sensor, the sim, or an orientation not known).
    orientation_uncertainty_rad: float | None = None

    def __post_init__(self) -> None:
        _vector("position", self.position, 3)
        _vector("orientation", self.orientation, 4)
        _vector("linear", self.linear, 3)
        _vector("angular", self.angular, 3)
        _stamp(self.stamp)
        _name("source", self.source)
        if self.orientation_uncertainty_rad is not None:
            _finite("orientation_uncertainty_rad", [self.orientation_uncertainty_rad])
            if self.orientation_uncertainty_rad < 0.0:
                raise ValidationError(
                    "out_of_range",
                    f"orientation_uncertainty_rad {self.orientation_uncertainty_rad} < 0",
                )
        if any(abs(x) > MAX_OBJECT_POSITION_M for x in self.position):
            raise ValidationError("out_of_range", f"position {self.position} m")
        norm = math.sqrt(sum(q * q for q in self.orientation))
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            raise ValidationError("not_unit_quaternion", f"|orientation| = {norm:.6g}")
        _norm_at_most("linear", self.linear, MAX_OBJECT_LINEAR_M_S, "m/s")
        _norm_at_most("angular", self.angular, MAX_OBJECT_ANGULAR_RAD_S, "rad/s")


class Status(msgspec.Struct, kw_only=True):
    """Health of one component (``status/{component}``, ~2 Hz)."""

    component: str
    state: str  # "ok" | "degraded" | "fault"
    detail: str = ""
    counters: dict[str, float] = msgspec.field(default_factory=dict)
    stamp: float = msgspec.field(default_factory=time.time)  # [s]

    def __post_init__(self) -> None:
        _name("component", self.component)
        if self.state not in STATES:
            raise ValidationError(
                "unknown_state", f"{self.state!r} is not one of {', '.join(STATES)}"
            )
        _stamp(self.stamp)
        _finite("counters", list(self.counters.values()))


#: Per-finger contact states carried by GraspState.
CONTACT_STATES: tuple[str, ...] = ("in_contact", "slipping", "lost", "not_pressing")


#: The grasp's lifecycle states (rollerctl.control.lifecycle).
LIFECYCLE_STATES = ("open", "closing", "drawing", "holding", "releasing")


class GraspState(msgspec.Struct, kw_only=True):
    """Per-finger contact state from the joints alone (``state/grasp``, controller → all).

    ``contact`` maps finger ("1", "2", "3") to one of :data:`CONTACT_STATES`; ``grip`` to the
    commanded proximal effort limit [N·m]; ``reason`` says why anything is not nominal.
    """

    contact: dict[str, str]
    grip: dict[str, float]
    reason: str = ""
    stamp: float = msgspec.field(default_factory=time.time)  # [s]
    lifecycle: str = "holding"  # one of LIFECYCLE_STATES (docs/protocol.md)

    def __post_init__(self) -> None:
        if self.lifecycle not in LIFECYCLE_STATES:
            raise ValidationError("schema", f"lifecycle {self.lifecycle!r}")
        for finger, state in self.contact.items():
            if finger not in ("1", "2", "3") or state not in CONTACT_STATES:
                raise ValidationError("schema", f"contact {finger!r}: {state!r}")
        _finite("grip", list(self.grip.values()))
        _stamp(self.stamp)


#: Frames of a goal's target: the palm frame G, or relative to the pose it starts from.
GOAL_FRAMES: tuple[str, ...] = ("palm", "relative")
#: A goal's states on ``state/goal``, in the order they can follow each other.
GOAL_STATES: tuple[str, ...] = ("accepted", "active", "succeeded", "aborted", "canceled")
MAX_GOAL_OFFSET_M = 0.05  # [m] per component, a relative goal's centre offset
MAX_GOAL_TOLERANCE_M = 0.01  # [m] a goal's position tolerance


class GoalCommand(msgspec.Struct, kw_only=True):
    """A goal for the planner (``cmd/goal``): orientation and/or centre, tolerances, frame.

    ``orientation`` a unit quaternion x-y-z-w, ``position`` [m] in G (``frame`` ``palm``)
    or an offset in G from the current centre (``relative``, where ``orientation`` is a
    rotation in G applied to the current one); at least one of the two. ``tolerance_rad``
    in (0, π], ``tolerance_m`` in (0, :data:`MAX_GOAL_TOLERANCE_M`]; ``final_mode`` the
    configuration to end in (default: the one in force when the goal starts). A new goal
    pre-empts the one running.
    """

    id: str
    orientation: list[float] | None = None
    position: list[float] | None = None
    frame: str = "palm"
    tolerance_rad: float = math.radians(0.5)
    tolerance_m: float = 1e-3
    final_mode: str | None = None
    stamp: float = msgspec.field(default_factory=time.time)  # [s]

    def __post_init__(self) -> None:
        _name("id", self.id)
        _stamp(self.stamp)
        if self.orientation is None and self.position is None:
            raise ValidationError("schema", "a goal needs an orientation, a position or both")
        if self.frame not in GOAL_FRAMES:
            raise ValidationError("schema", f"frame {self.frame!r}: one of {GOAL_FRAMES}")
        if self.orientation is not None:
            _vector("orientation", self.orientation, 4)
            norm = math.sqrt(sum(q * q for q in self.orientation))
            if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
                raise ValidationError("not_unit_quaternion", f"|orientation| = {norm:.6g}")
        if self.position is not None:
            _vector("position", self.position, 3)
            bound = MAX_GOAL_OFFSET_M if self.frame == "relative" else MAX_OBJECT_POSITION_M
            if any(abs(x) > bound for x in self.position):
                raise ValidationError("out_of_range", f"position {self.position} m > {bound:g}")
        _finite("tolerances", [self.tolerance_rad, self.tolerance_m])
        if not 0.0 < self.tolerance_rad <= math.pi:
            raise ValidationError("out_of_range", f"tolerance_rad {self.tolerance_rad:g}")
        if not 0.0 < self.tolerance_m <= MAX_GOAL_TOLERANCE_M:
            raise ValidationError("out_of_range", f"tolerance_m {self.tolerance_m:g}")
        if self.final_mode is not None and self.final_mode not in MODES:
            raise ValidationError("unknown_mode", f"final_mode {self.final_mode!r}")


class GoalCancel(msgspec.Struct, kw_only=True):
    """Cancel a goal (``cmd/goal_cancel``): the one named ``id``, or (None) whichever runs."""

    id: str | None = None
    stamp: float = msgspec.field(default_factory=time.time)  # [s]

    def __post_init__(self) -> None:
        if self.id is not None:
            _name("id", self.id)
        _stamp(self.stamp)


class GoalFeedback(msgspec.Struct, kw_only=True):
    """Where a goal stands (``state/goal``, planner → all, 10 Hz while it runs).

    ``state`` in :data:`GOAL_STATES`; ``reason`` why it ended (``bad_goal`` when the goal
    itself was refused); ``plan`` the segments of the latest (re-)plan, the first the one
    running (``running``, empty when none); ``segments_done`` how many have run;
    ``remaining_rad`` [rad] and ``remaining_m`` [m] from the estimate to the goal;
    ``time_left_s`` the plan's predicted time left [s].
    """

    id: str
    state: str
    reason: str = ""
    bad_goal: bool = False
    plan: list[str] = msgspec.field(default_factory=list)
    running: str = ""
    segments_done: int = 0
    remaining_rad: float = 0.0
    remaining_m: float = 0.0
    time_left_s: float = 0.0
    stamp: float = msgspec.field(default_factory=time.time)  # [s]

    def __post_init__(self) -> None:
        _name("id", self.id)
        if self.state not in GOAL_STATES:
            raise ValidationError("unknown_state", f"{self.state!r}: one of {GOAL_STATES}")
        _finite("remaining", [self.remaining_rad, self.remaining_m, self.time_left_s])
        _stamp(self.stamp)


_ENCODER = msgspec.json.Encoder()
_DECODERS: dict[type, msgspec.json.Decoder[Any]] = {}


def encode(msg: msgspec.Struct) -> bytes:
    """Serialise a message to its wire form (JSON, UTF-8)."""
    return _ENCODER.encode(msg)


def _reason_of(error: msgspec.ValidationError) -> str:
    text = str(error)
    if "out of range" in text:
        return "out_of_range"
    if "length" in text:
        return "wrong_length"
    return "schema"


def decode(msg_type: type[M], payload: bytes | bytearray | memoryview | str) -> M:
    """Parse and validate one wire payload.

    Args:
        msg_type: The expected message struct, e.g. :class:`Twist`.
        payload: The raw payload (JSON, UTF-8).

    Returns:
        The validated message.

    Raises:
        ValidationError: ``reason`` is one of :data:`REASONS`.
    """
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise ValidationError("too_large", f"{len(payload)} bytes > {MAX_PAYLOAD_BYTES}")
    decoder = _DECODERS.get(msg_type)
    if decoder is None:
        decoder = _DECODERS[msg_type] = msgspec.json.Decoder(msg_type)
    try:
        return _parse(decoder, msg_type, payload)
    except ValidationError:
        raise
    except RecursionError:
        raise ValidationError("too_deep", "nesting too deep to parse") from None
    except Exception as error:  # a payload must never raise anything else out of decode
        raise ValidationError("decode_error", f"{type(error).__name__}: {error}"[:200]) from None


def _parse(
    decoder: msgspec.json.Decoder[Any],
    msg_type: type[M],
    payload: bytes | bytearray | memoryview | str,
) -> M:
    try:
        return decoder.decode(payload)
    except msgspec.ValidationError as error:
        raise ValidationError(_reason_of(error), str(error)) from None
    except msgspec.DecodeError as error:
        # Strict JSON has no NaN/Infinity; Python's json module writes them. Re-parse
        # leniently so that such payloads are reported as non_finite, not malformed.
        if "nest" in str(error).lower():
            raise ValidationError("too_deep", str(error)) from None
        try:
            obj = json.loads(bytes(payload) if not isinstance(payload, str) else payload)
        except (ValueError, UnicodeDecodeError):
            raise ValidationError("malformed_json", str(error)) from None
    try:
        return msgspec.convert(obj, msg_type)
    except msgspec.ValidationError as error:
        raise ValidationError(_reason_of(error), str(error)) from None


class StampWindow:
    """Receive-side check: a message's ``stamp`` within ``[now - max_age_s, now + max_future_s]``.

    ``now`` is the receiver's wall clock (``time.time()``) when the sample arrives: the stamp
    is the sender's wall clock, so across machines the clocks must agree to within
    ``max_future_s`` (NTP/chrony on the robot LAN; one clock on loopback). Freshness for the
    controller's timeouts is measured on the local receive time (``Latest.age_s``), which no
    clock difference affects; this check only refuses stamps that say the message is old or
    from the future. Use as ``Latest(..., check=StampWindow(...))``.
    """

    def __init__(self, max_age_s: float, max_future_s: float = MAX_FUTURE_SKEW_S) -> None:
        self.max_age_s = float(max_age_s)
        self.max_future_s = float(max_future_s)

    def __call__(self, msg: Any, sender: str = "", now_s: float = 0.0) -> tuple[str, str] | None:
        """None if ``msg.stamp`` is in the window, else ``(reason, detail)``."""
        age_s = time.time() - msg.stamp
        if age_s > self.max_age_s:
            return "stale", f"stamp {age_s:.3f} s old > {self.max_age_s:g} s"
        if age_s < -self.max_future_s:
            return "future", f"stamp {-age_s:.3f} s ahead > {self.max_future_s:g} s"
        return None


#: The default receive-side stamp check per message type (:meth:`Node.latest` applies it).
#: A goal or a cancel stamped longer ago than this [s] is stale (not a replayed command).
GOAL_MAX_AGE_S = 2.0
STAMP_WINDOWS: dict[type, StampWindow] = {
    Twist: StampWindow(TWIST_MAX_AGE_S),
    GoalCommand: StampWindow(GOAL_MAX_AGE_S),
    GoalCancel: StampWindow(GOAL_MAX_AGE_S),
}


class RejectCounter:
    """Thread-safe count of rejected payloads per reason, with rate-limited logging.

    Every service owns one (the :class:`rollerctl.transport.Node` does) and reports
    ``counts()`` in its status counters. At most one log line per reason per
    ``log_interval_s``, carrying the running count, so that a flood of bad payloads cannot
    flood the log.
    """

    def __init__(
        self,
        logger: logging.Logger | None = None,
        log_interval_s: float = 1.0,
        level: int = logging.WARNING,
    ) -> None:
        self._logger = logger or logging.getLogger("rollerctl.rejects")
        self._interval_s = log_interval_s
        self._level = level
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        self._last_log: dict[str, float] = {}

    def reject(self, reason: str, detail: str = "", source: str = "") -> int:
        """Count one rejection; log it unless this reason was logged recently.

        Args:
            reason: Short counter key (see :data:`REASONS`).
            detail: Human-readable detail (logged, not stored).
            source: Where the payload came from, e.g. its key expression.

        Returns:
            The running count for this reason.
        """
        now = time.monotonic()
        with self._lock:
            count = self._counts[reason] = self._counts.get(reason, 0) + 1
            last = self._last_log.get(reason)
            should_log = last is None or now - last >= self._interval_s
            if should_log:
                self._last_log[reason] = now
        if should_log:
            where = f"{source}: " if source else ""
            self._logger.log(
                self._level,
                "%srejected payload (%s: %s) [%d so far]",
                where,
                reason,
                detail,
                count,
            )
        return count

    def reject_error(self, error: ValidationError, source: str = "") -> int:
        """Count a :class:`ValidationError` under its reason."""
        return self.reject(error.reason, error.detail, source)

    def counts(self) -> dict[str, int]:
        """Snapshot of the counts per reason."""
        with self._lock:
            return dict(self._counts)

    @property
    def total(self) -> int:
        """Total rejections so far."""
        with self._lock:
            return sum(self._counts.values())
