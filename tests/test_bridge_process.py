"""``rollerctl bridge`` as its own process, over Zenoh on loopback, against both emulators.

One bridge runs for the whole module (start-up costs ~1 s); the tests run in file order and
each leaves the rig healthy (faults injected are cleared and recovery is awaited).
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from emulators.harness import EmulatorProcess, bridge_config_text

from rollerctl.messages import JointCommand, JointState, Status
from rollerctl.transport import Keys, MessagePublisher, make_config, open_session, subscribe_latest

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parent.parent
PREFIX = "rollerctl/test_bridge"
KEYS = Keys(PREFIX)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(predicate, timeout_s: float, what: str, poll_s: float = 0.01):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


class Rig:
    """Emulators + bridge process + a test session (hub) on one loopback port."""

    def __init__(self, tmp: Path) -> None:
        self.dxl = EmulatorProcess("xm430_bus.py", str(tmp / "ttyDXL"), "--ids", "1,2,3")
        self.mcu = EmulatorProcess("mcu_emulator.py", str(tmp / "ttyMCU"))
        config = tmp / "bridge.toml"
        config.write_text(bridge_config_text(self.dxl.link_path, self.mcu.link_path))
        self.port = _free_port()
        self.hub = f"tcp/127.0.0.1:{self.port}"
        self.session = open_session(make_config(listen=[self.hub]))
        self.state, self._sub_state = subscribe_latest(self.session, KEYS.state_joints, JointState)
        self.status, self._sub_status = subscribe_latest(
            self.session, KEYS.status("bridge"), Status
        )
        self.cmd = MessagePublisher(self.session, KEYS.cmd_joints)
        self.notify_path = str(tmp / "notify.sock")
        self.notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.notify.bind(self.notify_path)
        self.notify.setblocking(False)
        env = dict(os.environ, NOTIFY_SOCKET=self.notify_path, PYTHONPATH=str(ROOT))
        self.log_path = tmp / "bridge.log"
        self._log = self.log_path.open("w")
        self.bridge = subprocess.Popen(
            [
                *(sys.executable, "-m", "rollerctl.cli", "bridge", "--config", str(config)),
                *("--connect", self.hub, "--prefix", PREFIX, "--log-level", "WARNING"),
            ],
            cwd=ROOT,
            env=env,
            stderr=self._log,
        )
        _wait(lambda: self.state.get() is not None, 20.0, "the first state/joints")

    def notifications(self) -> list[str]:
        """sd_notify messages received so far."""
        out = []
        while True:
            try:
                out.append(self.notify.recv(4096).decode())
            except BlockingIOError:
                return out

    def firmware(self) -> dict:
        """Microcontroller emulator state."""
        return self.mcu.command("state")

    def servos(self) -> dict:
        """XM430 emulator registers per ID."""
        return self.dxl.command("state")["servos"]

    def send(self, **joints: tuple[float, float, float]) -> None:
        """Publish one cmd/joints (name -> (position, velocity, effort))."""
        names = list(joints)
        self.cmd.put(
            JointCommand(
                name=names,
                position=[joints[n][0] for n in names],
                velocity=[joints[n][1] for n in names],
                effort=[joints[n][2] for n in names],
            )
        )

    def stream(self, duration_s: float, period_s: float = 0.01, **joints) -> None:
        """Publish the same command at 1/period_s Hz for duration_s."""
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.send(**joints)
            time.sleep(period_s)

    @contextlib.contextmanager
    def streaming(self, period_s: float = 0.01, **joints) -> Iterator[None]:
        """Publish the same command at 1/period_s Hz from a thread while the block runs."""
        stop = threading.Event()

        def run() -> None:
            while not stop.is_set():
                self.send(**joints)
                stop.wait(period_s)

        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join(1.0)

    def bridge_status(self, since: float = 0.0) -> Status:
        """The next status/bridge received after ``since`` (monotonic)."""

        def newer():
            msg, t = self.status.get_with_time()
            return msg if msg is not None and t > since else None

        return _wait(newer, 3.0, "a status/bridge message")

    def close(self) -> None:
        """Stop everything (the bridge with SIGTERM if still running)."""
        if self.bridge.poll() is None:
            self.bridge.send_signal(signal.SIGTERM)
            try:
                self.bridge.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.bridge.kill()
                self.bridge.wait()
        for sub in (self._sub_state, self._sub_status):
            sub.undeclare()
        self.session.close()
        self.dxl.close()
        self.mcu.close()
        self.notify.close()
        self._log.close()


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    """The running rig."""
    rig = Rig(tmp_path_factory.mktemp("bridge"))
    yield rig
    rig.close()


MOVE = {  # a complete command (the bridge executes no other)
    "proximal_1": (0.4, 0.0, 0.4),
    "proximal_2": (0.0, 0.0, 0.3),
    "proximal_3": (2.0, 0.0, 50.0),  # beyond 60° and beyond the grip ceiling: clamped
    "pivot_1": (0.6, 0.0, 0.0),
    "pivot_2": (1.0, 0.0, 0.0),  # finger 2's pivot lives in [-90°, 0°]: clamped to 0
    "pivot_3": (0.0, 0.0, 0.0),
    "roller_1": (0.0, 3.0, 0.0),
    "roller_2": (0.0, 0.0, 0.0),
    "roller_3": (0.0, 50.0, 0.0),  # beyond 10 rad/s: clamped
}
GRIP_EFFORT_MAX_NM = 0.5  # deploy/bridge.toml


def _pulse(rad: float) -> int:
    return 2048 + round(rad * 4096 / (2 * math.pi))


def test_ready_and_watchdog_notifications(rig):
    """Under a NOTIFY_SOCKET the bridge sends READY=1, then WATCHDOG=1 from its loop."""
    messages = _wait(lambda: rig.notifications() or None, 3.0, "sd_notify")
    time.sleep(0.3)
    messages += rig.notifications()
    assert messages[0] == "READY=1"
    assert messages.count("WATCHDOG=1") >= 2


def test_commands_reach_the_registers_clamped_and_state_comes_back(rig):
    """Targets reach XM430 registers and firmware with scaling, clamped; state/joints follows."""

    def arrived():
        servos, firmware = rig.servos(), rig.firmware()
        ok = firmware["roller_cmd_mrad_s"] == [3000, 0, 10000]
        ok = ok and servos["3"]["goal_position"] == _pulse(math.radians(60.0))  # slewed there
        return (servos, firmware) if ok and servos["1"]["present_position"] > 2200 else None

    # Commands keep coming while the devices are read (else the bridge's 50 ms stale-command
    # stop could land between the reads and the state).
    with rig.streaming(**MOVE):
        servos, firmware = _wait(arrived, 10.0, "the command at the devices")
        time.sleep(0.05)
        state = rig.state.get().as_dict()
    assert servos["1"]["goal_position"] == _pulse(0.4)
    assert servos["1"]["goal_current"] == round(0.4 / 1.78 / 2.69e-3)
    assert servos["3"]["goal_position"] == _pulse(math.radians(60.0))
    assert servos["3"]["goal_current"] == round(GRIP_EFFORT_MAX_NM / 1.78 / 2.69e-3)
    # no goal outside the position limits or beyond the current limit ever reached a servo
    refused = [r for s in servos.values() for r in s["refused_writes"]]
    assert not [r for r in refused if "outside" in r or "beyond" in r], refused
    assert firmware["pivot_mrad"][:2] == [600, 0]
    assert set(state) == set(MOVE)
    assert state["proximal_1"][0] == pytest.approx(0.4, abs=0.05)
    assert state["pivot_1"][0] == pytest.approx(0.6)
    assert state["roller_1"][1] == pytest.approx(3.0)
    assert state["roller_1"][0] > 0.1  # encoder odometry advanced
    status = rig.bridge_status(time.monotonic())
    assert status.counters["clamped_values"] > 0


def test_stale_commands_stop_the_rollers_and_hold_positions(rig):
    """No cmd/joints for > 0.1 s: rollers stop, proximal and pivot targets are held."""
    _healthy(rig)  # rollers running
    before = rig.firmware()
    time.sleep(0.3)
    firmware, servos = rig.firmware(), rig.servos()
    assert firmware["roller_cmd_mrad_s"] == [0, 0, 0]
    assert firmware["pivot_mrad"][0] == 600
    # the bridge itself holds: it keeps sending STOP frames (which also feed the heartbeat)
    stops = firmware["by_type"].get("0x12", 0) - before["by_type"].get("0x12", 0)
    assert stops >= 10
    assert servos["1"]["goal_position"] == _pulse(0.4)
    status = rig.bridge_status(time.monotonic())
    assert "no fresh cmd/joints" in status.detail


PUBLISHER = textwrap.dedent(
    """
    import sys, time
    from rollerctl.messages import JointCommand
    from rollerctl.transport import MessagePublisher, make_config, open_session
    session = open_session(make_config(connect=[sys.argv[1]]))
    pub = MessagePublisher(session, sys.argv[2])
    names = [f"{k}_{i}" for i in (1, 2, 3) for k in ("proximal", "pivot", "roller")]
    velocity = [4.0 if n == "roller_2" else 0.0 for n in names]
    while True:  # a complete command: roller_2 at 4 rad/s, the other joints at 0
        pub.put(JointCommand(name=names, position=[0.0] * 9, velocity=velocity, effort=[0.0] * 9))
        time.sleep(0.01)
    """
)


def _sigkill_latency_s(rig) -> float:
    """Start a cmd/joints publisher, SIGKILL it; seconds until the firmware stopped roller_2."""
    proc = subprocess.Popen(
        [sys.executable, "-c", PUBLISHER, rig.hub, KEYS.cmd_joints],
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    try:
        _wait(lambda: rig.firmware()["roller_cmd_mrad_s"][1] == -4000, 15.0, "roller_2 moving")
        time.sleep(0.2)
        killed_at = time.monotonic()
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    time.sleep(0.3)
    firmware = rig.firmware()
    assert firmware["roller_cmd_mrad_s"] == [0, 0, 0]
    return firmware["last_stop_time"] - killed_at


def test_sigkilled_publisher_leaves_rollers_stopped_within_100_ms(rig):
    """A cmd/joints publisher killed with SIGKILL: rollers stopped at the device in < 0.1 s.

    Measured 44–55 ms (50 ms stale threshold). The emulator is a Python process on a shared
    machine that can be descheduled for tens of ms, which delays its own record of the stop:
    up to three kills, the best one counts (a bridge that stops late fails all three).
    """
    latencies = []
    for _ in range(3):
        latencies.append(_sigkill_latency_s(rig))
        if 0.0 < latencies[-1] < 0.1:
            break
    print(
        "SIGKILL -> rollers stopped at the firmware: "
        + ", ".join(f"{t * 1e3:.1f} ms" for t in latencies)
    )
    assert all(t > 0.0 for t in latencies)
    assert min(latencies) < 0.1


def _healthy(rig) -> None:
    """Wait (commanding) until the bridge reports ok and the rollers run."""

    def ok():
        rig.stream(0.05, **MOVE)
        msg, t = rig.status.get_with_time()
        fresh = msg is not None and t > time.monotonic() - 0.3 and msg.state == "ok"
        at_rest = rig.servos()["1"]["goal_position"] == _pulse(0.4)  # slewed there
        return fresh and at_rest and rig.firmware()["roller_cmd_mrad_s"] == [3000, 0, 10000]

    _wait(ok, 10.0, "a healthy, commanding bridge", poll_s=0.0)


def _fault_cycle(rig, inject: str, clear: str, emulator, expect: str) -> None:
    _healthy(rig)
    goal_before = rig.servos()["1"]["goal_position"]
    emulator.command(inject)

    def faulted():
        rig.stream(0.05, **MOVE)  # a controller keeps commanding through the fault
        msg, t = rig.status.get_with_time()
        recent = msg is not None and t > time.monotonic() - 0.3
        return msg if recent and msg.state == "fault" and expect in msg.detail else None

    status = _wait(faulted, 5.0, f"a fault status for {inject}", poll_s=0.0)
    assert "rollers stopped" in status.detail
    rig.stream(0.3, **MOVE)
    assert rig.bridge.poll() is None  # nothing crashed
    assert rig.firmware()["roller_cmd_mrad_s"] == [0, 0, 0]  # commanded, yet stopped
    assert rig.servos()["1"]["goal_position"] == goal_before  # proximal 1 holds
    emulator.command(clear)
    _healthy(rig)  # recovery when the device returns


def test_overload_fault_and_recovery(rig):
    """Overload bit on servo 2: fault named, rollers stopped, others hold; power-cycle recovers."""
    _fault_cycle(rig, "overload 2", "clear 2", rig.dxl, "overload")


def test_silent_servo_fault_and_recovery(rig):
    """A servo that stops answering: fault naming it; it answers again: recovery."""
    _fault_cycle(rig, "silence 3", "unsilence 3", rig.dxl, "proximal_3")


def test_dynamixel_port_vanishes_and_returns(rig):
    """The U2D2 unplugged: fault, rollers stopped by the bridge; plugged back: recovery."""
    _fault_cycle(rig, "vanish", "restore", rig.dxl, "dynamixel")


def test_microcontroller_port_vanishes_and_returns(rig):
    """The microcontroller unplugged: fault, its firmware stops the rollers; back: recovery."""
    _fault_cycle(rig, "vanish", "restore", rig.mcu, "mcu")
    assert rig.firmware()["heartbeat_trips"] >= 1


def test_corrupted_packets_fault_and_recover(rig):
    """A burst of corrupt status packets: fault, rollers stopped; clean again: recovery."""
    _fault_cycle(rig, "corrupt 100000", "corrupt 0", rig.dxl, "consecutive")
    assert rig.bridge_status(time.monotonic()).counters["dxl_comm_errors"] >= 3


def test_partial_and_empty_commands_are_refused_and_never_feed_the_watchdog(rig):
    """The sim's rule: a partial or empty cmd/joints is counted, not executed; rollers stop."""
    _healthy(rig)
    before = rig.bridge_status(time.monotonic()).counters.get("rejected_incomplete", 0)
    sent = 0
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        rig.send(roller_1=(0.0, 5.0, 0.0))  # partial: roller_1 only
        rig.send()  # empty
        sent += 2
        time.sleep(0.01)
    assert rig.firmware()["roller_cmd_mrad_s"] == [0, 0, 0]  # the watchdog was not fed
    status = rig.bridge_status(time.monotonic() + 0.1)
    assert status.counters["rejected_incomplete"] - before >= 0.9 * sent


