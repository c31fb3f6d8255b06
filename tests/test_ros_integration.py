"""`rollerctl ros` with `rollerctl sim` and `rollerctl controller`, as real processes on loopback.

The test plays a ROS 2 node the way rmw_zenoh's ``docs/design.md`` (commit 2feea92)
describes one, written here from that document and not from ``rollerctl.ros``: it writes the
key expressions as ``<domain>/<name>/<dds type>/<RIHS01 hash>``, puts CDR payloads (rosbags)
with the 33-byte attachment, declares its own ``NN``/``MP`` liveliness tokens and parses
the adapter's. A hub session stands in for rmw_zenohd (``--ros-router`` points at it); the
ROS side connects to that hub only, and the adapter to both the hub and the sim.
"""

from __future__ import annotations

import itertools
import signal
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
import zenoh.ext
from rosbags.typesys import Stores, get_typestore

from rollerctl.commands.demo import Processes, angular_rate, free_port
from rollerctl.messages import ObjectState, Status, decode
from rollerctl.params import JOINT_NAMES
from rollerctl.transport import Keys, LatestByKey, make_config, subscribe_latest, wait_alive

pytestmark = pytest.mark.integration

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
DOMAIN = 0
TWIST = "geometry_msgs/msg/TwistStamped"


def ros_key(topic: str, type_name: str) -> str:
    """design.md: ``<domain_id>/<fully_qualified_name>/<type_name>/<type_hash>``."""
    package, kind, name = type_name.split("/")
    return f"{DOMAIN}/{topic.strip('/')}/{package}::{kind}::dds_::{name}_/" + str(
        STORE.hash_rihs01(type_name)
    )


def attachment(seq: int, gid: bytes) -> bytes:
    """design.md: int64 LE sequence, int64 LE time [ns], 1 byte GID length (16), GID."""
    return struct.pack("<qqB", seq, time.time_ns(), len(gid)) + gid


def parse_token(key: str) -> dict[str, str]:
    """design.md's liveliness token fields, by name."""
    names = ["admin", "domain", "session", "node_id", "entity_id", "kind", "enclave", "ns", "node"]
    names += ["topic", "type", "hash", "qos"]
    return dict(zip(names, key.split("/"), strict=False))


class Collector:
    """Samples of one key: payloads and attachments, thread-safe."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.samples: list[tuple[bytes, bytes | None, float]] = []

    def __call__(self, sample: zenoh.Sample) -> None:
        """Zenoh callback: keep the sample."""
        att = sample.attachment.to_bytes() if sample.attachment is not None else None
        with self.lock:
            self.samples.append((sample.payload.to_bytes(), att, time.time()))

    def wait(self, n: int, timeout_s: float) -> list[tuple[bytes, bytes | None, float]]:
        """The samples once there are ``n`` (or what came within ``timeout_s``)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            with self.lock:
                if len(self.samples) >= n:
                    return list(self.samples)
            time.sleep(0.02)
        with self.lock:
            return list(self.samples)


def collect(
    session: zenoh.Session, topic: str, type_name: str, n: int, timeout_s: float
) -> list[tuple[bytes, bytes | None, float]]:
    """Subscribe to a ROS topic until ``n`` samples came (or ``timeout_s``), then undeclare."""
    collector = Collector()
    sub = session.declare_subscriber(ros_key(topic, type_name), collector)
    try:
        return collector.wait(n, timeout_s)
    finally:
        sub.undeclare()


def twist_cdr(frame: str, wz_rad_s: float) -> bytes:
    """CDR of a TwistStamped (header stamp 0, as `ros2 topic pub` sends it) turning about Z."""
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    V3, Twist = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Twist"]
    msg = T[TWIST](
        header=Header(stamp=Time(sec=0, nanosec=0), frame_id=frame),
        twist=Twist(linear=V3(x=0.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=wz_rad_s)),
    )
    return bytes(STORE.serialize_cdr(msg, TWIST))


