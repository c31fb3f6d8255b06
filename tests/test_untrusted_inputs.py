"""Nothing on the wire drops the ball: `rollerctl sim` + `rollerctl controller` as real processes.

Each test is one attack of issue 10 by a second client on the same keys (loopback, free port,
multicast off): foreign complete joint commands while the controller owns the hand, a second
controller, deep nesting and bad stamps, empty and partial joint commands after the
controller is killed, and a forged "crush" command from the owner itself. The figures (ball
displacement, rejects, owner changes) are printed (``pytest -s``) and listed in
``docs/protocol.md``.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from rollerctl.commands.demo import Processes, free_port
from rollerctl.messages import JointCommand, JointState, ObjectState, Status, Twist
from rollerctl.params import JOINT_NAMES
from rollerctl.transport import (
    Keys,
    LatestByKey,
    MessagePublisher,
    make_config,
    open_session,
    subscribe_latest,
    wait_alive,
)

pytestmark = pytest.mark.integration
ROLLERS = ("roller_1", "roller_2", "roller_3")


class Hand:
    """A sim (and optionally a controller) started for a test, plus an attacker's session."""

    def __init__(self, tmp: Path, controller: bool = True) -> None:
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.keys = Keys(f"test/untrusted{self.port}")
        self.procs = Processes(self.port, tmp, prefix=self.keys.prefix)
        if not controller:
            del self.procs.commands["controller"]
        self.procs.__enter__()
        self.session = open_session(make_config(connect=[self.endpoint]))
        wait_alive(self.session, self.keys, list(self.procs.commands), timeout_s=60.0)
        self.truth, self._s1 = subscribe_latest(self.session, self.keys.sim_object, ObjectState)
        self.joints, self._s2 = subscribe_latest(self.session, self.keys.state_joints, JointState)
        self.status = LatestByKey(Status)
        self._s3 = self.session.declare_subscriber(self.keys.status_all, self.status)
        self.twist = MessagePublisher(self.session, self.keys.cmd_twist)
        self.commands = MessagePublisher(self.session, self.keys.cmd_joints)
        assert self.truth.wait(10.0) is not None, "no sim/object"
        time.sleep(1.0)

    def counters(self, component: str) -> dict[str, float]:
        """Counters of the latest status of ``component`` (waits for a fresh one)."""
        time.sleep(1.1)  # two status periods
        entry = self.status.snapshot().get(self.keys.status(component))
        assert entry is not None, f"no status/{component}"
        return entry[0].counters

    def ball(self) -> np.ndarray:
        """Ground-truth position of the ball [m]."""
        return np.array(self.truth.get().position)

    def roller_speeds(self) -> list[float]:
        """Measured roller velocities [rad/s]."""
        state = self.joints.get().as_dict()
        return [state[r][1] for r in ROLLERS]

    def close(self) -> None:
        """Stop everything."""
        self.session.close()
        self.procs.__exit__(None, None, None)


def command(**overrides: tuple[float, float, float]) -> JointCommand:
    """A complete joint command, every joint at 0 unless overridden (position, velocity, effort)."""
    values = [overrides.get(n, (0.0, 0.0, 0.0)) for n in JOINT_NAMES]
    return JointCommand(
        name=list(JOINT_NAMES),
        position=[v[0] for v in values],
        velocity=[v[1] for v in values],
        effort=[v[2] for v in values],
    )


def flood(publish, period_s: float, duration_s: float) -> int:
    """Call ``publish()`` every ``period_s`` for ``duration_s``; the number of calls."""
    n, end = 0, time.monotonic() + duration_s
    while time.monotonic() < end:
        publish()
        n += 1
        time.sleep(period_s)
    return n


@pytest.fixture(scope="module")
def hand(tmp_path_factory) -> Iterator[Hand]:
    system = Hand(tmp_path_factory.mktemp("untrusted"))
    try:
        yield system
    finally:
        system.close()


