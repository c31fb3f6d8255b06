"""Grasp health in simulation: a lost object is found from the joints alone, and only then."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pybullet
import pytest
from rollerctl.sim.lockstep import Lockstep
from rollerctl.sim.scene import ObjectSpec, Scene

from rollerctl.control import DEFAULT_SETTINGS

TICK_S = 0.002


def run_until_fault(loop: Lockstep, twist: np.ndarray, seconds: float) -> tuple[float | None, str]:
    """Tick until the controller reports a fault; (time to it [s] or None, last status)."""
    status = ""
    for k in range(round(seconds / TICK_S)):
        diag = loop.tick(twist)
        status = diag.status if diag is not None else "no command"
        if status.startswith("fault"):
            return (k + 1) * TICK_S, status
    return None, status


def _take_the_ball_away(loop: Lockstep) -> None:
    """Move the ball far out of the hand (the controller is not told)."""
    scene = loop.scene
    pybullet.resetBasePositionAndOrientation(
        scene.object, [0.5, 0.5, 0.5], [0, 0, 0, 1], physicsClientId=scene.client
    )


NORMAL = [
    ("VVV", [0, 0, 0, 0, 0, 0.5]),
    ("VVV", [0, 0.01, 0, 0, 0, 0]),
    ("HHx", [0.01, 0, 0, 0, 0, 0]),
    ("HHx", [0, 0, 0.01, 0, 0, 0]),
    ("PPx", [0, 0, 0, 0.5, 0, 0]),
    ("VVH", [0, 0.01, 0, 0, 0, 0]),
    ("VVx", [0, 0.01, 0, 0, 0, 0]),
    ("HHH", [0, 0, -0.01, 0, 0, 0]),
]


@pytest.mark.parametrize(("mode", "twist"), NORMAL)
def test_no_false_alarm_in_the_normal_motions(mode, twist):
    """One second of each Table II motion: every finger stays in contact, no fault."""
    loop = Lockstep(mode)
    t, status = run_until_fault(loop, np.array(twist, dtype=float), 1.0)
    assert t is None, status
    assert loop.last.grasp is not None and loop.last.grasp.nominal


def test_no_false_alarm_through_a_transition():
    """VVV → HHx → VVV: the pivots turn, finger 3 leaves and comes back, nothing is lost."""
    loop = Lockstep("VVV")
    for mode in ("HHx", "VVV"):
        loop.mode = mode
        t, status = run_until_fault(loop, np.zeros(6), 3.0)
        assert t is None, status
    assert loop.controller.active == "VVV"


def test_at_rest_after_a_transition_the_ball_stays_put_and_no_finger_is_lost():
    """VVV → HHx, then 8 s at zero twist: the centre held within 0.1 mm, no fault.

    Two saturated fingers leave the ball in a neutral equilibrium; without the centre hold
    it drifts toward finger 1 (1.8 mm in 10 s) until finger 2 reaches its target.
    """
    loop = Lockstep("VVV")
    loop.mode = "HHx"
    t, status = run_until_fault(loop, np.zeros(6), 3.0)
    assert t is None and loop.controller.active == "HHx", status
    start = np.array(loop.scene.object_state().position_m)
    t, status = run_until_fault(loop, np.zeros(6), 8.0)
    assert t is None, status
    drift_m = np.linalg.norm(np.array(loop.scene.object_state().position_m) - start)
    assert drift_m < 1e-4, drift_m


def test_a_removed_object_is_reported_within_0_2_s_and_the_rollers_stop():
    """The ball taken out of the hand: fault within 0.2 s, naming the fingers; rollers stop."""
    loop = Lockstep("VVV")
    loop.run(np.zeros(6), 0.2)
    _take_the_ball_away(loop)
    t, status = run_until_fault(loop, np.array([0, 0, 0, 0, 0, 0.5]), 0.5)
    assert t is not None and t < 0.2, status
    assert "lost the object" in status
    loop.run(np.array([0, 0, 0, 0, 0, 0.5]), 0.1)  # commands keep coming: still held
    rollers = loop.scene.joint_state().velocity_rad_s[[2, 5, 8]]
    assert np.abs(rollers).max() < 0.1
    assert not loop.controller.orientation_known  # no longer claimed, nor bounded
    assert loop.controller.orientation_uncertainty_rad is None


def test_an_object_pushed_out_is_reported_before_it_leaves(unshaped):
    """A step of 0.49 m/s along T_Y, unshaped, fixed grip: the loss is reported, the ball stays.

    (Shaped, the default, the command is clipped to VVV's 0.11 m/s and ramped, and the ball
    follows it: ``tests/test_twist_shaping.py``; with the default grip table the workspace
    edge stops the push at once: ``tests/test_hold.py``.)
    """
    loop = Lockstep("VVV", settings=unshaped, grip_effort=0.1)
    loop.run(np.zeros(6), 0.2)
    start = loop.scene.object_state().position_m
    t, status = run_until_fault(loop, np.array([0, 0.49, 0, 0, 0, 0]), 0.5)
    assert t is not None and t < 0.2, status
    loop.run(np.array([0, 0.49, 0, 0, 0, 0]), 0.3)
    moved = np.linalg.norm(loop.scene.object_state().position_m - start)
    assert moved < 0.01  # held where the fault stopped it (without the check: 42 mm out)


def test_a_ball_too_heavy_for_the_grip_is_reported():
    """A 1 kg ball held with the 50 g ball's grip slides out: the loss is reported."""
    scene = Scene(ObjectSpec.sphere(0.03, 1.0))
    loop = Lockstep("VVx", mass_kg=0.05, scene=scene)
    t, _ = run_until_fault(loop, np.zeros(6), 1.0)
    drop = loop.scene.object_state().position_m[2]
    assert t is not None, f"not reported; ball at z = {drop:.3f} m"


