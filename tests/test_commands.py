"""CLI commands as real subprocesses over Zenoh on loopback."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import zenoh
from conftest import ZenohHub

from rollerctl.commands import mode as mode_command
from rollerctl.commands import twist as twist_command
from rollerctl.messages import JointState, ModeCommand, ObjectState, Status, Twist, decode
from rollerctl.params import JOINT_NAMES
from rollerctl.transport import Keys, MessagePublisher, subscribe_latest

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 20.0  # generous bound for a subprocess to start, run and exit


def rollerctl(*argv: str) -> subprocess.CompletedProcess[str]:
    """Run ``rollerctl ARGV`` in a fresh interpreter; capture its output."""
    return subprocess.run(
        [sys.executable, "-m", "rollerctl.cli", *argv],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        check=False,
    )


def test_mode_process_delivers_to_subscriber(zenoh_hub: ZenohHub) -> None:
    """`rollerctl mode VVH --no-wait` publishes ModeCommand(VVH) on cmd/mode and exits 0."""
    latest, _sub = subscribe_latest(zenoh_hub.session, Keys().cmd_mode, ModeCommand)
    result = rollerctl("mode", "VVH", "--no-wait", *zenoh_hub.args())
    assert result.returncode == 0, result.stderr
    assert latest.wait(5.0) == ModeCommand(mode="VVH")


def test_mode_rejects_unknown_mode_before_sending(
    zenoh_hub: ZenohHub, capsys: pytest.CaptureFixture[str]
) -> None:
    """An unknown mode exits 2 listing the valid ones; nothing is published."""
    latest, _sub = subscribe_latest(zenoh_hub.session, Keys().cmd_mode, ModeCommand)
    assert mode_command.main(["VVZ", *zenoh_hub.args()]) == 2
    err = capsys.readouterr().err
    assert "unknown_mode" in err and "VVV" in err and "HHx" in err
    assert latest.received == 0 and latest.rejected == 0


def test_mode_without_subscriber_exits_1(
    zenoh_hub: ZenohHub, capsys: pytest.CaptureFixture[str]
) -> None:
    """With nothing subscribed to cmd/mode, `mode` exits 1 and says what to start."""
    assert mode_command.main(["VVV", "--timeout", "0.3", *zenoh_hub.args()]) == 1
    assert "nothing subscribes" in capsys.readouterr().err


def test_twist_process_streams_then_stops(zenoh_hub: ZenohHub) -> None:
    """`rollerctl twist` streams the twist at the rate to a live controller, then zeros."""
    keys = Keys()
    received: list[Twist] = []
    lock = threading.Lock()

    def on_twist(sample: zenoh.Sample) -> None:
        with lock:
            received.append(decode(Twist, sample.payload.to_bytes()))

    zenoh_hub.session.declare_subscriber(keys.cmd_twist, on_twist)
    token = zenoh_hub.session.liveliness().declare_token(keys.alive("controller"))
    try:
        result = rollerctl(
            "twist",
            "--linear",
            "0.01",
            "0",
            "0",
            "--angular",
            "0",
            "0",
            "0.5",
            "--duration",
            "0.5",
            "--rate",
            "20",
            *zenoh_hub.args(),
        )
    finally:
        token.undeclare()
    assert result.returncode == 0, result.stderr
    assert "at 20 Hz for 0.5 s" in result.stderr  # what it is doing, while it does it
    with lock:
        twists = list(received)
    moving = [t for t in twists if any(t.linear) or any(t.angular)]
    assert 5 <= len(moving) <= 12  # 0.5 s at 20 Hz = 10, generous bounds
    assert all(t.linear == [0.01, 0.0, 0.0] and t.angular == [0.0, 0.0, 0.5] for t in moving)
    assert twists[-1] == Twist(linear=[0.0] * 3, angular=[0.0] * 3, stamp=twists[-1].stamp)
    stamps = [t.stamp for t in twists]
    assert stamps == sorted(stamps)


def test_twist_without_controller_exits_1_with_hint(zenoh_hub: ZenohHub) -> None:
    """With no controller alive, `rollerctl twist` exits 1, explains, and sends nothing."""
    latest, _sub = subscribe_latest(zenoh_hub.session, Keys().cmd_twist, Twist)
    result = rollerctl("twist", "--duration", "1", "--wait", "0.3", *zenoh_hub.args())
    assert result.returncode == 1
    assert "no controller is alive" in result.stderr
    assert "same connection flags" in result.stderr
    assert latest.received == 0


def test_twist_rejects_absurd_twist_locally(capsys: pytest.CaptureFixture[str]) -> None:
    """An out-of-bounds twist exits 2 before any session is opened."""
    assert twist_command.main(["--linear", "5", "0", "0", "--duration", "1"]) == 2
    assert "out_of_range" in capsys.readouterr().err


def test_commands_refuse_non_loopback_endpoints(capsys: pytest.CaptureFixture[str]) -> None:
    """--connect to a non-loopback address is refused with exit 2."""
    any_interface = "tcp/" + ".".join(["0"] * 4) + ":7447"  # must be refused
    assert mode_command.main(["VVV", "--connect", any_interface]) == 2
    assert "not loopback" in capsys.readouterr().err


def test_monitor_once_shows_joints_status_and_object(zenoh_hub: ZenohHub) -> None:
    """`rollerctl monitor --once` prints the joints, the alive components and their status."""
    keys = Keys()
    stop = threading.Event()
    token = zenoh_hub.session.liveliness().declare_token(keys.alive("sim"))
    joints = MessagePublisher(zenoh_hub.session, keys.state_joints)
    status = MessagePublisher(zenoh_hub.session, keys.status("sim"))
    obj = MessagePublisher(zenoh_hub.session, keys.sim_object)
    position_rad = [math.radians(12.5)] + [0.0] * 8

    def publish() -> None:
        while not stop.wait(0.05):
            joints.put(
                JointState(
                    name=list(JOINT_NAMES),
                    position=position_rad,
                    velocity=[0.0] * 9,
                    effort=[0.0] * 9,
                )
            )
            status.put(
                Status(
                    component="sim", state="degraded", detail="[slow] tick", counters={"steps": 42}
                )
            )
            obj.put(
                ObjectState(
                    position=[0.0, 0.0, 0.123],
                    orientation=[0.0, 0.0, 0.0, 1.0],
                    linear=[0.0] * 3,
                    angular=[0.0] * 3,
                    source="sim",
                )
            )

    thread = threading.Thread(target=publish, daemon=True)
    thread.start()
    try:
        result = rollerctl("monitor", "--once", "--wait", "1.0", *zenoh_hub.args())
    finally:
        stop.set()
        thread.join()
        token.undeclare()
    assert result.returncode == 0, result.stderr
    out = result.stdout
    proximal_row = next(line for line in out.splitlines() if "proximal_1" in line)
    assert "12.5" in proximal_row
    sim_row = next(line for line in out.splitlines() if "│ sim " in line and "yes" in line)
    assert "degraded" in sim_row and "[slow] tick" in sim_row and "steps=42" in sim_row
    assert "+123.0" in out  # object z in mm


def test_twist_interrupted_still_sends_zero(zenoh_hub: ZenohHub) -> None:
    """SIGINT during `rollerctl twist` ends the stream early with a zero twist, exit 0."""
    keys = Keys()
    latest, _sub = subscribe_latest(zenoh_hub.session, keys.cmd_twist, Twist)
    token = zenoh_hub.session.liveliness().declare_token(keys.alive("controller"))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rollerctl.cli",
            "twist",
            "--angular",
            "0",
            "0",
            "1",
            "--duration",
            "60",
            *zenoh_hub.args(),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert latest.wait(TIMEOUT_S) is not None
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=TIMEOUT_S)
    finally:
        token.undeclare()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    last = latest.get()
    assert last is not None and last.angular == [0.0, 0.0, 0.0]
    assert latest.received < 100  # stopped long before the 60 s duration (20 Hz)