def test_foreign_joint_commands_are_refused_while_the_controller_owns_the_hand(hand):
    """A second session's complete cmd/joints (open, limp, rollers ±10 rad/s): refused, held."""
    attacker = open_session(make_config(connect=[hand.endpoint]))
    try:
        forged = MessagePublisher(attacker, hand.keys.cmd_joints)
        assert forged.wait_matching(5.0)
        opened = {f"proximal_{i}": (-0.5, 0.0, 0.0) for i in (1, 2, 3)}
        spin = {r: (0.0, 10.0 * (-1) ** k, 0.0) for k, r in enumerate(ROLLERS)}
        before = hand.ball()
        sent = flood(lambda: forged.put(command(**opened, **spin)), 0.005, 1.0)
        moved_mm = 1e3 * float(np.linalg.norm(hand.ball() - before))
    finally:
        attacker.close()
    counters = hand.counters("sim")
    print(
        f"foreign: {sent} sent, {counters.get('rejected_foreign')} refused, ball {moved_mm:.2f} mm"
    )
    assert moved_mm < 2.0
    assert counters.get("rejected_foreign", 0) >= 0.9 * sent
    assert counters.get("owner_changes") == 1  # the controller, and nobody else
    log = (hand.procs.out / "sim.log").read_text()
    assert log.count("owner of cmd/joints") == 1  # the controller's first command
    assert 1 <= log.count("(foreign:") <= 3  # rate-limited: ~one line per second


