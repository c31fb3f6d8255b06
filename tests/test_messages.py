"""Wire messages: round trips and rejection of bad payloads with stable reasons."""

from __future__ import annotations

import json
import logging
import math
import threading

import pytest

from rollerctl.exceptions import ValidationError
from rollerctl.messages import (
    MAX_LINEAR_M_S,
    MODES,
    REASONS,
    JointCommand,
    JointState,
    ModeCommand,
    ObjectState,
    RejectCounter,
    Status,
    Twist,
    decode,
    encode,
)
from rollerctl.params import JOINT_NAMES

TWIST = {"linear": [0.01, 0.0, -0.02], "angular": [0.0, 0.5, 0.0], "stamp": 12.5}
JOINTS = {
    "name": list(JOINT_NAMES),
    "position": [0.1] * 9,
    "velocity": [0.0] * 9,
    "effort": [0.0] * 9,
    "stamp": 3.0,
}
OBJECT = {
    "position": [0.0, 0.0, 0.1],
    "orientation": [0.0, 0.0, 0.0, 1.0],
    "linear": [0.0, 0.0, 0.0],
    "angular": [0.0, 0.0, 0.0],
    "source": "sim",
    "stamp": 1.0,
}
STATUS = {"component": "controller", "state": "ok", "detail": "", "counters": {"ticks": 3}}


def _bytes(obj: object) -> bytes:
    return json.dumps(obj).encode()  # Python writes NaN/Infinity for non-finite floats


def _with(base: dict, **changes: object) -> bytes:
    return _bytes({**base, **changes})


def test_round_trip_every_message() -> None:
    """Encode then decode gives back an equal message for every payload type."""
    messages = [
        Twist(**TWIST),
        ModeCommand(mode="VVV"),
        JointCommand(**JOINTS),
        JointState(**JOINTS),
        ObjectState(**OBJECT),
        Status(component="sim", state="degraded", detail="slow", counters={"late": 2}),
    ]
    for msg in messages:
        assert decode(type(msg), encode(msg)) == msg


def test_wire_form_is_the_design_json() -> None:
    """The encoded twist is a plain JSON object with the DESIGN.md field names."""
    assert json.loads(encode(Twist(**TWIST))) == TWIST


def test_every_mode_is_accepted() -> None:
    """All six Table II configurations decode."""
    assert [decode(ModeCommand, _bytes({"mode": m})).mode for m in MODES] == list(MODES)


def test_joint_subset_in_any_order_is_accepted() -> None:
    """A joint message may carry a subset of the joints, in any order."""
    msg = decode(
        JointCommand,
        _bytes(
            {
                "name": ["roller_3", "pivot_1"],
                "position": [0, 0.2],
                "velocity": [3, 0],
                "effort": [0, 0],
            }
        ),
    )
    assert msg.as_dict() == {"roller_3": (0.0, 3.0, 0.0), "pivot_1": (0.2, 0.0, 0.0)}


def test_missing_stamp_defaults_to_now() -> None:
    """A payload without a stamp gets a finite, recent stamp."""
    msg = decode(ModeCommand, b'{"mode":"HHx"}')
    assert msg.mode == "HHx"
    twist = decode(Twist, _bytes({"linear": [0, 0, 0], "angular": [0, 0, 0]}))
    assert twist.stamp > 1e9


