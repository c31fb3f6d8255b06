"""Nothing on the wire drops the ball: `rollerctl sim` + `rollerctl controller` as real processes.

Each test is one attack of issue 10 by a second client on the same keys (loopback, free port,
multicast off): foreign complete joint commands while the controller owns the hand, a second
controller, deep nesting and bad stamps, empty and partial joint commands after the
controller is killed, a forged "crush" command from the owner itself, forged partial and
forged complete joint states (one that turns the estimate, one that moves the ball), and a
sim replaced under a running controller. The figures (ball displacement, estimate error,
rejects, owner changes) are printed (``pytest -s``) and listed in ``docs/protocol.md``.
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
import zenoh
from scipy.spatial.transform import Rotation

from rollerctl.commands.demo import Processes, free_port
from rollerctl.messages import JointCommand, JointState, ObjectState, Status, Twist, encode
from rollerctl.params import JOINT_NAMES
from rollerctl.transport import (
    Keys,
    Latest,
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

    def __enter__(self) -> Hand:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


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
    with Hand(tmp_path_factory.mktemp("untrusted")) as system:
        yield system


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


def test_a_forged_partial_joint_state_is_rejected_and_never_becomes_a_command(forged_hand):
    """Three proximals at −0.5 rad, effort 0, at ~1 kHz on state/joints: refused, ball held.

    From the forger's own session it is ``foreign``. With the sim's source id copied into it
    (source info is not authentication) it passes the owner rule and the controller rejects
    it as ``incomplete``. Before: the tick failed on the missing joints and its hold command
    was built from that same message (proximals sent open with effort 0): the ball fell 81 mm
    while status said ok.
    """
    hand = forged_hand
    own = str(hand.session.info.zid())
    copied: list[zenoh.EntityGlobalId] = []

    def steal(sample: zenoh.Sample) -> None:
        info = sample.source_info
        if not copied and info is not None and str(info.source_id.zid) != own:
            copied.append(info.source_id)

    thief = hand.session.declare_subscriber(hand.keys.state_joints, steal)
    before = hand.counters("controller")
    ball0 = hand.ball()
    fake = JointState(
        name=["proximal_1", "proximal_2", "proximal_3"],
        position=[-0.5, -0.5, -0.5],
        velocity=[0.0] * 3,
        effort=[0.0] * 3,
    )
    forged = MessagePublisher(hand.session, hand.keys.state_joints)
    sent = flood(lambda: forged.put(fake), 0.001, 1.0)
    thief.undeclare()
    assert copied, "no state/joints from the sim"
    sequence = iter(range(1 << 30, 1 << 31))  # above the sim's own (a u32)

    def put_as_the_sim() -> None:
        hand.session.put(
            hand.keys.state_joints,
            encode(fake),
            encoding=zenoh.Encoding.APPLICATION_JSON,
            source_info=zenoh.SourceInfo(copied[0], next(sequence)),
        )

    sent_as_sim = flood(put_as_the_sim, 0.001, 1.0)
    moved_mm = 1e3 * np.linalg.norm(hand.ball() - ball0)
    after = hand.counters("controller")
    foreign, incomplete = (
        after.get(k, 0) - before.get(k, 0) for k in ("rejected_foreign", "rejected_incomplete")
    )
    print(
        f"forged partial state/joints: {sent} sent, {foreign:.0f} refused as foreign; "
        f"{sent_as_sim} with the sim's source id, {incomplete:.0f} ticks rejected as "
        f"incomplete; ball moved {moved_mm:.2f} mm"
    )
    assert foreign >= 0.9 * sent
    assert incomplete > 0
    assert moved_mm < 2.0
    assert hand.ball()[2] > 0.08  # still where the grasp holds it (0.09 m)


class StateForger:
    """A second session on the hand's prefix forging complete ``state/joints`` at ~1 kHz.

    It follows the sim's ``state/joints`` (its own samples told apart by source info) and
    answers each one at once with a forged one, and also publishes every millisecond:
    position = real + bias (ramped in at 0.3 rad/s, far below every joint's speed limit) +
    rate × time since the attack began, velocity = real + rate. Complete, within the
    protocol's bounds, and consistent with its own rates (each forged state moves on from
    the last one within the velocity limits, and follows the sim's so closely that the
    controller's latest state is nearly always a forged one): only the owner of
    ``state/joints`` tells it apart.
    """

    RAMP_RAD_S = 0.3

    def __init__(
        self, hand: Hand, rate_rad_s: dict[str, float], bias_rad: dict[str, float]
    ) -> None:
        self.rate_rad_s, self.bias_rad = rate_rad_s, bias_rad
        self.session = open_session(make_config(connect=[hand.endpoint]))
        me = str(self.session.info.zid())
        self.real = Latest(JointState, check=lambda _m, who, _t: ("own", "") if who == me else None)
        self.estimate = Latest(ObjectState)
        self.session.declare_subscriber(hand.keys.state_object, self.estimate)
        self.forged = MessagePublisher(self.session, hand.keys.state_joints)
        self._t0: float | None = None  # the attack's start (None: not forging)
        self._lock = threading.Lock()
        self.sent = 0
        self.session.declare_subscriber(hand.keys.state_joints, self._answer)
        assert self.forged.wait_matching(5.0)
        assert self.real.wait(5.0) is not None and self.estimate.wait(5.0) is not None

    def _answer(self, sample: zenoh.Sample) -> None:
        """Keep the sim's state; while forging, answer it at once with a forged one."""
        received = self.real.received
        self.real(sample)
        if self._t0 is not None and self.real.received != received:
            self._put()

    def _put(self) -> None:
        state, t0, now = self.real.get(), self._t0, time.monotonic()
        if state is None or t0 is None:
            return
        ramp = self.RAMP_RAD_S * (now - t0)
        position, velocity = [], []
        for name, (q, qd, _) in state.as_dict().items():
            bias = float(np.clip(self.bias_rad.get(name, 0.0), -ramp, ramp))
            rate = self.rate_rad_s.get(name, 0.0)
            position.append(q + bias + rate * (now - t0))
            velocity.append(qd + rate)
        forged = JointState(
            name=state.name, position=position, velocity=velocity, effort=state.effort
        )
        with self._lock:
            self.forged.put(forged)
            self.sent += 1

    def run(self, duration_s: float) -> int:
        """Forge for ``duration_s`` [s]; the number of states sent."""
        self._t0 = time.monotonic()
        flood(self._put, 0.001, duration_s)
        self._t0 = None
        return self.sent

    def close(self) -> None:
        """Close the forger's session."""
        self.session.close()


def _rotation(q_xyzw) -> Rotation:
    return Rotation.from_quat(np.asarray(q_xyzw, dtype=float))


def _forge_and_measure(
    hand: Hand, rate_rad_s: dict[str, float], bias_rad: dict[str, float], duration_s: float
) -> dict[str, float]:
    """Forge complete states for ``duration_s``: what the ball and the estimate did, counters."""
    refused_before = hand.counters("controller").get("rejected_foreign", 0.0)
    forger = StateForger(hand, rate_rad_s, bias_rad)
    try:
        ball0, truth0 = hand.ball(), _rotation(hand.truth.get().orientation)
        estimate0 = _rotation(forger.estimate.get().orientation)
        sent = forger.run(duration_s)
        time.sleep(0.2)
        truth1 = _rotation(hand.truth.get().orientation)
        estimate1 = _rotation(forger.estimate.get().orientation)
    finally:
        forger.close()
    turned_truth = truth0.inv() * truth1
    turned_estimate = estimate0.inv() * estimate1
    counters = hand.counters("controller")
    return {
        "sent": sent,
        "ball_moved_mm": 1e3 * float(np.linalg.norm(hand.ball() - ball0)),
        "ball_turned_deg": math.degrees(turned_truth.magnitude()),
        "estimate_error_deg": math.degrees((turned_estimate * turned_truth.inv()).magnitude()),
        "rejected_foreign": counters.get("rejected_foreign", 0.0) - refused_before,
        "state_owner_changes": counters.get("state_owner_changes", -1.0),
        "fault": float("fault" in hand.status.snapshot()[hand.keys.status("controller")][0].state),
    }


def _report(label: str, figures: dict[str, float]) -> None:
    print(f"{label}: " + ", ".join(f"{k} {v:.2f}" for k, v in figures.items()))


def _assert_refused(hand: Hand, figures: dict[str, float]) -> None:
    """Every forged state refused as foreign, the sim the one owner, refusals rate-limited."""
    assert figures["rejected_foreign"] >= 0.9 * figures["sent"]
    assert figures["state_owner_changes"] == 1  # the sim, and nobody else
    assert figures["fault"] == 0.0
    log = (hand.procs.out / "controller.log").read_text()
    assert log.count("owner of state/joints") == 1  # the sim's first state
    assert 1 <= log.count("(foreign:") <= 8  # rate-limited: ~one line per second


@pytest.fixture(scope="module")
def forged_hand(tmp_path_factory) -> Iterator[Hand]:
    """Sim + controller for the forged complete states (the estimate attack leaves the ball)."""
    with Hand(tmp_path_factory.mktemp("forged")) as system:
        yield system


def test_a_forged_complete_state_does_not_turn_the_estimate(forged_hand):
    """Rollers forged turning at 3 rad/s (a plausible R_Z) from another session: refused.

    Before: accepted (complete, within the velocity limits); the estimate turned 108° in
    1.5 s while the ball stood still.
    """
    rollers = {name: 3.0 for name in ROLLERS}
    figures = _forge_and_measure(forged_hand, rollers, {}, duration_s=1.5)
    _report("forged complete state/joints, rollers at 3 rad/s", figures)
    assert figures["estimate_error_deg"] < 2.0
    assert figures["ball_moved_mm"] < 2.0
    _assert_refused(forged_hand, figures)


def test_a_forged_complete_state_does_not_move_the_ball(forged_hand):
    """Every pivot forged 0.2 rad off (ramped in at 0.3 rad/s) from another session: refused.

    Before: accepted; the controller drove the hand on the false geometry: the ball moved
    43 mm and turned 70°.
    """
    pivots = {f"pivot_{i}": 0.2 for i in (1, 2, 3)}
    figures = _forge_and_measure(forged_hand, {}, pivots, duration_s=2.0)
    _report("forged complete state/joints, pivots 0.2 rad off", figures)
    assert figures["ball_moved_mm"] < 2.0
    assert figures["estimate_error_deg"] < 2.0
    assert forged_hand.ball()[2] > 0.08  # where the grasp holds it (0.09 m)
    _assert_refused(forged_hand, figures)


def test_a_replaced_sim_becomes_the_owner_of_state_joints(tmp_path):
    """The sim stopped under a running controller and another started: its states are followed.

    The old sim's ``alive/sim`` token going releases the owner of ``state/joints``; the new
    sim's first state makes it the owner (logged), and the controller commands it again.
    The controller counts and logs that the states stopped.
    """
    with Hand(tmp_path) as hand:
        old = hand.procs.procs["sim"]
        old.send_signal(signal.SIGTERM)
        assert old.wait(timeout=10.0) == 0
        with open(hand.procs.out / "sim2.log", "w") as log:
            hand.procs.procs["sim"] = subprocess.Popen(
                hand.procs.commands["sim"], stdout=log, stderr=subprocess.STDOUT
            )
        wait_alive(hand.session, hand.keys, ["sim"], timeout_s=60.0)
        deadline = time.monotonic() + 15.0
        while hand.counters("sim").get("cmd_applied", 0) < 50:
            assert time.monotonic() < deadline, "the controller never commanded the new sim"
        counters = hand.counters("controller")
    changes = (hand.procs.out / "controller.log").read_text()
    print(
        f"sim replaced: state_owner_changes {counters.get('state_owner_changes')}, "
        f"rejected_foreign {counters.get('rejected_foreign', 0)}"
    )
    assert counters.get("state_owner_changes") == 2
    assert counters.get("rejected_foreign", 0) == 0
    assert changes.count("owner of state/joints") == 3  # old sim, released, new sim
    assert "(its sim token went)" in changes
    # the states stopped while no sim ran: counted, and said (at most once per 10 s, so
    # the line may be one from a stall at start-up within the 10 s before the stop)
    assert counters.get("waiting_state_ticks", 0) > 0
    assert "state/joints stale" in changes
