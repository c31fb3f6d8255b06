"""ROS 2 wire without ROS: golden CDR bytes, rmw_zenoh key expressions, tokens, attachments.

The expected bytes are laid out by hand below (:class:`Cdr`: XCDR1 little-endian, the
4-byte encapsulation header ``00 01 00 00``, each primitive aligned to its size from the
start of the payload, strings as uint32 length with the NUL counted) and compared with what
rosbags encodes. The key expressions and tokens are the formats and examples of rmw_zenoh's
``docs/design.md`` (commit 2feea92), copied here as literal text.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
import xxhash

from rollerctl import messages as m
from rollerctl.exceptions import ValidationError
from rollerctl.ros import mapping
from rollerctl.ros import rmw_zenoh as rz
from rollerctl.ros import types as t

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"


class Cdr:
    """A hand-written little-endian CDR layout, to check the encoder against.

    Each method appends one field (aligned to its size) and returns the builder.
    """

    def __init__(self) -> None:
        self.body = b""

    def _align(self, n: int) -> None:
        self.body += b"\0" * (-len(self.body) % n)

    def u8(self, v: int) -> Cdr:
        """uint8."""
        self.body += struct.pack("<B", v)
        return self

    def i32(self, v: int) -> Cdr:
        """int32."""
        self._align(4)
        self.body += struct.pack("<i", v)
        return self

    def u32(self, v: int) -> Cdr:
        """uint32."""
        self._align(4)
        self.body += struct.pack("<I", v)
        return self

    def f64(self, *values: float) -> Cdr:
        """float64 values."""
        for v in values:
            self._align(8)
            self.body += struct.pack("<d", v)
        return self

    def string(self, text: str) -> Cdr:
        """uint32 length (with NUL), bytes, NUL."""
        data = text.encode() + b"\0"
        self.u32(len(data))
        self.body += data
        return self

    def header(self, sec: int, nanosec: int, frame: str) -> Cdr:
        """std_msgs/Header: int32 sec, uint32 nanosec, frame_id."""
        return self.i32(sec).u32(nanosec).string(frame)

    def bytes(self) -> bytes:
        """Encapsulation header + body."""
        return b"\x00\x01\x00\x00" + self.body


OBJECT = m.ObjectState(
    position=[0.001, -0.002, 0.0735],
    orientation=[0.0, 0.0, 0.6, 0.8],
    linear=[0.01, 0.0, 0.0],
    angular=[0.0, 0.0, 0.5],
    source="odometry",
    stamp=1700000000.25,
)


def test_string_cdr_is_the_length_prefixed_text():
    """std_msgs/String "hi": header, uint32 3, 'h' 'i' NUL (literal bytes)."""
    (msg,) = mapping.mode_command(m.ModeCommand(mode="VVV"))
    assert t.encode(msg, t.STRING) == bytes.fromhex("00010000 04000000 56565600")
    assert t.encode(t.TYPES[t.STRING](data="hi"), t.STRING).hex() == "0001000003000000686900"


def test_twist_stamped_cdr_matches_the_hand_layout():
    """TwistStamped in palm: stamp 1.5 s, 'palm', pad to 8, six float64."""
    (msg,) = mapping.twist_command(m.Twist(linear=[0.1, 0, 0], angular=[0, 0, 0.5], stamp=1.5))
    expected = Cdr().header(1, 500_000_000, "palm").f64(0.1, 0, 0, 0, 0, 0.5).bytes()
    assert t.encode(msg, t.TWIST_STAMPED) == expected
    assert expected.hex() == (
        "00010000" "01000000" "0065cd1d" "05000000" "70616c6d00" "00000000000000"  # pad to 24
        "9a9999999999b93f" + "0" * 64 + "000000000000e03f"
    )  # fmt: skip


def test_pose_stamped_cdr_matches_the_hand_layout():
    """PoseStamped: header in palm, position xyz, orientation xyzw (float64)."""
    pose, twist = mapping.object_pose_twist(OBJECT)
    head = (1700000000, 250_000_000, "palm")
    expected = Cdr().header(*head).f64(0.001, -0.002, 0.0735, 0.0, 0.0, 0.6, 0.8).bytes()
    assert t.encode(pose, t.POSE_STAMPED) == expected
    expected_twist = Cdr().header(*head).f64(0.01, 0, 0, 0, 0, 0.5).bytes()
    assert t.encode(twist, t.TWIST_STAMPED) == expected_twist


def test_tf_message_cdr_is_one_palm_to_object_transform():
    """TFMessage: uint32 1, header (palm), child 'object', translation, rotation."""
    _, _, tf = mapping.object_with_tf(OBJECT)
    expected = (
        Cdr()
        .u32(1)
        .header(1700000000, 250_000_000, "palm")
        .string("object")
        .f64(0.001, -0.002, 0.0735, 0.0, 0.0, 0.6, 0.8)
        .bytes()
    )
    assert t.encode(tf, t.TF_MESSAGE) == expected


def test_joint_state_cdr_matches_the_hand_layout():
    """JointState: empty frame, names as a string sequence, three float64 sequences."""
    js = m.JointState(
        name=["pivot_1", "roller_1"],
        position=[0.25, -1.5],
        velocity=[0.0, 2.0],
        effort=[0.125, 0.0],
        stamp=3.0,
    )
    (msg,) = mapping.joint_state(js)
    expected = (
        Cdr()
        .header(3, 0, "")
        .u32(2)
        .string("pivot_1")
        .string("roller_1")
        .u32(2)
        .f64(0.25, -1.5)
        .u32(2)
        .f64(0.0, 2.0)
        .u32(2)
        .f64(0.125, 0.0)
        .bytes()
    )
    assert t.encode(msg, t.JOINT_STATE) == expected
    back = t.decode(expected, t.JOINT_STATE)
    assert back.name == js.name and np.array_equal(back.effort, js.effort)


def test_diagnostic_array_cdr_carries_level_detail_and_counters():
    """DiagnosticArray: one status, level byte WARN for 'degraded', counters as key/values."""
    status = m.Status(
        component="controller",
        state="degraded",
        detail="mode VVV",
        counters={"ticks": 12.0},
        stamp=2.0,
    )
    (msg,) = mapping.diagnostics(status, hardware_id="rollerctl/hand0")
    expected = (
        Cdr()
        .header(2, 0, "")
        .u32(1)
        .u8(1)  # WARN
        .string("controller")
        .string("mode VVV")
        .string("rollerctl/hand0")
        .u32(2)
        .string("state")
        .string("degraded")
        .string("ticks")
        .string("12")
        .bytes()
    )
    assert t.encode(msg, t.DIAGNOSTIC_ARRAY) == expected


def test_type_hashes_include_the_one_the_design_document_prints():
    """The RIHS01 of std_msgs/String is design.md's; every hash is RIHS01_ + 64 hex."""
    assert t.type_hash(t.STRING) == STRING_HASH
    for name in (t.JOINT_STATE, t.POSE_STAMPED, t.TWIST_STAMPED, t.TF_MESSAGE):
        digest = t.type_hash(name)
        assert digest.startswith("RIHS01_") and len(digest) == 7 + 64
        int(digest[7:], 16)