@pytest.mark.parametrize(
    ("msg_type", "payload", "reason"),
    [
        (Twist, b'{"linear": [0, 0', "malformed_json"),
        (Twist, b"\xff\xfe\x00", "malformed_json"),
        (Twist, b"", "malformed_json"),
        (Twist, b"[1, 2, 3]", "schema"),
        (Twist, b'{"angular": [0, 0, 0]}', "schema"),
        (Twist, _with(TWIST, linear=["a", 0, 0]), "schema"),
        (Twist, _with(TWIST, linear=[True, 0, 0]), "schema"),
        (Twist, _with(TWIST, linear=[0, 0]), "wrong_length"),
        (Twist, _with(TWIST, angular=[0, 0, 0, 0]), "wrong_length"),
        (Twist, _with(TWIST, linear=[math.nan, 0, 0]), "non_finite"),
        (Twist, _with(TWIST, angular=[0, math.inf, 0]), "non_finite"),
        (Twist, _with(TWIST, stamp=math.nan), "non_finite"),
        (Twist, _with(TWIST, linear=[2 * MAX_LINEAR_M_S, 0, 0]), "out_of_range"),
        (Twist, _with(TWIST, angular=[0, 0, 1e6]), "out_of_range"),
        (Twist, b'{"linear": [1e400, 0, 0], "angular": [0, 0, 0]}', "out_of_range"),
        (ModeCommand, b'{"mode": "VVZ"}', "unknown_mode"),
        (ModeCommand, b'{"mode": "vvv"}', "unknown_mode"),
        (ModeCommand, b'{"mode": 3}', "schema"),
        (JointState, _with(JOINTS, name=["thumb", *JOINT_NAMES[1:]]), "unknown_joint"),
        (JointState, _with(JOINTS, name=[JOINT_NAMES[0]] * 9), "duplicate_joint"),
        (JointState, _with(JOINTS, position=[0.0] * 8), "wrong_length"),
        (JointCommand, _with(JOINTS, velocity=[math.nan] * 9), "non_finite"),
        (JointCommand, _with(JOINTS, position=[100.0] * 9), "out_of_range"),
        (JointCommand, _with(JOINTS, velocity=[1e5] * 9), "out_of_range"),
        (JointCommand, _with(JOINTS, effort=[-1e4] * 9), "out_of_range"),
        (ObjectState, _with(OBJECT, orientation=[0, 0, 0, 2]), "not_unit_quaternion"),
        (ObjectState, _with(OBJECT, orientation=[0, 0, 1]), "wrong_length"),
        (ObjectState, _with(OBJECT, position=[1e3, 0, 0]), "out_of_range"),
        (ObjectState, _with(OBJECT, source=""), "bad_name"),
        (ObjectState, _with(OBJECT, orientation_uncertainty_rad=-0.1), "out_of_range"),
        (ObjectState, _with(OBJECT, orientation_uncertainty_rad="small"), "schema"),
        (Status, _with(STATUS, state="broken"), "unknown_state"),
        (Status, _with(STATUS, component="a/b"), "bad_name"),
        (Status, _with(STATUS, counters={"x": "many"}), "schema"),
        (Twist, b" " * 70000, "too_large"),
    ],
)
def test_bad_payload_is_rejected_with_reason(msg_type: type, payload: bytes, reason: str) -> None:
    """Each kind of bad payload raises ValidationError with its stable reason key."""
    with pytest.raises(ValidationError) as info:
        decode(msg_type, payload)
    assert info.value.reason == reason
    assert info.value.reason in REASONS


def test_continuous_roller_position_may_be_large() -> None:
    """Roller odometry (continuous joint) may exceed 2π; a bounded joint may not."""
    decode(
        JointState,
        _bytes({"name": ["roller_1"], "position": [5000.0], "velocity": [0], "effort": [0]}),
    )
    with pytest.raises(ValidationError):
        decode(
            JointState,
            _bytes({"name": ["pivot_1"], "position": [5000.0], "velocity": [0], "effort": [0]}),
        )


def test_constructing_invalid_message_raises() -> None:
    """Messages built in code are validated like decoded ones."""
    with pytest.raises(ValidationError) as info:
        Twist(linear=[math.nan, 0.0, 0.0], angular=[0.0, 0.0, 0.0])
    assert info.value.reason == "non_finite"


def test_extra_fields_are_ignored() -> None:
    """Unknown extra fields do not make a payload invalid (forward compatibility)."""
    assert decode(Twist, _with(TWIST, frame="G")) == Twist(**TWIST)


def test_reject_counter_counts_and_rate_limits_logging(caplog: pytest.LogCaptureFixture) -> None:
    """Counts are exact across threads; a burst logs one line per reason."""
    counter = RejectCounter(logging.getLogger("test.rejects"), log_interval_s=60.0)

    def burst() -> None:
        for _ in range(500):
            counter.reject("non_finite", "nan")

    with caplog.at_level(logging.WARNING, logger="test.rejects"):
        threads = [threading.Thread(target=burst) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        counter.reject_error(ValidationError("unknown_mode", "'X'"), source="cmd/mode")
    assert counter.counts() == {"non_finite": 2000, "unknown_mode": 1}
    assert counter.total == 2001
    lines = [r.getMessage() for r in caplog.records if r.name == "test.rejects"]
    assert len(lines) == 2
    assert any("cmd/mode" in line and "unknown_mode" in line for line in lines)
