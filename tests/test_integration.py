"""The system: `rollerctl sim` + `rollerctl controller` as real processes over Zenoh (loopback).

The controller runs on its odometry alone; the sim's ground truth (``sim/object``) only
measures. Each test states the property it checks; tolerances are recorded in the README.
"""

from __future__ import annotations

import json
import math
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from rollerctl.commands.demo import Processes, angular_rate, free_port
from rollerctl.messages import GraspState, JointState, ObjectState, Status, Twist
from rollerctl.transport import (
    Keys,
    LatestByKey,
    MessagePublisher,
    alive_components,
    make_config,
    open_session,
    subscribe_latest,
    wait_alive,
)

pytestmark = pytest.mark.integration

#: Rates over real processes are measured in wall time: a machine that deschedules the sim
#: or the controller for 10–120 ms moves the ball less per wall second. These tests check
#: that a command gets through and moves the ball the right way by about the right amount;
#: the precise figures are the lockstep tests' (tests/test_sim_closed_loop.py).
RATE_LOW, RATE_HIGH = 0.5, 1.25  # achieved / commanded


def assert_rate(achieved: float, commanded: float) -> None:
    """The achieved rate has the commanded sign and roughly its size."""
    assert RATE_LOW <= achieved / commanded <= RATE_HIGH, (achieved, commanded)


class System:
    """Sim and controller started for one test module, plus a client session."""

    def __init__(
        self,
        tmp: Path,
        mode: str = "VVV",
        radius_m: float | None = None,
        start: str = "grasp",
        sim_extra: list[str] | None = None,
    ) -> None:
        self.port = free_port()
        self.keys = Keys(f"test/it{self.port}")
        self.procs = Processes(
            self.port,
            tmp,
            mode=mode,
            prefix=self.keys.prefix,
            radius_m=radius_m,
            start=start,
            sim_extra=sim_extra,
        )
        self.procs.__enter__()
        self.session = open_session(make_config(connect=[f"tcp/127.0.0.1:{self.port}"]))
        wait_alive(self.session, self.keys, ["sim", "controller"], timeout_s=60.0)
        self.truth, self._s1 = subscribe_latest(self.session, self.keys.sim_object, ObjectState)
        self.joints, self._s2 = subscribe_latest(self.session, self.keys.state_joints, JointState)
        self.status = LatestByKey(Status)
        self._s3 = self.session.declare_subscriber(self.keys.status_all, self.status)
        self.twist = MessagePublisher(self.session, self.keys.cmd_twist)
        self.mode = MessagePublisher(self.session, self.keys.cmd_mode)
        assert self.twist.wait_matching(5.0), "controller does not subscribe cmd/twist"
        assert self.truth.wait(10.0) is not None, "no sim/object"
        time.sleep(1.0)

    def controller_status(self) -> Status | None:
        """The latest status/controller."""
        entry = self.status.snapshot().get(self.keys.status("controller"))
        return None if entry is None else entry[0]

    def drive(self, linear, angular, duration_s: float) -> tuple[ObjectState, ObjectState]:
        """Publish a twist at 50 Hz for ``duration_s``; ground truth before and after."""
        first = self.truth.get()
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.twist.put(Twist(linear=list(linear), angular=list(angular)))
            time.sleep(0.02)
        last = self.truth.get()
        return first, last

    def close(self) -> None:
        """Stop everything."""
        self.session.close()
        self.procs.__exit__(None, None, None)


@pytest.fixture(scope="class")
def vvv(tmp_path_factory) -> Iterator[System]:
    system = System(tmp_path_factory.mktemp("vvv"))
    try:
        yield system
    finally:
        system.close()


def _send_raw(system: System, key: str, payload: bytes) -> None:
    system.session.put(key, payload)