class RosSystem:
    """sim + controller + `rollerctl ros`, a stand-in router, a project and a ROS session."""

    def __init__(self, tmp: Path) -> None:
        self.port = free_port()
        self.keys = Keys(f"test/ros{self.port}")
        router_port = free_port()
        self.router = zenoh.open(make_config(listen=[f"tcp/127.0.0.1:{router_port}"]))
        self.procs = Processes(self.port, tmp, prefix=self.keys.prefix)
        self.procs.__enter__()
        self.ros_log = open(tmp / "ros.log", "w")
        self.ros = subprocess.Popen(
            [sys.executable, "-m", "rollerctl.cli", "ros", "--prefix", self.keys.prefix,
             "--connect", f"tcp/127.0.0.1:{self.port}",
             "--ros-router", f"tcp/127.0.0.1:{router_port}"],
            stdout=self.ros_log, stderr=subprocess.STDOUT,
        )  # fmt: skip
        self.project = zenoh.open(make_config(connect=[f"tcp/127.0.0.1:{self.port}"]))
        self.ros_session = zenoh.open(make_config(connect=[f"tcp/127.0.0.1:{router_port}"]))
        try:
            wait_alive(self.project, self.keys, ["sim", "controller", "ros"], timeout_s=60.0)
            self.truth, self._s1 = subscribe_latest(self.project, self.keys.sim_object, ObjectState)
            self.status = LatestByKey(Status)
            self._s2 = self.project.declare_subscriber(self.keys.status_all, self.status)
            assert self.truth.wait(10.0) is not None, "no sim/object"
        except BaseException:
            self.close()  # no processes left behind when the system does not come up
            raise
        time.sleep(1.0)

    def tokens(self) -> list[dict[str, str]]:
        """The ROS graph as the ROS session sees it (one liveliness query)."""
        replies = self.ros_session.liveliness().get(f"@ros2_lv/{DOMAIN}/**", timeout=2.0)
        return [parse_token(str(r.ok.key_expr)) for r in replies if r.ok is not None]

    def ros_status(self) -> Status | None:
        """The latest status/ros."""
        entry = self.status.snapshot().get(self.keys.status("ros"))
        return None if entry is None else entry[0]

    def close(self) -> None:
        """Stop everything."""
        for session in (self.ros_session, self.project):
            session.close()
        if self.ros.poll() is None:
            self.ros.send_signal(signal.SIGTERM)
        try:
            self.ros.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.ros.kill()
        self.ros_log.close()
        self.procs.__exit__(None, None, None)
        self.router.close()


@pytest.fixture(scope="module")
def system(tmp_path_factory) -> Iterator[RosSystem]:
    s = RosSystem(tmp_path_factory.mktemp("ros"))
    try:
        yield s
    finally:
        s.close()


def test_graph_shows_the_node_its_publishers_and_subscriptions(system: RosSystem) -> None:
    """NN /rollerctl/roller_grasper; MP/MS tokens with design.md's fields, types and QoS."""
    tokens = system.tokens()
    nodes = [t for t in tokens if t["kind"] == "NN"]
    assert len(nodes) == 1 and (nodes[0]["ns"], nodes[0]["node"]) == (
        "%rollerctl",
        "roller_grasper",
    )
    session = nodes[0]["session"]
    assert 1 <= len(session) <= 32 and int(session, 16) > 0  # the zid in hex (Zenoh Display)
    endpoints = {(t["kind"], t["topic"]): t for t in tokens if t["kind"] in ("MP", "MS")}
    expected = {
        ("MP", "%joint_states"): "sensor_msgs/msg/JointState",
        ("MP", "%rollerctl%object_pose"): "geometry_msgs/msg/PoseStamped",
        ("MP", "%rollerctl%object_twist"): "geometry_msgs/msg/TwistStamped",
        ("MP", "%tf"): "tf2_msgs/msg/TFMessage",
        ("MP", "%diagnostics"): "diagnostic_msgs/msg/DiagnosticArray",
        ("MP", "%robot_description"): "std_msgs/msg/String",
        ("MS", "%rollerctl%cmd_twist"): "geometry_msgs/msg/TwistStamped",
        ("MS", "%rollerctl%cmd_mode"): "std_msgs/msg/String",
    }
    assert set(expected) <= set(endpoints)
    for (kind, topic), type_name in expected.items():
        token = endpoints[kind, topic]
        key = ros_key(topic.replace("%", "/"), type_name)
        assert token["type"] == key.split("/")[-2] and token["hash"] == key.split("/")[-1]
        assert token["session"] == session and token["node"] == "roller_grasper"
    assert endpoints["MP", "%robot_description"]["qos"] == ":1:,1:,:,:,,"  # transient local, 1
    assert endpoints["MP", "%joint_states"]["qos"] == "::,10:,:,:,,"


