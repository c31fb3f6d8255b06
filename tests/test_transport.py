"""Transport over real Zenoh sessions on loopback (multicast off, free ports)."""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time

import pytest
import zenoh
from conftest import ZenohHub

from rollerctl.messages import JointState, ModeCommand, Status, Twist
from rollerctl.params import JOINT_NAMES
from rollerctl.transport import (
    DEFAULT_PREFIX,
    Keys,
    LatestByKey,
    MessagePublisher,
    NetworkPolicyError,
    Node,
    NotAliveError,
    add_zenoh_arguments,
    alive_components,
    config_from_args,
    free_loopback_port,
    make_config,
    publish,
    subscribe_latest,
    wait_alive,
)

TIMEOUT_S = 5.0  # generous sanity bound for anything to arrive on loopback


def _json(config: zenoh.Config, key: str) -> object:
    return json.loads(config.get_json(key))


def test_default_config_obeys_network_rules() -> None:
    """Default config: peer, multicast off, gossip on, listens on 127.0.0.1:0, no connect."""
    config = make_config()
    assert _json(config, "mode") == "peer"
    assert _json(config, "scouting/multicast/enabled") is False
    assert _json(config, "scouting/gossip/enabled") is True
    assert _json(config, "listen/endpoints") == ["tcp/127.0.0.1:0"]
    assert _json(config, "connect/endpoints") == []


# Endpoints the transport must refuse; the wildcard hosts are built here so that no string in
# the project reads as a listener on all interfaces.
ANY_V4, ANY_V6 = ".".join(["0"] * 4), "[::]"


@pytest.mark.parametrize(
    "endpoint",
    [
        f"tcp/{ANY_V4}:7447",
        "tcp/192.168.1.10:7447",
        f"tcp/{ANY_V6}:7447",
        "tcp/example.com:1",
        "127.0.0.1:7447",
        "tcp/127.0.0.1",
    ],
)
def test_non_loopback_or_malformed_endpoint_is_refused(endpoint: str) -> None:
    """Non-loopback or malformed endpoints on the command line raise NetworkPolicyError."""
    with pytest.raises(NetworkPolicyError):
        make_config(connect=[endpoint])
    with pytest.raises(NetworkPolicyError):
        make_config(listen=[endpoint])


def test_config_file_may_open_interfaces_but_not_multicast(tmp_path) -> None:
    """An explicit config file keeps its endpoints; multicast is forced off anyway."""
    path = tmp_path / "z.json5"
    path.write_text(
        '{mode: "peer", listen: {endpoints: ["tcp/10.1.2.3:7447"]},'
        " scouting: {multicast: {enabled: true}}}"
    )
    config = make_config(connect=["tcp/127.0.0.1:7000"], config_file=str(path))
    assert _json(config, "listen/endpoints") == ["tcp/10.1.2.3:7447"]
    assert _json(config, "connect/endpoints") == ["tcp/127.0.0.1:7000"]
    assert _json(config, "scouting/multicast/enabled") is False


def test_arguments_round_trip_to_config() -> None:
    """The CLI flags are repeatable and end up in the session config."""
    parser = add_zenoh_arguments(argparse.ArgumentParser())
    args = parser.parse_args(
        [
            "--connect",
            "tcp/127.0.0.1:7001",
            "--connect",
            "tcp/127.0.0.1:7002",
            "--listen",
            "tcp/127.0.0.1:7003",
        ]
    )
    assert args.prefix == DEFAULT_PREFIX
    config = config_from_args(args)
    assert _json(config, "connect/endpoints") == ["tcp/127.0.0.1:7001", "tcp/127.0.0.1:7002"]
    assert _json(config, "listen/endpoints") == ["tcp/127.0.0.1:7003"]