def test_a_foreign_session_is_refused_while_the_owner_commands(rig):
    """Complete commands from a second session, while the owner streams: counted, not obeyed.

    The owner holds an ``alive/controller`` token, as a controller does: without one, an
    owner silent for the command timeout (a stall of this loaded test process) may be
    replaced.
    """
    other = open_session(make_config(connect=[rig.hub]))
    token = rig.session.liveliness().declare_token(KEYS.alive("controller"))
    try:
        forged = MessagePublisher(other, KEYS.cmd_joints)
        assert forged.wait_matching(5.0)
        reverse = dict(MOVE, roller_1=(0.0, -5.0, 0.0))
        names = list(reverse)
        message = JointCommand(
            name=names,
            position=[reverse[n][0] for n in names],
            velocity=[reverse[n][1] for n in names],
            effort=[reverse[n][2] for n in names],
        )
        with rig.streaming(**MOVE):
            _wait(lambda: rig.firmware()["roller_cmd_mrad_s"] == [3000, 0, 10000], 10.0, "MOVE")
            before = rig.bridge_status(time.monotonic()).counters.get("rejected_foreign", 0)
            seen = set()
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                forged.put(message)
                seen.add(rig.firmware()["roller_cmd_mrad_s"][0])
            status = rig.bridge_status(time.monotonic() + 0.1)
    finally:
        token.undeclare()
        other.close()
    assert 3000 in seen and -5000 not in seen  # roller_1 obeyed the owner, never reversed
    assert status.counters["rejected_foreign"] - before >= 10
    assert status.counters["owner_changes"] >= 1
    assert "(foreign:" in rig.log_path.read_text()  # the refusals are logged (rate-limited)


