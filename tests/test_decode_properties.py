"""Property-based tests (Hypothesis): no payload on any key can make the decode path throw.

For every message type, on payloads built from its own fields with wrong types, NaN/Inf,
huge numbers, huge arrays, unknown fields nested deeply (beside a NaN, so that the lenient
parser runs too) and from arbitrary JSON and bytes, :func:`rollerctl.messages.decode` returns
a message or raises :class:`ValidationError` with a reason of ``REASONS``: nothing else.
The receive path of every key (a real :class:`rollerctl.transport.Latest` on a real Zenoh
session, loopback) counts each such payload as received or rejected and never raises into
Zenoh. Bounded example counts keep the module to a few seconds.
"""

from __future__ import annotations

import json
import math
import threading
import time

import msgspec
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rollerctl.exceptions import ValidationError
from rollerctl.messages import (
    MAX_FUTURE_SKEW_S,
    REASONS,
    GoalCancel,
    GoalCommand,
    GoalFeedback,
    GraspCommand,
    GraspState,
    JointCommand,
    JointState,
    ModeCommand,
    ObjectState,
    StampWindow,
    Status,
    Twist,
    decode,
)
from rollerctl.params import JOINT_NAMES
from rollerctl.transport import Keys, Latest, make_config, open_session

MESSAGE_TYPES = (
    Twist,
    ModeCommand,
    JointCommand,
    JointState,
    ObjectState,
    Status,
    GoalCommand,
    GoalCancel,
    GoalFeedback,
    GraspCommand,
    GraspState,
)
KEYS = Keys("test/properties")
TYPE_OF_KEY = {
    KEYS.cmd_twist: Twist,
    KEYS.cmd_mode: ModeCommand,
    KEYS.cmd_joints: JointCommand,
    KEYS.state_joints: JointState,
    KEYS.state_object: ObjectState,
    KEYS.sim_object: ObjectState,
    KEYS.state_object_measured: ObjectState,
    KEYS.status("sim"): Status,
    KEYS.cmd_goal: GoalCommand,
    KEYS.cmd_goal_cancel: GoalCancel,
    KEYS.state_goal: GoalFeedback,
    KEYS.cmd_grasp: GraspCommand,
    KEYS.state_grasp: GraspState,
}
FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -0.0]),
)
names = st.one_of(st.sampled_from(JOINT_NAMES), st.text(max_size=70))
json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=20)),
    lambda inner: st.one_of(
        st.lists(inner, max_size=6), st.dictionaries(st.text(max_size=8), inner, max_size=6)
    ),
    max_leaves=30,
)
#: what a field may hold: right-looking lists of numbers or names, huge arrays, anything
field_values = st.one_of(
    json_values,
    st.lists(numbers, max_size=12),
    st.lists(names, max_size=12),
    st.integers(min_value=0, max_value=20_000).map(lambda n: [0.0] * n),  # huge arrays
    st.sampled_from(["VVV", "XYZ", "ok", "fault", "sim", ""]),
)


def _fields(msg_type: type) -> tuple[str, ...]:
    return tuple(f.encode_name for f in msgspec.structs.fields(msg_type))


@st.composite
def payloads(draw, msg_type: type) -> bytes:
    """A payload for ``msg_type``: its fields (some dropped, some wrong), maybe deep nesting."""
    fields = {f: draw(field_values) for f in _fields(msg_type)}
    for f in draw(st.lists(st.sampled_from(_fields(msg_type)), max_size=2)):
        fields.pop(f, None)
    text = json.dumps(fields, allow_nan=True)
    depth = draw(st.sampled_from([0, 0, 10, 999, 1001, 5000, 20_000]))
    if depth:  # deep nesting in an unknown field, beside a NaN: both parsers run
        inner = "[" * depth + "]" * depth
        text = text[:-1] + ("," if fields else "") + f'"nan":NaN,"deep":{inner}}}'
    return text.encode()


def _assert_decodes_or_rejects(msg_type: type, payload: bytes) -> None:
    try:
        msg = decode(msg_type, payload)
    except ValidationError as error:
        assert error.reason in REASONS, error
    else:
        assert isinstance(msg, msg_type)