class TestOneVVVSystem:
    """VVV tests sharing one sim + controller (stopped before the other tests start)."""

    def test_vvv_rz_tracked_with_small_centre_drift(self, vvv: System) -> None:
        """VVV R_Z at 0.5 rad/s for 4 s turns the ball about Z; its centre stays (< 1 mm)."""
        first, last = vvv.drive((0, 0, 0), (0, 0, 0.5), 4.0)
        dt = last.stamp - first.stamp
        w = angular_rate(first, last, dt)
        drift_mm = 1e3 * np.linalg.norm(np.subtract(last.position, first.position))
        print(f"VVV R_Z achieved {w[2]:.3f} rad/s (cmd 0.5), drift {drift_mm:.2f} mm")
        assert_rate(w[2], 0.5)
        assert drift_mm < 1.0

    def test_state_grasp_reports_every_finger_in_contact(self, vvv: System) -> None:
        """``state/grasp`` arrives from the controller: VVV's three fingers in contact, a grip."""
        grasp, sub = subscribe_latest(vvv.session, vvv.keys.state_grasp, GraspState)
        try:
            msg = grasp.wait(5.0)
            assert msg is not None, "no state/grasp"
            assert msg.contact == {"1": "in_contact", "2": "in_contact", "3": "in_contact"}
            assert all(g > 0.0 for g in msg.grip.values()) and msg.reason == ""
        finally:
            sub.undeclare()

    def test_watchdog_stops_motion_when_commands_stop(self, vvv: System) -> None:
        """No cmd/twist for > 0.2 s: the ball stops turning (zero twist), grasp held."""
        vvv.drive((0, 0, 0), (0, 0, 0.5), 1.0)
        time.sleep(0.6)  # watchdog 0.2 s + settling
        first = vvv.truth.get()
        time.sleep(1.0)
        last = vvv.truth.get()
        w = angular_rate(first, last, last.stamp - first.stamp)
        assert abs(w[2]) < 0.03
        status = vvv.controller_status()
        assert status is not None and status.counters["stale_twist_ticks"] > 0

    def test_vvv_ty_tracked(self, vvv: System) -> None:
        """VVV T_Y at 10 mm/s for 2 s moves the ball along Y."""
        first, last = vvv.drive((0, 0.01, 0), (0, 0, 0), 2.0)
        vy = (last.position[1] - first.position[1]) / (last.stamp - first.stamp)
        print(f"VVV T_Y achieved {1e3 * vy:.2f} mm/s (cmd 10)")
        vvv.drive((0, -0.01, 0), (0, 0, 0), 2.0)
        assert_rate(vy, 0.01)

    def test_bad_inputs_are_rejected_and_counted_while_the_grasp_holds(self, vvv: System) -> None:
        """Malformed JSON, wrong lengths, NaN, absurd sizes and unknown modes: counted, held."""
        time.sleep(0.5)  # a previous test's twist runs on until the 0.2 s watchdog stops it
        before = vvv.truth.get()
        bad = [
            (vvv.keys.cmd_twist, b"{not json"),
            (vvv.keys.cmd_twist, json.dumps({"linear": [0, 0], "angular": [0, 0, 0]}).encode()),
            (vvv.keys.cmd_twist, b'{"linear":[NaN,0,0],"angular":[0,0,0]}'),
            (vvv.keys.cmd_twist, json.dumps({"linear": [50, 0, 0], "angular": [0, 0, 0]}).encode()),
            (vvv.keys.cmd_mode, json.dumps({"mode": "XYZ"}).encode()),
            (vvv.keys.cmd_mode, b"\xff\xfe"),
        ]
        for _ in range(3):
            for key, payload in bad:
                _send_raw(vvv, key, payload)
                time.sleep(0.01)
        time.sleep(1.5)  # two status periods
        status = vvv.controller_status()
        assert status is not None
        rejected = {k: v for k, v in status.counters.items() if k.startswith("rejected_")}
        assert sum(rejected.values()) >= 3 * len(bad)
        assert rejected.get("rejected_unknown_mode", 0) >= 3
        assert rejected.get("rejected_malformed_json", 0) >= 3
        assert "mode VVV" in status.detail
        after = vvv.truth.get()
        assert np.linalg.norm(np.subtract(after.position, before.position)) < 0.002
        assert vvv.procs.dead() == []