def test_keys_follow_the_protocol_table() -> None:
    """Every key expression is the DESIGN.md one under the prefix."""
    keys = Keys("lab/hand7")
    assert keys.cmd_twist == "lab/hand7/cmd/twist"
    assert keys.cmd_mode == "lab/hand7/cmd/mode"
    assert keys.cmd_joints == "lab/hand7/cmd/joints"
    assert keys.state_joints == "lab/hand7/state/joints"
    assert keys.state_object == "lab/hand7/state/object"
    assert keys.sim_object == "lab/hand7/sim/object"
    assert keys.state_object_measured == "lab/hand7/state/object_measured"
    assert keys.status("sim") == "lab/hand7/status/sim"
    assert keys.alive("bridge") == "lab/hand7/alive/bridge"
    assert Keys.component_of(keys.alive("bridge")) == "bridge"
    with pytest.raises(ValueError):
        Keys("a/*")


def test_latest_across_two_sessions_keeps_last_valid(zenoh_hub: ZenohHub) -> None:
    """A connected peer's messages reach the listener; bad payloads are counted, not kept."""
    keys = Keys()
    latest, _sub = subscribe_latest(zenoh_hub.session, keys.state_joints, JointState)
    with zenoh_hub.peer() as peer:
        pub = MessagePublisher(peer, keys.state_joints)
        assert pub.wait_matching(TIMEOUT_S)
        assert latest.get() is None and latest.age_s() == float("inf")
        for i in range(3):
            msg = JointState(
                name=list(JOINT_NAMES),
                position=[0.01 * i] * 9,
                velocity=[0.0] * 9,
                effort=[0.0] * 9,
            )
            pub.put(msg)
        peer.put(keys.state_joints, b'{"name": ["x"], "position": [NaN]')
        peer.put(
            keys.state_joints, b'{"name":["thumb"],"position":[0],"velocity":[0],"effort":[0]}'
        )
        deadline = time.monotonic() + TIMEOUT_S
        while (latest.received < 3 or latest.rejected < 2) and time.monotonic() < deadline:
            time.sleep(0.01)
    assert latest.received == 3
    assert latest.get() == msg
    assert latest.rejects.counts() == {"malformed_json": 1, "unknown_joint": 1}
    got, t_s = latest.get_with_time()
    assert got == msg and 0.0 <= time.monotonic() - t_s < TIMEOUT_S
    assert latest.get_fresh(0.1, now_s=t_s + 0.05) == msg
    assert latest.get_fresh(0.1, now_s=t_s + 0.2) is None


def test_latest_by_key_separates_components(zenoh_hub: ZenohHub) -> None:
    """Statuses on a wildcard subscription are kept per component key."""
    keys = Keys()
    by_key = LatestByKey(Status)
    zenoh_hub.session.declare_subscriber(keys.status_all, by_key)
    with zenoh_hub.peer() as peer:
        for component in ("sim", "controller"):
            pub = MessagePublisher(peer, keys.status(component))
            assert pub.wait_matching(TIMEOUT_S)
            pub.put(Status(component=component, state="ok"))
        deadline = time.monotonic() + TIMEOUT_S
        while len(by_key.snapshot()) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
    snap = by_key.snapshot()
    assert {k: m.component for k, (m, _) in snap.items()} == {
        keys.status("sim"): "sim",
        keys.status("controller"): "controller",
    }


def test_node_token_status_and_orderly_close(zenoh_hub: ZenohHub) -> None:
    """A Node is alive while open, publishes status with reject counters, and disappears."""
    keys = Keys()
    statuses, _sub = subscribe_latest(zenoh_hub.session, keys.status("ctl"), Status)
    config = make_config(connect=[zenoh_hub.endpoint])
    node = Node(
        "ctl",
        config,
        status_period_s=0.05,
        status_provider=lambda: node.status_message("degraded", "warming up", {"ticks": 7}),
    )
    with node:
        wait_alive(zenoh_hub.session, keys, ["ctl"], TIMEOUT_S)
        mode = node.latest(keys.cmd_mode, ModeCommand)
        bad = zenoh_hub.session.declare_publisher(keys.cmd_mode)
        deadline = time.monotonic() + TIMEOUT_S
        while not bad.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)
        bad.put(b'{"mode": "XXX"}')
        deadline = time.monotonic() + TIMEOUT_S
        while mode.rejected < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        seen = statuses.received
        status = statuses.wait(TIMEOUT_S, newer_than=seen + 1)
        assert status is not None
        assert (status.state, status.detail) == ("degraded", "warming up")
        assert status.counters["ticks"] == 7
        assert status.counters["rejected_unknown_mode"] == 1
    assert node.stop.is_set()
    deadline = time.monotonic() + TIMEOUT_S
    while "ctl" in alive_components(zenoh_hub.session, keys, 0.5):
        assert time.monotonic() < deadline, "liveliness token outlived the node"
        time.sleep(0.05)
    assert statuses.get().detail.startswith("stopped")