@pytest.mark.parametrize("msg_type", MESSAGE_TYPES, ids=lambda t: t.__name__)
@FAST
@given(data=st.data())
def test_decode_returns_a_message_or_a_known_reason(msg_type, data):
    """Field-shaped payloads (wrong types, NaN, huge, nested): a message or a counted reason."""
    _assert_decodes_or_rejects(msg_type, data.draw(payloads(msg_type)))


@pytest.mark.parametrize("msg_type", MESSAGE_TYPES, ids=lambda t: t.__name__)
@FAST
@given(value=json_values, raw=st.binary(max_size=200))
def test_arbitrary_json_and_bytes_never_raise_anything_else(msg_type, value, raw):
    """Any JSON value (NaN allowed) and any bytes: a message or a ValidationError."""
    _assert_decodes_or_rejects(msg_type, json.dumps(value, allow_nan=True).encode())
    _assert_decodes_or_rejects(msg_type, raw)


def test_deep_nesting_beside_nan_is_too_deep_not_a_recursion_error():
    """The issue's payload (1,000+ levels in an unknown field beside a NaN): ``too_deep``."""
    for depth in (1000, 5000, 30_000):
        payload = b'{"linear":[NaN,0,0],"angular":[0,0,0],"x":' + b"[" * depth
        payload += b"]" * depth + b"}"
        with pytest.raises(ValidationError) as caught:
            decode(Twist, payload)
        assert caught.value.reason in ("too_deep", "too_large")


@FAST
@given(offset_s=st.floats(min_value=-1e6, max_value=1e6))
def test_stamp_window_keeps_only_recent_stamps(offset_s):
    """A twist stamped ``offset_s`` from now is kept iff -0.2 s <= offset <= +0.05 s."""
    window = StampWindow(max_age_s=0.2)
    twist = Twist(linear=[0.0] * 3, angular=[0.0] * 3, stamp=time.time() + offset_s)
    verdict = window(twist)
    if -0.19 <= offset_s <= MAX_FUTURE_SKEW_S - 0.01:
        assert verdict is None
    elif offset_s < -0.21:
        assert verdict is not None and verdict[0] == "stale"
    elif offset_s > MAX_FUTURE_SKEW_S + 0.01:
        assert verdict is not None and verdict[0] == "future"


@pytest.fixture(scope="module")
def session():
    s = open_session(make_config())
    yield s
    s.close()


class _Receivers:
    """A real Latest per key on one session, with a counter of outcomes."""

    def __init__(self, session) -> None:
        self.latest = {key: Latest(t, source=key) for key, t in TYPE_OF_KEY.items()}
        self.subs = [session.declare_subscriber(k, lat) for k, lat in self.latest.items()]
        self.session = session

    def outcomes(self, key: str) -> int:
        latest = self.latest[key]
        return latest.received + latest.rejected

    def put_and_wait(self, key: str, payload: bytes) -> None:
        before = self.outcomes(key)
        self.session.put(key, payload)
        deadline = time.monotonic() + 2.0
        while self.outcomes(key) == before:
            assert time.monotonic() < deadline, f"{key}: payload neither received nor rejected"
            time.sleep(0.0005)


@pytest.fixture(scope="module")
def receivers(session):
    r = _Receivers(session)
    yield r
    for sub in r.subs:
        sub.undeclare()


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_every_key_counts_every_payload_over_zenoh(receivers, data):
    """On every key, a real subscriber counts each hostile payload as received or rejected."""
    key = data.draw(st.sampled_from(sorted(TYPE_OF_KEY)))
    payload = data.draw(st.one_of(payloads(TYPE_OF_KEY[key]), st.binary(max_size=100)))
    receivers.put_and_wait(key, payload)


def test_a_check_that_raises_is_a_counted_reject(session):
    """A receive-side check that raises is counted (``check_error``), not raised into Zenoh."""

    def broken(msg, sender, now_s):
        raise RuntimeError("bug in a check")

    latest = Latest(Twist, check=broken)
    sub = session.declare_subscriber(KEYS.cmd_twist + "_check", latest)
    try:
        done = threading.Event()
        session.put(KEYS.cmd_twist + "_check", msgspec.json.encode(Twist.zero()))
        deadline = time.monotonic() + 2.0
        while latest.rejected == 0 and time.monotonic() < deadline:
            done.wait(0.005)
        assert latest.rejected == 1 and latest.received == 0
        assert latest.rejects.counts() == {"check_error": 1}
    finally:
        sub.undeclare()