def test_sigterm_stops_each_process_with_rollers_stopped(tmp_path: Path) -> None:
    """SIGTERM: controller and sim exit within 2 s, rollers stopped, tokens gone."""
    system = System(tmp_path)
    try:
        system.drive((0, 0, 0), (0, 0, 0.5), 0.5)
        ctrl = system.procs.procs["controller"]
        ctrl.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        ctrl.wait(timeout=2.0)
        assert time.monotonic() - t0 < 2.0 and ctrl.returncode == 0
        time.sleep(0.4)  # the sim's 0.1 s command watchdog stops the rollers
        js = system.joints.get()
        rollers = [v for n, v in zip(js.name, js.velocity, strict=True) if n.startswith("roller")]
        assert max(abs(v) for v in rollers) < 0.2
        assert "controller" not in alive_components(system.session, system.keys, 1.0)
        sim = system.procs.procs["sim"]
        sim.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        sim.wait(timeout=2.0)
        assert time.monotonic() - t0 < 2.0 and sim.returncode == 0
        assert "sim" not in alive_components(system.session, system.keys, 1.0)
    finally:
        system.close()


# Each other configuration's pure motions move the ball the right way (ground truth).
MOTIONS = [
    ("HHx", "TX", (0.01, 0, 0), (0, 0, 0)),
    ("HHx", "TZ", (0, 0, 0.01), (0, 0, 0)),
    ("HHx", "RY", (0, 0, 0), (0, 0.5, 0)),
    ("PPx", "RX", (0, 0, 0), (0.5, 0, 0)),
    ("VVx", "TY", (0, 0.01, 0), (0, 0, 0)),
    ("VVx", "RZ", (0, 0, 0), (0, 0, 0.5)),
    ("HHH", "TZ", (0, 0, -0.01), (0, 0, 0)),  # up, the workspace edge is ~5 mm away
]


@pytest.mark.parametrize("mode", sorted({m for m, *_ in MOTIONS}))
def test_pure_motions_move_the_ball_the_right_way(tmp_path: Path, mode: str) -> None:
    """In each configuration, every pure motion of Table II moves the ball the right way."""
    system = System(tmp_path, mode=mode)
    try:
        for m, axis, lin, ang in MOTIONS:
            if m != mode:
                continue
            duration = 1.0
            first, last = system.drive(lin, ang, duration)
            dt = last.stamp - first.stamp
            k = ("TX", "TY", "TZ", "RX", "RY", "RZ").index(axis)
            if k < 3:
                achieved = (last.position[k] - first.position[k]) / dt
                commanded = lin[k]
            else:
                achieved = angular_rate(first, last, dt)[k - 3]
                commanded = ang[k - 3]
            print(f"{mode} {axis}: commanded {commanded}, achieved {achieved:.4f}")
            assert_rate(achieved, commanded)
            system.drive([-v for v in lin], [-v for v in ang], duration)  # come back
            assert math.isfinite(achieved)
    finally:
        system.close()


@pytest.mark.parametrize("radius_m", [0.02, 0.045])
def test_the_ends_of_the_size_range_over_zenoh(tmp_path: Path, radius_m: float) -> None:
    """R 20 and 45 mm through real processes: VVV R_Z and T_Y within ±10 % (issue 9).

    Each rate is measured in the sim's time over the last 2 s of a 2.3 s command (the first
    0.3 s is the rollers' ramp). A controller descheduled for 0.1 s trips the sim's command
    timeout and the rollers stop for that long: 5 % of this window, 10 % of the 1 s one this
    test had (CI read R_Z at 45 mm 0.447 of 0.5 once, as such a stall would; locally 0.4995).
    """
    system = System(tmp_path, mode="VVV", radius_m=radius_m)
    try:
        for k, lin, ang in [(5, (0, 0, 0), (0, 0, 0.5)), (1, (0, 0.005, 0), (0, 0, 0))]:
            system.drive(lin, ang, 0.3)
            first, last = system.drive(lin, ang, 2.0)
            dt = last.stamp - first.stamp
            if k < 3:
                achieved = (last.position[k] - first.position[k]) / dt
            else:
                achieved = angular_rate(first, last, dt)[k - 3]
            commanded = (*lin, *ang)[k]
            print(f"R {1e3 * radius_m:.0f} mm, axis {k}: {achieved:.4f} of {commanded}")
            assert achieved / commanded == pytest.approx(1.0, abs=0.10)
            system.drive([-v for v in lin], [-v for v in ang], 2.3)  # come back
        status = system.controller_status()
        assert status is not None and status.state != "fault", status
    finally:
        system.close()


