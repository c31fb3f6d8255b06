"""`rollerctl sim` as a real process over Zenoh on loopback (free port, multicast off)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rollerctl.messages import JointCommand, JointState, ObjectState, Status
from rollerctl.params import JOINT_NAMES
from rollerctl.transport import (
    Keys,
    MessagePublisher,
    alive_components,
    make_config,
    open_session,
    subscribe_latest,
    wait_alive,
)

REPO = Path(__file__).resolve().parent.parent
ROLLERS = ["roller_1", "roller_2", "roller_3"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for(predicate, timeout_s: float, poll_s: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())


@pytest.mark.integration
def test_sim_process_publishes_obeys_commands_and_stops_on_sigterm(tmp_path: Path) -> None:
    """The sim publishes state and ground truth, spins/stops rollers, and exits on SIGTERM."""
    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    prefix = f"test/sim{port}"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    log = (tmp_path / "sim.log").open("wb")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rollerctl.cli",
            "sim",
            "--speed",
            "1.5",
            "--listen",
            endpoint,
            "--prefix",
            prefix,
            "--snapshot",
            str(tmp_path / "frames"),
            "--snapshot-period",
            "0.2",
        ],
        cwd=REPO,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    keys = Keys(prefix)
    session = open_session(make_config(connect=[endpoint]))
    try:
        wait_alive(session, keys, ["sim"], timeout_s=30.0)
        joints, _ = subscribe_latest(session, keys.state_joints, JointState)
        truth, _ = subscribe_latest(session, keys.sim_object, ObjectState)
        status, _ = subscribe_latest(session, keys.status("sim"), Status)
        assert joints.wait(5.0) is not None and truth.wait(5.0) is not None
        n_joints, n_truth, t0 = joints.received, truth.received, time.monotonic()
        time.sleep(1.0)
        elapsed = time.monotonic() - t0
        # Generous sanity bounds (the sim targets 500 Hz and 200 Hz).
        assert (joints.received - n_joints) / elapsed > 100.0
        assert (truth.received - n_truth) / elapsed > 50.0
        state = joints.get()
        assert state is not None and state.name == list(JOINT_NAMES)
        ball = truth.get()
        assert ball is not None and ball.source == "sim"
        assert 0.05 < ball.position[2] < 0.15  # held in the hand, not on the palm
        assert status.wait(2.0) is not None and status.get().detail == "ready"

        # Spin the rollers with a fresh stream of complete commands (the other joints held
        # where they are, the proximals at the sim's squeeze): the ball turns about Z.
        command = JointCommand(
            name=state.name,
            position=state.position,
            velocity=[4.0 if n in ROLLERS else 0.0 for n in state.name],
            effort=[0.3 if n.startswith("proximal") else 0.0 for n in state.name],
        )
        commands = MessagePublisher(session, keys.cmd_joints)
        deadline = time.monotonic() + 0.8
        while time.monotonic() < deadline:
            commands.put(command)
            time.sleep(0.02)
        spinning = dict(zip(joints.get().name, joints.get().velocity, strict=True))
        assert all(spinning[r] > 3.0 for r in ROLLERS)
        assert truth.get().angular[2] < -1.0  # the sign the contact geometry gives
        # Malformed payload: dropped and counted, the sim keeps running.
        session.put(keys.cmd_joints, b"{not json")
        # Commands stop: within the 0.1 s watchdog (+ margin) the rollers stop.

        def stopped() -> bool:
            v = dict(zip(joints.get().name, joints.get().velocity, strict=True))
            return all(abs(v[r]) < 0.1 for r in ROLLERS)

        assert _wait_for(stopped, 1.0)
        assert _wait_for(lambda: status.get().counters.get("rejected_malformed_json", 0) >= 1, 2.0)
        assert _wait_for(lambda: status.get().counters["holding"] == 1.0, 2.0)
        assert 0.05 < truth.get().position[2] < 0.15  # still held

        # SIGTERM: orderly exit within 2 s, liveliness token gone.
        t_term = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=2.0) == 0
        assert time.monotonic() - t_term < 2.0
        assert _wait_for(lambda: "sim" not in alive_components(session, keys, 0.3), 2.0)
        assert any((tmp_path / "frames").glob("frame_*.png"))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        session.close()
        log.close()


def test_gui_without_a_display_is_a_clear_error() -> None:
    """`rollerctl sim --gui` with no display: exit 2 and a message (PyBullet would exit 1)."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(REPO)
    proc = subprocess.run(
        [sys.executable, "-m", "rollerctl.cli", "sim", "--gui"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    assert "--gui needs a display" in proc.stderr


def test_a_flung_ball_is_counted_not_fatal() -> None:
    """Ground truth beyond the protocol's bounds (20 m/s): not published, counted, degraded."""
    import pybullet
    from rollerctl.sim.process import SimLoop, build_parser
    from rollerctl.sim.scene import ObjectSpec, Scene

    from rollerctl.transport import MessagePublisher

    scene = Scene(ObjectSpec.sphere())
    key = f"test/flung{_free_port()}/sim/object"
    with open_session(make_config()) as session:
        truth, _sub = subscribe_latest(session, key, ObjectState)
        pub = MessagePublisher(session, key)
        try:
            loop = SimLoop(scene, build_parser().parse_args([]))
            loop._publish(pub, loop.object_state, "sim_object")
            assert truth.wait(5.0) is not None and loop.status().state == "ok"
            pybullet.resetBaseVelocity(scene.object, [20.0, 0, 0], physicsClientId=scene.client)
            loop._publish(pub, loop.object_state, "sim_object")  # no exception: the sim goes on
            time.sleep(0.2)
            assert truth.received == 1
            status = loop.status()
            assert status.counters["unpublishable_sim_object"] == 1.0
            assert status.state == "degraded"
        finally:
            scene.close()