def test_position_targets_are_slewed_at_the_speed_limit(rig):
    """A proximal target that jumps 0.9 rad reaches the servo over >= 0.15 s, not at once."""
    with rig.streaming(**MOVE):
        _wait(lambda: rig.servos()["1"]["goal_position"] == _pulse(0.4), 10.0, "proximal_1 at 0.4")
    goals: list[tuple[float, int]] = []
    with rig.streaming(**dict(MOVE, proximal_1=(-0.5, 0.0, 0.4))):
        end = time.monotonic() + 5.0  # a loaded machine stalls the stream (holds pause it)
        while time.monotonic() < end and (not goals or goals[-1][1] != _pulse(-0.5)):
            goals.append((time.monotonic(), rig.servos()["1"]["goal_position"]))
    assert goals[-1][1] == _pulse(-0.5)
    moving = [t for t, g in goals if g != _pulse(0.4)]
    duration_s = goals[-1][0] - moving[0]
    between = [g for _, g in goals if _pulse(-0.5) < g < _pulse(0.4)]
    print(f"proximal_1 0.4 -> -0.5 rad: {duration_s * 1e3:.0f} ms, {len(between)} goals between")
    assert len(between) >= 3  # the goal walked there
    assert duration_s >= 0.15  # 0.9 rad at 4.82 rad/s is 0.187 s


