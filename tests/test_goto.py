"""`rollerctl goto` through real processes: sim + controller + planner over Zenoh (loopback).

The planner runs the goal on the controller's estimate, through ``cmd/twist`` and
``cmd/mode`` only; the sim's ground truth (``sim/object``) judges the result.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rollerctl.commands.demo import Processes, free_port, rotation_of
from rollerctl.messages import ObjectState
from rollerctl.transport import Keys, make_config, open_session, subscribe_latest, wait_alive

pytestmark = pytest.mark.integration

#: The goal's bounds against ground truth (the issue's).
BOUND_DEG = 3.0
BOUND_MM = 3.0


class Hand:
    """Sim, controller and planner as processes, a client session on ground truth."""

    def __init__(self, tmp: Path) -> None:
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.keys = Keys(f"test/goto{self.port}")
        self.procs = Processes(self.port, tmp, prefix=self.keys.prefix, planner=True)
        self.procs.__enter__()
        self.session = open_session(make_config(connect=[self.endpoint]))
        wait_alive(self.session, self.keys, ["sim", "controller", "planner"], timeout_s=90.0)
        self.truth, self._sub = subscribe_latest(self.session, self.keys.sim_object, ObjectState)
        assert self.truth.wait(10.0) is not None, "no sim/object"
        time.sleep(1.0)

    def goto(self, *args: str, wait: bool = True, timeout_s: float = 120.0):
        """Run ``rollerctl goto ARGS`` against this hand (a Popen if not ``wait``)."""
        cmd = [
            *(sys.executable, "-m", "rollerctl.cli", "goto", *args),
            *("--connect", self.endpoint, "--prefix", self.keys.prefix),
        ]
        if not wait:
            return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Ground truth: (rotation in G, centre [m])."""
        obj = self.truth.get()
        return rotation_of(obj), np.array(obj.position)

    def close(self) -> None:
        """Stop everything."""
        self.session.close()
        self.procs.__exit__(None, None, None)


@pytest.fixture(scope="module")
def hand(tmp_path_factory) -> Iterator[Hand]:
    h = Hand(tmp_path_factory.mktemp("goto"))
    try:
        yield h
    finally:
        h.close()


def _turned(before: np.ndarray, after: np.ndarray, axis: np.ndarray, degrees: float) -> float:
    """Angle [deg] between the achieved rotation and ``degrees`` about ``axis`` (in G)."""
    goal = pin.exp3(np.radians(degrees) * axis) @ before
    return math.degrees(float(np.linalg.norm(pin.log3(goal @ after.T))))


def test_goto_reaches_two_goals(hand: Hand) -> None:
    """+30° about Z (one R_Z), then +20° about X (through VVH): each within 3° and 3 mm."""
    for axis, degrees, unit in (("z", 30, (0, 0, 1)), ("x", 20, (1, 0, 0))):
        r0, p0 = hand.pose()
        run = hand.goto("--rotate", axis, str(degrees))
        assert run.returncode == 0, run.stdout + run.stderr
        assert "plan: " in run.stdout and "succeeded" in run.stdout
        time.sleep(0.3)
        r1, p1 = hand.pose()
        error = _turned(r0, r1, np.array(unit, dtype=float), degrees)
        assert error <= BOUND_DEG, f"{axis} {degrees}: {error:.2f}° off\n{run.stdout}"
        assert 1e3 * np.linalg.norm(p1 - p0) <= BOUND_MM, (p0, p1)


def test_cancel_stops_the_motion(hand: Hand) -> None:
    """A cancel mid-R_Z: goto exits 1 saying so, and the ball stops turning."""
    r0, _ = hand.pose()
    proc = hand.goto("--rotate", "z", "90", wait=False)
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:  # until it turns (the plan is made, R_Z under way)
        if math.degrees(np.linalg.norm(pin.log3(hand.pose()[0] @ r0.T))) > 5.0:
            break
        time.sleep(0.05)
    cancel = hand.goto("--cancel")
    assert cancel.returncode == 0, cancel.stderr
    out, err = proc.communicate(timeout=15.0)
    assert proc.returncode == 1, out + err
    assert "canceled" in err
    time.sleep(0.5)  # the zero twists and the controller's stop
    r1, _ = hand.pose()
    turned = math.degrees(np.linalg.norm(pin.log3(r1 @ r0.T)))
    assert 5.0 < turned < 80.0, turned  # stopped well short of the 90°
    time.sleep(1.0)
    r2, _ = hand.pose()
    assert math.degrees(np.linalg.norm(pin.log3(r2 @ r1.T))) < 1.0


def test_bad_goals_exit_2(hand: Hand) -> None:
    """A goal refused here (no such axis) or by the planner (a centre off VVV's T_Y): exit 2."""
    local = hand.goto("--rotate", "w", "10")
    assert local.returncode == 2 and "axis" in local.stderr
    refused = hand.goto("--position", "0.005", "0", "0", "--relative")
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert "bad goal" in refused.stderr and "T_Y" in refused.stderr