def test_joint_states_decode_to_nine_joints_with_attachments(system: RosSystem) -> None:
    """/joint_states: CDR of 9 named joints; attachments 33 bytes, sequence +1, time now."""
    samples = collect(system.ros_session, "/joint_states", "sensor_msgs/msg/JointState", 20, 5.0)
    assert len(samples) >= 10
    payload, att, received = samples[-1]
    msg = STORE.deserialize_cdr(payload, "sensor_msgs/msg/JointState")
    assert tuple(msg.name) == JOINT_NAMES and len(msg.position) == 9 and len(msg.effort) == 9
    assert abs(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec - received) < 1.0
    seqs = []
    for _, att, received in samples:
        assert att is not None and len(att) == 33
        seq, stamp_ns, gid_len = struct.unpack_from("<qqB", att)
        assert gid_len == 16 and abs(stamp_ns * 1e-9 - received) < 1.0
        seqs.append(seq)
    assert all(b - a == 1 for a, b in itertools.pairwise(seqs))  # reliable, in order
    gids = {att[17:] for _, att, _ in samples}
    assert len(gids) == 1


def test_a_ros_twist_turns_the_ball(system: RosSystem) -> None:
    """A TwistStamped (palm, w_z 0.5 rad/s) published as rmw_zenoh would turns the ball.

    The ROS side declares its own node and publisher tokens, sends CDR with attachments at
    50 Hz for 2.5 s; the ball's ground truth (sim/object) turns at 0.5 rad/s within 25 %
    over the last 2 s (the first 0.5 s lets the controller take up the command).
    """
    zid = str(system.ros_session.info.zid())
    node = f"@ros2_lv/{DOMAIN}/{zid}/0/0/NN/%/%/teleop"
    key = ros_key("/rollerctl/cmd_twist", TWIST)
    pub_token = f"@ros2_lv/{DOMAIN}/{zid}/0/1/MP/%/%/teleop/%rollerctl%cmd_twist/" + "/".join(
        [*key.split("/")[-2:], "::,10:,:,:,,"]
    )
    tokens = [system.ros_session.liveliness().declare_token(k) for k in (node, pub_token)]
    publisher = system.ros_session.declare_publisher(key)
    gid = bytes(range(16))
    payload = twist_cdr("palm", 0.5)
    try:
        start, seq, first = time.monotonic(), 0, None
        while time.monotonic() < start + 2.5:
            if first is None and time.monotonic() > start + 0.5:
                first = system.truth.get()
            seq += 1
            publisher.put(payload, attachment=attachment(seq, gid))
            time.sleep(0.02)
        last = system.truth.get()
    finally:
        publisher.undeclare()
        for token in tokens:
            token.undeclare()
    assert first is not None
    w = angular_rate(first, last, last.stamp - first.stamp)
    print(f"ROS twist w_z 0.5 rad/s -> achieved {w[2]:.3f} rad/s")
    assert w[2] == pytest.approx(0.5, rel=0.25)
    time.sleep(1.0)  # a status period
    status = system.ros_status()
    assert status is not None and status.counters["from_ros_cmd_twist"] >= seq * 0.9