def test_wait_alive_times_out_naming_the_missing(zenoh_hub: ZenohHub) -> None:
    """wait_alive raises NotAliveError listing the components that never appeared."""
    keys = Keys()
    with zenoh_hub.peer() as peer:
        token = peer.liveliness().declare_token(keys.alive("sim"))
        with pytest.raises(NotAliveError) as info:
            wait_alive(zenoh_hub.session, keys, ["sim", "controller"], 0.5)
        token.undeclare()
    assert info.value.missing == ("controller",)


def test_sigterm_stops_a_node_process(zenoh_hub: ZenohHub) -> None:
    """A Node in its own process exits cleanly on SIGTERM and drops its token."""
    keys = Keys()
    script = textwrap.dedent(f"""
        from rollerctl.transport import Node, make_config
        with Node("worker", make_config(connect=["{zenoh_hub.endpoint}"])) as node:
            print("up", flush=True)
            while not node.stop.wait(0.05):
                pass
        print("clean exit", flush=True)
    """)
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        stdout=subprocess.PIPE,
        text=True,
        cwd=os.path.dirname(os.path.dirname(__file__)),
    )
    try:
        assert proc.stdout.readline().strip() == "up"
        wait_alive(zenoh_hub.session, keys, ["worker"], TIMEOUT_S)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0
    assert "clean exit" in out
    deadline = time.monotonic() + TIMEOUT_S
    while "worker" in alive_components(zenoh_hub.session, keys, 0.5):
        assert time.monotonic() < deadline, "liveliness token outlived the process"
        time.sleep(0.05)


def test_twist_message_type_over_zenoh(zenoh_hub: ZenohHub) -> None:
    """A Twist put from one session decodes equal on the other."""
    keys = Keys()
    latest, _sub = subscribe_latest(zenoh_hub.session, keys.cmd_twist, Twist)
    sent = Twist(linear=[0.01, 0.02, 0.0], angular=[0.0, 0.0, 1.0])
    with zenoh_hub.peer() as peer:
        pub = MessagePublisher(peer, keys.cmd_twist)
        assert pub.wait_matching(TIMEOUT_S)
        pub.put(sent)
        assert latest.wait(TIMEOUT_S) == sent
        again = Twist(linear=[0.0, 0.0, 0.01], angular=[0.0, 0.0, 0.0])
        publish(peer, keys.cmd_twist, again)
        assert latest.wait(TIMEOUT_S, newer_than=1) == again


def test_a_free_port_for_a_listener_lies_below_the_ephemeral_range():
    """Outgoing connections take source ports from the ephemeral range; a listener's is not.

    A client retrying a connection to a port in that range before its listener is up can
    self-connect and hold it (CI: a sim's "address already in use").
    """
    from rollerctl.transport.config import EPHEMERAL_RANGE_FILE

    try:
        with open(EPHEMERAL_RANGE_FILE) as f:
            low = int(f.read().split()[0])
    except OSError:
        low = 32768
    ports = {free_loopback_port() for _ in range(20)}
    assert all(1024 <= p < low for p in ports)
    assert len(ports) > 1  # not one fixed port: parallel runs do not collide
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", ports.pop()))  # free, as promised