def test_grasp_twist_release_through_real_processes(tmp_path: Path) -> None:
    """Hand open, ball on its stand: `rollerctl grasp`, a twist turns it, `rollerctl release`."""
    import subprocess
    import sys

    system = System(tmp_path, mode="VVV", start="open")
    cli = [sys.executable, "-m", "rollerctl.cli"]
    flags = ["--connect", f"tcp/127.0.0.1:{system.port}", "--prefix", system.keys.prefix]
    try:
        rest = system.truth.get()
        refused = system.drive((0, 0, 0), (0, 0, 0.5), 0.5)  # open: refused, nothing moves
        assert angular_rate(*refused, refused[1].stamp - refused[0].stamp)[2] == pytest.approx(
            0.0, abs=0.02
        )
        done = subprocess.run([*cli, "grasp", *flags], capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        assert "holding after" in done.stdout
        first, last = system.drive((0, 0, 0), (0, 0, 0.5), 1.5)
        assert_rate(angular_rate(first, last, last.stamp - first.stamp)[2], 0.5)
        done = subprocess.run([*cli, "release", *flags], capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        time.sleep(0.5)
        dropped = rest.position[2] - system.truth.get().position[2]
        assert dropped == pytest.approx(0.0, abs=2e-3)  # back on its stand
        status = system.controller_status()
        assert status is not None and status.counters["refused_not_holding"] > 0
    finally:
        system.close()


def test_pickup_from_a_table_through_real_processes(tmp_path: Path) -> None:
    """Ball on a table: `rollerctl pickup` draws it up and holds it; `release` sets it down."""
    import subprocess
    import sys

    system = System(tmp_path, mode="HHH", start="open", sim_extra=["--object-on-table", "0", "0"])
    cli = [sys.executable, "-m", "rollerctl.cli"]
    flags = ["--connect", f"tcp/127.0.0.1:{system.port}", "--prefix", system.keys.prefix]
    try:
        rest = system.truth.get()
        done = subprocess.run([*cli, "pickup", *flags], capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        assert "holding after" in done.stdout
        assert "drawing" in done.stderr  # the progress lines went through the draw-in
        held = system.truth.get()
        assert held.position[2] - rest.position[2] > 0.03  # drawn up 36 mm into the grasp
        done = subprocess.run([*cli, "release", *flags], capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        time.sleep(0.5)
        assert system.truth.get().position[2] < held.position[2] - 0.01  # let go of it
    finally:
        system.close()


def test_demo_runs_every_configuration_and_holds_the_grasp(tmp_path: Path) -> None:
    """`rollerctl demo`: every segment moves the ball the right way, grasp held, outputs.

    Its goals section first: each goal through the planner succeeded, within 3° and 3 mm of
    ground truth.
    """
    import subprocess
    import sys

    out = tmp_path / "demo"
    proc = subprocess.run(
        [sys.executable, "-m", "rollerctl.cli", "demo", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=420,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    rows = json.loads((out / "results.json").read_text())
    assert {r["mode"] for r in rows} == {"VVV", "HHx", "PPx", "VVH", "HHH"}
    for r in rows:
        assert r["held"], r
        assert not r["controller"].startswith("fault"), r
        assert RATE_LOW <= r["achieved"] / r["commanded"] <= RATE_HIGH, r
    fig5 = json.loads((out / "fig5.json").read_text())
    assert fig5["centre_return_mm"] < 3.0
    # Δz(1/R₁ − 1/R₂) is steep in R₂ (4–8 mm, measured from the centre's offset, which a
    # stalled leg shortens): the sign and the size within 3×, the figure in the README.
    ratio = fig5["net_rx_rad"] / fig5["predicted_rx_rad"]
    assert 1.0 / 3.0 < ratio < 3.0, fig5
    goals = json.loads((out / "goals.json").read_text())
    assert [g["name"] for g in goals] == ["Z +90°", "X +90°", "Y +90°", "rpy 40/-30/70"]
    for g in goals:
        assert g["state"] == "succeeded", g
        assert g["error_deg"] <= 3.0 and g["centre_mm"] <= 3.0, g
    for name in ("twist_tracking.png", "contact_sheet.png", "goals.png"):
        assert (out / name).stat().st_size > 10_000
    _assert_recording_reads_back(out / "run.mcap")


def _assert_recording_reads_back(path: Path) -> None:
    """The demo's MCAP recording: finished, ROS 2 profile, joint states and object poses."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    counts = {
        summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()
    }
    assert counts["/joint_states"] > 1000 and counts["/rollerctl/object_pose"] > 100
