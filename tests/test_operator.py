"""The operator's commands against a real sim and controller: `teleop` through a pty, `mode`.

Each test gets a fresh sim and controller (real processes, a free loopback port): teleop in
VVV, the acknowledged switch VVV -> HHx.
"""

from __future__ import annotations

import math
import os
import pty
import select
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import find_free_port

from rollerctl.commands.demo import Processes
from rollerctl.commands.teleop import HeldAxes, Speeds, spacemouse_axes
from rollerctl.controller_status import parse
from rollerctl.messages import ObjectState, Status
from rollerctl.transport import Keys, Latest, make_config, open_session, wait_alive

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[1]
KEY_REPEAT_S = 0.04  # a terminal's autorepeat interval (25 Hz)
KEY_DELAY_S = 0.5  # a terminal's delay before autorepeat starts
MODE_HHX = [sys.executable, "-m", "rollerctl", "mode", "HHx"]


class Hand:
    """Sim + controller processes and a session that watches them."""

    def __init__(self, tmp: Path) -> None:
        self.port = find_free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.keys = Keys(f"test/op{self.port}")
        self.procs = Processes(self.port, tmp, prefix=self.keys.prefix)
        self.procs.__enter__()
        self.session = open_session(make_config(connect=[self.endpoint]))
        self.truth = Latest(ObjectState)
        self.status = Latest(Status)
        self._subs = [
            self.session.declare_subscriber(self.keys.sim_object, self.truth),
            self.session.declare_subscriber(self.keys.status("controller"), self.status),
        ]
        try:
            wait_alive(self.session, self.keys, ["sim", "controller"], timeout_s=60.0)
            assert self.truth.wait(10.0) is not None
        except BaseException:
            self.close()  # no process outlives a failed start
            raise

    def flags(self) -> list[str]:
        """Connection flags of a command that joins this hand."""
        return ["--connect", self.endpoint, "--prefix", self.keys.prefix]

    def close(self) -> None:
        """Stop everything."""
        for sub in self._subs:
            sub.undeclare()
        self.session.close()
        self.procs.__exit__(None, None, None)


@pytest.fixture
def hand(tmp_path_factory) -> Iterator[Hand]:
    """A fresh hand per test (teleop may leave the grasp where the next test cannot start)."""
    system = Hand(tmp_path_factory.mktemp("operator"))
    try:
        yield system
    finally:
        system.close()


def _yaw_rad(obj: ObjectState) -> float:
    qx, qy, qz, qw = obj.orientation
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _stale_ticks(hand: Hand) -> float:
    status = hand.status.get()
    assert status is not None
    return status.counters["stale_twist_ticks"]


def _hold(master: int, key: str, duration_s: float, hand: Hand) -> float:
    """Type ``key`` as a terminal does while it is held: one, a pause, then repeats.

    Returns:
        The controller's stale-twist ticks while the key was held: between the first
        status generated after the pause and the last one generated before the release.
    """
    end = time.monotonic() + duration_s
    os.write(master, key.encode())
    time.sleep(KEY_DELAY_S)
    seen, first = hand.status.received, None
    while time.monotonic() < end:
        os.write(master, key.encode())
        time.sleep(KEY_REPEAT_S)
        if first is None and hand.status.received > seen:
            first = _stale_ticks(hand)
    assert first is not None, "no status/controller while the key was held"
    return _stale_ticks(hand) - first