def test_loop_rate(rig):
    """The loop runs near its 200 Hz against the emulators (reported in status)."""
    _healthy(rig)
    rig.stream(1.2, **MOVE)
    counters = rig.bridge_status(time.monotonic()).counters
    print(
        f"bridge loop: {counters['loop_hz']:.1f} Hz, tick work mean "
        f"{counters['tick_ms_mean']:.2f} ms, max {counters['tick_ms_max']:.1f} ms"
    )
    assert counters["loop_hz"] > 100  # generous: CI machines deschedule processes


def test_sigterm_sends_stop_and_exits_cleanly(rig):
    """SIGTERM while commanding: STOP frames reach the firmware, the bridge exits 0."""
    rig.stream(0.3, **MOVE)
    stops_before = rig.firmware()["by_type"].get("0x12", 0)
    rig.bridge.send_signal(signal.SIGTERM)
    assert rig.bridge.wait(timeout=5) == 0
    # the emulator may still be reading the last frames off its pty
    firmware = _wait(
        lambda: (f := rig.firmware())["by_type"].get("0x12", 0) >= stops_before + 3 and f,
        2.0,
        "three STOP frames after SIGTERM",
    )
    assert firmware["roller_cmd_mrad_s"] == [0, 0, 0]
    assert "Traceback" not in rig.log_path.read_text()


