"""`rollerctl record` on a running sim + controller (real processes, loopback): MCAP read back.

The file is read with ``mcap`` and decoded with ``mcap-ros2-support`` from the schemas the
file carries (not with the rosbags type store that wrote it), as Foxglove would read it.
"""

from __future__ import annotations

import collections
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from rollerctl.commands.demo import Processes, free_port
from rollerctl.messages import ObjectState
from rollerctl.transport import Keys, MessagePublisher, make_config, wait_alive

pytestmark = pytest.mark.integration


class System:
    """sim + controller, and a session on their network."""

    def __init__(self, tmp: Path) -> None:
        self.port = free_port()
        self.keys = Keys(f"test/rec{self.port}")
        self.procs = Processes(self.port, tmp, prefix=self.keys.prefix)
        self.procs.__enter__()
        self.session = zenoh.open(make_config(connect=[f"tcp/127.0.0.1:{self.port}"]))
        try:
            wait_alive(self.session, self.keys, ["sim", "controller"], timeout_s=60.0)
        except BaseException:
            self.close()  # no processes left behind when the system does not come up
            raise

    def recorder(self, out: Path, *extra: str) -> subprocess.Popen:
        """Start `rollerctl record`; return once its progress line shows it subscribed."""
        proc = subprocess.Popen(
            [sys.executable, "-m", "rollerctl.cli", "record", "--out", str(out),
             "--connect", f"tcp/127.0.0.1:{self.port}", "--prefix", self.keys.prefix, *extra],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        seen = ""
        assert proc.stderr is not None
        while "recording" not in seen and proc.poll() is None:
            seen += proc.stderr.read(1)
        time.sleep(0.5)  # the subscription reaches the publishers
        return proc

    def close(self) -> None:
        """Stop everything."""
        self.session.close()
        self.procs.__exit__(None, None, None)


@pytest.fixture(scope="module")
def system(tmp_path_factory) -> Iterator[System]:
    s = System(tmp_path_factory.mktemp("rec"))
    try:
        yield s
    finally:
        s.close()


def read_back(path: Path) -> tuple[collections.Counter, dict[str, list]]:
    """Messages per topic, and the decoded messages of each topic."""
    counts: collections.Counter = collections.Counter()
    decoded: dict[str, list] = collections.defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for _, channel, _, msg in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            decoded[channel.topic].append(msg)
    return counts, decoded


def test_a_recorded_run_reads_back_with_counts_and_the_published_poses(
    system: System, tmp_path: Path
) -> None:
    """2.5 s: every topic present; 20 published poses decode equal; an unknown key kept."""
    out = tmp_path / "run.mcap"
    proc = system.recorder(out, "--duration", "2.5")
    pub = MessagePublisher(system.session, system.keys.state_object_measured)
    published = []
    for k in range(20):
        obj = ObjectState(
            position=[0.001 * k, -0.002, 0.07],
            orientation=[0.0, 0.0, 0.6, 0.8],
            linear=[0.0, 0.0, 0.0],
            angular=[0.0, 0.0, 0.01 * k],
            source="mocap",
        )
        pub.put(obj)
        published.append(obj)
        time.sleep(0.01)
    system.session.put(f"{system.keys.prefix}/test/unknown", b'{"hello": 1}')
    stdout, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, stdout
    counts, decoded = read_back(out)
    print(dict(counts))
    # the streams' rates fall on a loaded machine: present, and equal where they must be
    for topic in ("/joint_states", "/rollerctl/cmd_joints", "/rollerctl/object_pose",
                  "/rollerctl/sim/object_pose", "/diagnostics"):  # fmt: skip
        assert counts[topic] >= 2, topic
    assert counts["/rollerctl/object_twist"] == counts["/tf"] == counts["/rollerctl/object_pose"]
    assert counts["/robot_description"] == 1
    with open(out, "rb") as f:
        channels = make_reader(f).get_summary().channels.values()
    qos = {c.topic: c.metadata["offered_qos_profiles"] for c in channels}
    assert "durability: 1" in qos["/robot_description"]  # transient local, for late joiners
    assert "depth: 100" in qos["/tf"] and "durability: 2" in qos["/joint_states"]
    assert counts["/rollerctl/object_measured/pose"] == 20
    for obj, msg in zip(published, decoded["/rollerctl/object_measured/pose"], strict=True):
        assert msg.header.frame_id == "palm"
        p, q = msg.pose.position, msg.pose.orientation
        assert [p.x, p.y, p.z] == obj.position and [q.x, q.y, q.z, q.w] == obj.orientation
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        assert stamp == pytest.approx(obj.stamp, abs=1e-6)
    assert [m.data for m in decoded["/rollerctl/test/unknown"]] == ['{"hello": 1}']
    joints = decoded["/joint_states"][-1]
    assert len(joints.name) == 9 and len(joints.position) == 9


def test_ctrl_c_stops_the_recording_with_the_file_finished(system: System, tmp_path: Path) -> None:
    """SIGINT: exit 0 within 3 s; the file has its summary (finished) and reads back."""
    out = tmp_path / "stopped.mcap"
    proc = system.recorder(out)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    proc.communicate(timeout=10)
    assert proc.returncode == 0 and time.monotonic() - t0 < 3.0
    with open(out, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    counts, _ = read_back(out)
    assert summary.statistics.message_count == sum(counts.values()) > 10
    assert counts["/joint_states"] >= 2