def test_a_second_controller_refuses_to_start(hand):
    """`rollerctl controller` under a prefix whose alive/controller is up: exit 1, one line."""
    before = hand.ball()
    second = subprocess.run(
        [
            *(sys.executable, "-m", "rollerctl.cli", "controller", "--connect", hand.endpoint),
            *("--prefix", hand.keys.prefix, "--mode", "HHx"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert second.returncode == 1, second.stderr
    lines = [ln for ln in second.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "another controller is alive" in lines[0], second.stderr
    assert np.linalg.norm(hand.ball() - before) < 0.002


def test_deep_nesting_and_bad_stamps_are_counted_not_raised(hand, tmp_path):
    """Nesting beside a NaN, stale and future twists: counted, no traceback, the ball still."""
    nested = b'{"linear":[NaN,0,0],"angular":[0,0,0],"x":' + b"[" * 5000 + b"]" * 5000 + b"}"
    deep_state = b'{"name":[],"position":[NaN],"velocity":[],"effort":[],"x":' + b"[" * 5000
    deep_state += b"]" * 5000 + b"}"
    spin = [0.0, 0.0, 1.0]
    before = hand.truth.get()
    n = flood(
        lambda: (
            hand.session.put(hand.keys.cmd_twist, nested),
            hand.session.put(hand.keys.state_joints, deep_state),
            hand.twist.put(Twist(linear=[0.0] * 3, angular=spin, stamp=time.time() - 1.0)),
            hand.twist.put(Twist(linear=[0.0] * 3, angular=spin, stamp=time.time() + 1.0)),
        ),
        0.01,
        1.0,
    )
    after = hand.truth.get()
    counters = hand.counters("controller")
    turned_deg = math.degrees(_angle_between(before.orientation, after.orientation))
    print(
        f"deep/stale/future: {n} of each; too_deep {counters.get('rejected_too_deep')}, "
        f"stale {counters.get('rejected_stale')}, future {counters.get('rejected_future')}; "
        f"ball turned {turned_deg:.2f}°"
    )
    assert turned_deg < 2.0
    assert hand.procs.dead() == []
    assert counters.get("rejected_too_deep", 0) >= 2 * n * 0.9
    assert counters.get("rejected_stale", 0) >= 0.9 * n
    assert counters.get("rejected_future", 0) >= 0.9 * n
    log = (hand.procs.out / "controller.log").read_text()
    assert "Traceback" not in log and "RecursionError" not in log


def test_empty_and_partial_commands_after_a_kill_do_not_keep_the_rollers_turning(hand):
    """Controller SIGKILLed mid-R_Z, a node sends empty and roller-only cmd/joints: rollers stop."""
    stop = threading.Event()

    def drive() -> None:
        while not stop.is_set():
            hand.twist.put(Twist(linear=[0.0] * 3, angular=[0.0, 0.0, 0.5]))
            stop.wait(0.02)

    driver = threading.Thread(target=drive, daemon=True)
    driver.start()
    try:
        deadline = time.monotonic() + 5.0
        while max(abs(v) for v in hand.roller_speeds()) < 0.5:
            assert time.monotonic() < deadline, "the rollers never turned"
            time.sleep(0.02)
        empty = JointCommand(name=[], position=[], velocity=[], effort=[])
        partial = JointCommand(
            name=list(ROLLERS), position=[0.0] * 3, velocity=[1.2] * 3, effort=[0.0] * 3
        )
        hand.procs.procs["controller"].send_signal(signal.SIGKILL)
        sent = flood(lambda: (hand.commands.put(empty), hand.commands.put(partial)), 0.05, 1.0)
    finally:
        stop.set()
        driver.join(1.0)
    speeds = hand.roller_speeds()
    spin = abs(hand.truth.get().angular[2])
    counters = hand.counters("sim")
    print(
        f"after kill -9: {2 * sent} empty/partial sent, {counters.get('rejected_incomplete')} "
        f"refused; rollers {[round(v, 3) for v in speeds]} rad/s, ball {spin:.3f} rad/s"
    )
    assert max(abs(v) for v in speeds) < 0.1
    assert spin < 0.05
    assert 0.05 < hand.truth.get().position[2] < 0.15  # still in the hand
    assert counters.get("rejected_incomplete", 0) >= 2 * sent * 0.9
    assert "(its controller token went)" in (hand.procs.out / "sim.log").read_text()


def test_a_forged_crush_command_from_the_owner_leaves_the_ball_in_the_hand(tmp_path):
    """Proximals to +60° at 4.1 N·m from the owning session: grip clamped, the ball stays."""
    hand = Hand(tmp_path, controller=False)
    try:
        state = hand.joints.get().as_dict()
        crush = {f"proximal_{i}": (math.radians(60.0), 0.0, 4.1) for i in (1, 2, 3)}
        pivots = {f"pivot_{i}": (state[f"pivot_{i}"][0], 0.0, 0.0) for i in (1, 2, 3)}
        before = hand.ball()
        top_speed = 0.0
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            hand.commands.put(command(**crush, **pivots))
            top_speed = max(top_speed, float(np.linalg.norm(hand.truth.get().linear)))
            time.sleep(0.01)
        after = hand.ball()
        counters = hand.counters("sim")
    finally:
        hand.close()
    moved_mm = 1e3 * float(np.linalg.norm(after - before))
    print(f"crush: ball moved {moved_mm:.2f} mm, top speed {top_speed:.3f} m/s")
    assert moved_mm < 5.0
    assert top_speed < 0.1
    assert counters.get("cmd_applied", 0) > 50
    assert counters.get("owner_changes") == 1


def _angle_between(q1, q2) -> float:
    """Rotation angle [rad] between two unit quaternions (x-y-z-w)."""
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(q1, q2)))))


def test_a_forged_partial_joint_state_is_rejected_and_never_becomes_a_command(tmp_path):
    """Three proximals at −0.5 rad, effort 0, at ~1 kHz on state/joints: counted, ball held.

    Before: the tick failed on the missing joints and its hold command was built from that
    same message (proximals sent open with effort 0): the ball fell 81 mm while status said ok.
    """
    hand = Hand(tmp_path)
    try:
        before = hand.ball()
        forged = MessagePublisher(hand.session, hand.keys.state_joints)
        fake = JointState(
            name=["proximal_1", "proximal_2", "proximal_3"],
            position=[-0.5, -0.5, -0.5],
            velocity=[0.0] * 3,
            effort=[0.0] * 3,
        )
        sent = flood(lambda: forged.put(fake), 0.001, 1.0)
        moved_mm = 1e3 * np.linalg.norm(hand.ball() - before)
        counters = hand.counters("controller")
        print(
            f"forged partial state/joints: {sent} sent, "
            f"{counters.get('rejected_incomplete')} rejected, ball moved {moved_mm:.2f} mm"
        )
        assert counters.get("rejected_incomplete", 0) > 0
        assert moved_mm < 2.0
        assert hand.ball()[2] > 0.05  # still in the hand
    finally:
        hand.close()