def test_a_bug_in_the_loop_stops_the_motors_and_exits_nonzero(tmp_path):
    """An unexpected exception inside the loop: stop frames reach the firmware, exit code 1."""
    from rollerctl.services.bridge import BridgeLoop, build_drivers, run
    from rollerctl.services.bridge_config import load_config

    from rollerctl.transport import Node

    with (
        EmulatorProcess("xm430_bus.py", str(tmp_path / "ttyDXL"), "--ids", "1,2,3") as dxl,
        EmulatorProcess("mcu_emulator.py", str(tmp_path / "ttyMCU")) as mcu,
    ):
        path = tmp_path / "bridge.toml"
        path.write_text(bridge_config_text(dxl.link_path, mcu.link_path))
        config = load_config(path)
        loop = BridgeLoop(config, build_drivers(config))
        real_tick, ticks = loop.tick, [0]
        spin = JointCommand(name=["roller_1"], position=[0.0], velocity=[2.0], effort=[0.0])

        def buggy_tick(command, age_s, now):  # fault injection: a bug after 100 ticks
            ticks[0] += 1
            if ticks[0] == 100:
                raise ZeroDivisionError("injected bug")
            return real_tick(spin, 0.0, now)  # a fresh command every tick until then

        loop.tick = buggy_tick
        node = Node("bridge", make_config(), PREFIX + "_crash", install_signal_handlers=False)
        with node:
            assert run(config, node, loop) == 1
            returned_at = time.monotonic()
        firmware = mcu.command("state")
        assert ticks[0] == 100
        assert firmware["roller_cmd_mrad_s"] == [0, 0, 0]
        # the rollers were spinning and were stopped by the bridge's stop frames on its way
        # out (received around the time run() returned), not 100 ms later by the heartbeat
        assert firmware["last_stop_time"] is not None
        assert firmware["last_stop_time"] - returned_at < 0.05
        assert firmware["by_type"].get("0x12", 0) >= 1 + 3  # one at open, three on the way out