def test_topic_key_expressions_are_the_documented_examples():
    """<domain>/<name>/<dds type>/<hash>: design.md's chatter examples, and ours."""
    expected = f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    assert rz.topic_keyexpr(0, "/chatter", t.STRING, STRING_HASH) == expected
    ns = rz.fully_qualified("/robot1", "chatter")
    assert rz.topic_keyexpr(0, ns, t.STRING, STRING_HASH) == f"0/robot1/{expected[2:]}"
    twist = rz.fully_qualified("/rollerctl", "cmd_twist")
    assert rz.topic_keyexpr(7, twist, t.TWIST_STAMPED, "RIHS01_x") == (
        "7/rollerctl/cmd_twist/geometry_msgs::msg::dds_::TwistStamped_/RIHS01_x"
    )
    assert rz.fully_qualified("/rollerctl", "/tf") == "/tf"


def test_liveliness_tokens_are_the_documented_examples():
    """NN, MS and MP tokens of design.md's listener/talker, rebuilt field by field."""
    zid_l, zid_t = "aac3178e146ba6f1fc6e6a4085e77f21", "8b20917502ee955ac4476e0266340d5c"
    assert rz.node_token(2, zid_l, 0, "/", "listener") == f"@ros2_lv/2/{zid_l}/0/0/NN/%/%/listener"
    sub = rz.Endpoint(rz.SUBSCRIPTION, "/chatter", t.STRING, STRING_HASH, rz.QoS(depth=10))
    assert sub.token(2, zid_l, 0, 10, "/", "listener") == (
        f"@ros2_lv/2/{zid_l}/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/"
        f"{STRING_HASH}/::,10:,:,:,,"
    )
    pub = rz.Endpoint(rz.PUBLISHER, "/chatter", t.STRING, STRING_HASH, rz.QoS(depth=7))
    assert pub.token(2, zid_t, 0, 10, "/", "talker") == (
        f"@ros2_lv/2/{zid_t}/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/"
        f"{STRING_HASH}/::,7:,:,:,,"
    )


def test_qos_string_leaves_defaults_empty():
    """rmw_zenoh defaults (reliable, volatile, keep last 42) are empty fields; others numbers."""
    assert rz.QoS(depth=42).keyexpr() == "::,:,:,:,,"
    assert rz.LATCHED_QOS.keyexpr() == ":1:,1:,:,:,,"
    assert rz.QoS(reliability=rz.BEST_EFFORT, history=rz.KEEP_ALL, depth=5).keyexpr() == (
        "2::2,5:,:,:,,"
    )