def test_running_off_the_end_of_travel_is_reported_not_silent():
    """HHH T_Z up with a fixed grip: finger 3 loses the ball after about 7 mm; it is reported.

    (With the default grip table the workspace edge stops the motion first:
    ``tests/test_hold.py``; a fixed grip has no edge.)
    """
    loop = Lockstep("HHH", grip_effort=0.1)
    assert loop.controller.hold is None
    t, status = run_until_fault(loop, np.array([0, 0, 0.01, 0, 0, 0]), 1.5)
    assert t is not None and "finger 3" in status, status


def test_a_ball_taken_away_while_the_switch_centres_it_is_found_at_once():
    """PP× → VVH: no press is judged while the switch centres the ball, yet a loss is found.

    After the pivots, the switch rolls the ball to VVH's centre, toward finger 3, which
    retreats: over processes its press fell to 0.3° of 1° for 60 ms, a false loss, so the
    press is not judged then. A ball taken away is found all the same, within 0.2 s: the
    fingers close through where it is.
    """
    loop = Lockstep("PPx")
    loop.run(np.zeros(6), 0.2)
    loop.mode = "VVH"
    ctl = loop.controller
    for _ in range(round(3.0 / TICK_S)):
        loop.tick(np.zeros(6))
        if not ctl.layout.in_transition:
            break
    assert not ctl.layout.in_transition and not ctl.settled  # the centring runs
    _take_the_ball_away(loop)
    t, status = run_until_fault(loop, np.zeros(6), 0.5)
    assert t is not None and t < 0.2, status
    assert "nothing there" in status


@pytest.mark.parametrize(("source", "goal"), [("VVV", "HHx"), ("VVx", "HHH")])
def test_a_ball_taken_away_during_the_turn_is_found_within_0_2_s(source, goal):
    """Mid-turn the targets lead or lag the pivots and no press is judged: the gaps are.

    Fingers 1 and 2 turning from V, where the contact normals leave the centre no room to
    absorb both closing (a switch from H, or with finger 3 on the ball too, fits a sphere
    wherever the rollers are: that loss is found by the press once the switch ends).
    """
    loop = Lockstep(source)
    loop.run(np.zeros(6), 0.2)
    loop.mode = goal
    ctl = loop.controller
    loop.run(np.zeros(6), 0.3)
    assert ctl.transition.stage == "turn"
    _take_the_ball_away(loop)
    t, status = run_until_fault(loop, np.zeros(6), 0.5)
    assert t is not None and t < 0.2, status
    assert "nothing there" in status
    loop.run(np.zeros(6), 0.1)
    rollers = loop.scene.joint_state().velocity_rad_s[[2, 5, 8]]
    assert np.abs(rollers).max() < 0.1


@pytest.mark.parametrize("effort_read", [True, False])
def test_a_finger_that_holds_the_ball_on_its_target_has_not_lost_it(effort_read):
    """HH× → HHH, then T_Z−, with a 50 g ball at μ 0.5: finger 3 holds it on its target.

    Finger 3's seat pushes the light ball 0.9 mm until fingers 1 and 2 stop it; it then
    stands on its target, no press left, its effort at 8–90 % of its limit. The press
    alone reads that as lost (a false fault, the ball on all three rollers:
    ``effort_read=False`` ignores the effort); the measured effort says the ball is there.
    """
    settings = DEFAULT_SETTINGS if effort_read else replace(
        DEFAULT_SETTINGS, loaded_effort_fraction=(2.0, 2.0)
    )  # fmt: skip
    loop = Lockstep("HHx", mass_kg=0.05, friction=0.5, settings=settings)
    loop.run(np.zeros(6), 0.2)
    trace = loop.run(np.zeros(6), 0.01, mode="HHH")
    while not loop.controller.settled and len(trace.status) < 1500:  # as evaluate's cell
        trace.status += loop.run(np.zeros(6), 0.01).status
    assert loop.controller.settled
    z0 = loop.scene.object_state().position_m[2]
    trace.status += loop.run(np.array([0, 0, -0.01, 0, 0, 0]), 1.0).status
    touching = {c.finger for c in loop.scene.contacts() if c.distance_m < 1e-3}
    assert touching == {1, 2, 3}  # the ball on every roller, whatever the controller says
    faults = [s for s in trace.status if s.startswith("fault")]
    if effort_read:
        assert not faults, faults[0]
        assert z0 - loop.scene.object_state().position_m[2] > 0.008  # lowered, 10 mm asked
    else:
        assert faults and "finger 3 lost the object" in faults[0]