def test_bridge_starts_without_a_device_and_picks_it_up(tmp_path):
    """Microcontroller absent at start: fault, proximal state published; plugged in: recovery."""
    mcu_link = str(tmp_path / "ttyMCU")
    with EmulatorProcess("xm430_bus.py", str(tmp_path / "ttyDXL"), "--ids", "1,2,3") as dxl:
        config = tmp_path / "bridge.toml"
        config.write_text(bridge_config_text(dxl.link_path, mcu_link))
        hub = f"tcp/127.0.0.1:{_free_port()}"
        keys = Keys(PREFIX + "_late")
        session = open_session(make_config(listen=[hub]))
        state, sub_state = subscribe_latest(session, keys.state_joints, JointState)
        status, sub_status = subscribe_latest(session, keys.status("bridge"), Status)
        with (tmp_path / "bridge.log").open("w") as log:
            bridge = subprocess.Popen(
                [
                    *(sys.executable, "-m", "rollerctl.cli", "bridge", "--config", str(config)),
                    *("--connect", hub, "--prefix", keys.prefix, "--log-level", "ERROR"),
                ],
                cwd=ROOT,
                env=dict(os.environ, PYTHONPATH=str(ROOT)),
                stderr=log,
            )
            try:
                faulted = _wait(
                    lambda: (m := status.get()) is not None and m.state == "fault" and m,
                    20.0,
                    "a fault status",
                )
                assert "mcu" in faulted.detail and "cannot open" in faulted.detail
                joints = _wait(lambda: state.get(), 5.0, "state/joints").name
                assert sorted(joints) == ["proximal_1", "proximal_2", "proximal_3"]
                with EmulatorProcess("mcu_emulator.py", mcu_link):
                    _wait(lambda: status.get().state == "ok", 10.0, "recovery")
                    _wait(lambda: len(state.get().name) == 9, 5.0, "all nine joints")
                assert bridge.poll() is None
            finally:
                bridge.send_signal(signal.SIGTERM)
                assert bridge.wait(timeout=10) == 0
                sub_state.undeclare()
                sub_status.undeclare()
                session.close()