def test_gid_is_xxh3_128_of_the_token_low_half_first():
    """GID = XXH3-128(token): low 64 bits then high 64 bits, each little-endian."""
    token = "@ros2_lv/0/abc/0/1/MP/%/%/n/%t/std_msgs::msg::dds_::String_/RIHS01_x/::,10:,:,:,,"
    digest = xxhash.xxh3_128(token.encode()).intdigest()
    low, high = digest & (2**64 - 1), digest >> 64
    assert rz.gid_of(token) == struct.pack("<QQ", low, high)
    assert len(rz.gid_of(token)) == 16 and rz.gid_of(token) != rz.gid_of(token + "x")


def test_attachment_is_33_bytes_seq_stamp_gid():
    """int64 LE sequence, int64 LE source time [ns], 1-byte length 16, the 16 GID bytes."""
    gid = bytes(range(16))
    data = rz.Attachment(5, 1_700_000_000_123_456_789, gid).encode()
    assert data == struct.pack("<qqB", 5, 1_700_000_000_123_456_789, 16) + gid
    assert rz.Attachment.decode(data) == rz.Attachment(5, 1_700_000_000_123_456_789, gid)
    with pytest.raises(rz.RosNameError):
        rz.Attachment.decode(data[:20])


def test_sequencer_counts_from_one_and_stamps_now():
    """Consecutive attachments of a publisher: 1, 2, ...; stamps are the system clock."""
    import time

    seq = rz.Sequencer(bytes(16))
    first, second = (rz.Attachment.decode(seq.next()) for _ in range(2))
    assert (first.sequence_number, second.sequence_number) == (1, 2)
    assert abs(second.source_timestamp_ns - time.time_ns()) < 1e9


def test_names_and_domain_ids_are_checked():
    """Bad namespaces, node names and ROS_DOMAIN_ID values are refused with a reason."""
    assert rz.domain_id_from_env({}) == 0 and rz.domain_id_from_env({"ROS_DOMAIN_ID": "42"}) == 42
    for bad in ("-1", "abc", "233"):
        with pytest.raises(rz.RosNameError):
            rz.domain_id_from_env({"ROS_DOMAIN_ID": bad})
    for bad in ("rollerctl", "/a//b", "/1a", "/a b"):
        with pytest.raises(rz.RosNameError):
            rz.check_namespace(bad)
    with pytest.raises(rz.RosNameError):
        rz.check_name("roller-grasper")


def test_ros_inputs_are_validated_like_any_client():
    """cmd_twist: frame must be palm, bounds of messages.Twist; cmd_mode: a Table II mode."""
    (ok,) = mapping.twist_command(m.Twist(linear=[0, 0, 0], angular=[0, 0, 0.5]))
    twist = mapping.twist_from_ros(ok)
    assert twist.angular == [0.0, 0.0, 0.5]
    wrong_frame = t.TYPES[t.TWIST_STAMPED](header=t.header(0.0, "world"), twist=ok.twist)
    with pytest.raises(ValidationError) as error:
        mapping.twist_from_ros(wrong_frame)
    assert error.value.reason == "bad_frame"
    fast = t.TYPES[t.TWIST_STAMPED](
        header=ok.header,
        twist=t.Twist(linear=t.Vector3(x=5.0, y=0.0, z=0.0), angular=ok.twist.angular),
    )
    with pytest.raises(ValidationError) as error:
        mapping.twist_from_ros(fast)
    assert error.value.reason == "out_of_range"
    assert mapping.mode_from_ros(t.TYPES[t.STRING](data="HHx")).mode == "HHx"
    with pytest.raises(ValidationError):
        mapping.mode_from_ros(t.TYPES[t.STRING](data="XYZ"))


def test_routes_cover_the_protocol_keys():
    """Each key of the protocol has a route; status/* matches one chunk; others fall back."""
    for suffix in ("state/joints", "state/object", "status/sim", "cmd/twist", "cmd/mode",
                   "cmd/joints", "sim/object", "state/object_measured"):  # fmt: skip
        assert mapping.route_for(suffix) is not None, suffix
    assert mapping.route_for("status/a/b") is None
    assert mapping.fallback_topic("view/3d-scene") == "view/_3d_scene"


@pytest.mark.parametrize(
    "argv",
    [
        ["--namespace", "rollerctl"],
        ["--node", "roller-grasper"],
        ["--domain-id", "300"],
        ["--ros-router", "tcp/192.168.1.2:7447"],
        ["--connect", "tcp/10.0.0.1:7447", "--no-ros-router"],
    ],
)
def test_ros_refuses_bad_arguments_before_opening_a_session(argv, capsys):
    """Bad names, domain ids and non-loopback endpoints: exit 2 with the reason, no session."""
    from rollerctl.ros import adapter

    assert adapter.main(argv) == 2
    assert "rollerctl ros: error:" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--duration", "0"], ["--connect", "tcp/10.0.0.1:1"]])
def test_record_refuses_bad_arguments(argv, tmp_path, capsys):
    """A non-positive duration or a non-loopback endpoint: exit 2, no file written."""
    from rollerctl.ros import record

    out = tmp_path / "x.mcap"
    assert record.main(["--out", str(out), *argv]) == 2
    assert "rollerctl record: error:" in capsys.readouterr().err and not out.exists()