def test_a_twist_in_another_frame_is_rejected_and_counted(system: RosSystem) -> None:
    """TwistStamped in 'world': not forwarded, counted as rejected_bad_frame in status/ros."""
    key = ros_key("/rollerctl/cmd_twist", TWIST)
    payload = twist_cdr("world", 0.5)
    for seq in range(1, 6):
        system.ros_session.put(key, payload, attachment=attachment(seq, bytes(16)))
        time.sleep(0.01)
    system.ros_session.put(key, b"\x00\x01\x00\x00\x01")  # truncated CDR
    time.sleep(1.2)
    status = system.ros_status()
    assert status is not None
    assert status.counters.get("rejected_bad_frame", 0) >= 5
    assert status.counters.get("rejected_bad_cdr", 0) >= 1
    assert system.ros.poll() is None


def test_object_pose_equals_the_controllers_estimate(system: RosSystem) -> None:
    """object_pose (palm) carries state/object's position and orientation, same stamp."""
    poses = Collector()
    sub = system.ros_session.declare_subscriber(
        ros_key("/rollerctl/object_pose", "geometry_msgs/msg/PoseStamped"), poses
    )
    states: list[ObjectState] = []

    def on_state(sample: zenoh.Sample) -> None:
        states.append(decode(ObjectState, sample.payload.to_bytes()))

    sub2 = system.project.declare_subscriber(system.keys.state_object, on_state)
    try:
        samples = poses.wait(10_000, 2.0)  # all that come in 2 s
    finally:
        sub.undeclare()
        sub2.undeclare()
    matched = 0
    for payload, _, _ in samples:
        msg = STORE.deserialize_cdr(payload, "geometry_msgs/msg/PoseStamped")
        assert msg.header.frame_id == "palm"
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        same = [o for o in states if abs(o.stamp - stamp) < 1e-6]
        if not same:
            continue
        p, q = msg.pose.position, msg.pose.orientation
        assert [p.x, p.y, p.z] == same[0].position
        assert [q.x, q.y, q.z, q.w] == same[0].orientation
        matched += 1
    print(f"object_pose: {len(samples)} in 2 s, {matched} matched to state/object")
    assert matched >= 3 and matched >= 0.8 * len(samples) - 5


def test_robot_description_reaches_a_late_subscriber(system: RosSystem) -> None:
    """/robot_description is transient local: a subscription declared now gets the URDF."""
    received = Collector()
    sub = zenoh.ext.declare_advanced_subscriber(
        system.ros_session,
        ros_key("/robot_description", "std_msgs/msg/String"),
        received,
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
    )
    try:
        samples = received.wait(1, 3.0)
    finally:
        sub.undeclare()
    assert samples, "no /robot_description from the publication cache"
    urdf = STORE.deserialize_cdr(samples[0][0], "std_msgs/msg/String").data
    assert '<robot name="' in urdf and '<link name="palm">' in urdf


def test_diagnostics_carry_every_component(system: RosSystem) -> None:
    """/diagnostics: DiagnosticStatus entries named sim, controller and ros, level OK/WARN."""
    diagnostics = "diagnostic_msgs/msg/DiagnosticArray"
    samples = collect(system.ros_session, "/diagnostics", diagnostics, 9, 5.0)
    names = set()
    for payload, _, _ in samples:
        for entry in STORE.deserialize_cdr(payload, "diagnostic_msgs/msg/DiagnosticArray").status:
            names.add(entry.name)
            assert entry.level in (0, 1, 2)
    assert {"sim", "controller", "ros"} <= names


def test_sigterm_withdraws_the_node_from_the_graph(system: RosSystem) -> None:
    """Last test of the module: SIGTERM -> exit 0 within 2 s, every @ros2_lv token gone."""
    assert system.ros_status() is not None and system.ros_status().state == "ok"
    system.ros.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    system.ros.wait(timeout=5.0)
    assert system.ros.returncode == 0 and time.monotonic() - t0 < 2.0
    time.sleep(0.3)
    assert [t for t in system.tokens() if t["node"] == "roller_grasper"] == []