class Screen:
    """Reads what the program writes to the terminal, as a terminal does (never full)."""

    def __init__(self, master: int) -> None:
        self.master = master
        self.text = ""
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            try:
                ready, _, _ = select.select([self.master], [], [], 0.05)
                data = os.read(self.master, 4096) if ready else b""
            except OSError:
                return  # closed
            with self._lock:
                self.text += data.decode(errors="ignore")

    def wait_for(self, text: str, timeout_s: float) -> bool:
        """Whether ``text`` appeared on the screen within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if text in self.text:
                    return True
            time.sleep(0.05)
        return False


def test_held_key_stays_active_through_the_repeat_delay_and_stops_after_release() -> None:
    held = HeldAxes(repeat_delay_s=0.6, repeat_hold_s=0.15)
    held.press("o", 0.0)
    assert held.active(0.55)[5] == 1.0  # the repeats start ~0.5 s after the first press
    held.press("o", 0.5)
    assert held.active(0.6)[5] == 1.0 and held.active(0.66)[5] == 0.0  # released after 0.5
    held.press("s", 1.0)
    assert held.active(1.1) == [0.0, -1.0, 0.0, 0.0, 0.0, 0.0]
    held.clear()
    assert held.active(1.1) == [0.0] * 6
    speeds = Speeds(0.01, 0.5)
    speeds.step(1.5)
    assert speeds.twist([1, 0, 0, 0, 0, -1]) == pytest.approx([0.015, 0, 0, 0, 0, -0.75])
    assert spacemouse_axes([0.02, 1.3, -0.5, 0.0, 0.0, 0.2]) == [0.0, 1.0, -0.5, 0.0, 0.0, 0.2]


@pytest.mark.parametrize(
    ("extra", "qp"),
    [
        ("solved", "solved"),
        ("solved; limited: T_Y 40 % (joint limit)", "solved"),
        (
            "fault: finger 2 lost the object (press 0.00°)",
            "fault: finger 2 lost the object (press 0.00°)",
        ),
    ],
)
def test_controller_status_is_read_with_or_without_further_parts(extra: str, qp: str) -> None:
    detail = f"running; mode VVV; goal HHx; qp {extra}"
    st = parse(Status(component="controller", state="ok", detail=detail, counters={}))
    assert st is not None and (st.loop, st.active, st.goal, st.qp) == ("running", "VVV", "HHx", qp)
    assert not st.reached("HHx") and st.reached("VVV") is False


def test_teleop_keys_in_a_pty_turn_and_move_the_ball(hand: Hand) -> None:
    """Keys typed into a terminal: o turns +R_Z, w moves +T_Y, space stops, q quits."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "rollerctl", "teleop", *hand.flags()],
        cwd=ROOT,
        stdin=slave,
        stdout=slave,
        stderr=slave,
        close_fds=True,
    )
    os.close(slave)
    screen = Screen(master)
    try:
        assert screen.wait_for("controller: VVV", 20.0), screen.text
        yaw0 = _yaw_rad(hand.truth.get())
        stale = _hold(master, "o", 2.0, hand)
        time.sleep(0.4)  # released: stops within REPEAT_HOLD_S + the watchdog
        yaw1 = _yaw_rad(hand.truth.get())
        time.sleep(0.6)
        yaw2 = _yaw_rad(hand.truth.get())
        assert 0.6 < yaw1 - yaw0 < 1.3, (yaw0, yaw1)  # 2 s (+ <= 0.15 s) at 0.5 rad/s
        assert abs(yaw2 - yaw1) < 0.05, "still turning after the key was released"
        assert stale < 0.05 * 500, f"the held key stuttered: {stale} stale twist ticks"

        y0 = hand.truth.get().position[1]
        _hold(master, "w", 1.2, hand)
        os.write(master, b" ")  # stop at once
        time.sleep(0.4)
        y1 = hand.truth.get().position[1]
        assert 0.006 < y1 - y0 < 0.016, (y0, y1)  # ~1.2 s at 10 mm/s
        os.write(master, b"q")
        assert proc.wait(timeout=10.0) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)


def test_mode_waits_until_the_transition_is_done(hand: Hand) -> None:
    """`rollerctl mode HHx` returns once the controller has HHx in force, with progress."""
    result = subprocess.run(
        [*MODE_HHX, *hand.flags()],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=40.0,
    )
    assert result.returncode == 0, result.stderr
    assert "mode HHx in force after" in result.stdout
    assert "mode HHx: accepted; in force " in result.stderr  # a progress line
    time.sleep(0.6)
    st = parse(hand.status.get())
    assert st is not None and st.reached("HHx")


def test_mode_that_cannot_happen_says_why(tmp_path: Path) -> None:
    """A controller with no joint state never gets there: exit 1 with its last status."""
    port = find_free_port()
    keys = Keys(f"test/nostate{port}")
    endpoint = f"tcp/127.0.0.1:{port}"
    flags = ["--prefix", keys.prefix]
    log = open(tmp_path / "controller.log", "w")
    controller = subprocess.Popen(
        [sys.executable, "-m", "rollerctl", "controller", "--listen", endpoint, *flags],
        stdout=log,
        stderr=log,
    )
    try:
        with open_session(make_config(connect=[endpoint])) as session:
            wait_alive(session, keys, ["controller"], timeout_s=30.0)
        result = subprocess.run(
            [*MODE_HHX, "--transition-timeout", "2", "--connect", endpoint, *flags],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=30.0,
        )
    finally:
        controller.terminate()
        controller.wait(timeout=10.0)
    assert result.returncode == 1
    assert "is not in force after 2 s" in result.stderr
    assert "waiting for state/joints" in result.stderr
