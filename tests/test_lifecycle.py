"""The grasp's lifecycle in simulation (lockstep): the hand takes the ball from a stand.

The hand starts open, the ball on a stand (``Lockstep(start="open")``); ``grasp`` closes the
fingers at a low current until each stops on the ball, the centre is fitted to the contact
angles, the controller starts from it; ``release`` opens the hand and the ball stays on the
stand. Ground truth from PyBullet.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from rollerctl.sim.lockstep import Lockstep

from rollerctl.configurations import nominal_grasp

CENTRE = nominal_grasp("VVV", 0.03).object_position_G


def _close(loop: Lockstep, mode: str = "VVV", seconds: float = 4.0) -> float | None:
    """Grasp and tick until holding or open again; the time it took [s] (None: not holding)."""
    loop.tick(np.zeros(6))
    assert loop.loop.grasp(mode)
    life = loop.loop.lifecycle
    for k in range(round(seconds / loop.dt_s)):
        loop.tick(np.zeros(6))
        if life.holding:
            return (k + 1) * loop.dt_s
        if life.state == "open":
            return None
    return None


@pytest.mark.parametrize("offset_mm", [(0, 0), (3, 0), (0, 3), (-2, 2), (3, -3)])
def test_a_close_holds_the_ball_finds_its_centre_and_the_hand_manipulates_it(offset_mm):
    """Off the nominal centre by up to 4 mm: held within 2 s, centre within 1 mm, R_Z ±5 %."""
    at = CENTRE + np.array([*offset_mm, 0.0]) * 1e-3
    loop = Lockstep("VVV", start="open", object_at=at)
    assert loop.loop.lifecycle.state == "open"
    took = _close(loop)
    assert took is not None and took < 2.0, loop.loop.lifecycle.reason
    truth = loop.scene.object_state().position_m
    # VVV's horizontal normals do not see the height: it stays the nominal grasp's
    assert np.linalg.norm(loop.controller.object_pose_G.translation - truth) < 1e-3
    assert not loop.controller.orientation_known  # only the centre was found
    trace = loop.run(np.array([0, 0, 0, 0, 0, 0.5]), 1.0)
    assert set(trace.status) == {"solved"}
    w = np.linalg.norm(pin.log3(trace.rotation_G[-1] @ trace.rotation_G[0].T))
    assert w / (0.5 * (trace.t_s[-1] - trace.t_s[0])) == pytest.approx(1.0, abs=0.05)


def test_a_close_on_nothing_is_refused_and_the_hand_opens():
    """The ball 0.2 m away: a finger closes to its end, the close is refused, the hand opens."""
    loop = Lockstep("VVV", start="open", object_at=CENTRE + np.array([0.2, 0.0, 0.0]))
    assert _close(loop) is None
    life = loop.loop.lifecycle
    assert "closed to the end without meeting an object" in life.reason
    for _ in range(1000):
        loop.tick(np.zeros(6))
        if life.state == "open":
            break
    assert life.state == "open"
    effort = loop.scene.joint_state().effort[[0, 3, 6]]
    assert np.abs(effort).max() <= life.settings.close_effort_nm + 1e-6  # never the grip


def test_twists_and_modes_are_refused_until_the_hand_holds():
    """Open hand: a twist is refused and counted, the ball stays; a mode is refused."""
    loop = Lockstep("VVV", start="open")
    start = loop.scene.object_state().position_m.copy()
    loop.run(np.array([0, 0, 0, 0, 0, 0.5]), 0.2)
    assert loop.loop.stats.refused_not_holding >= 99
    assert not loop.loop.set_mode("HHx")
    assert np.linalg.norm(loop.scene.object_state().position_m - start) < 1e-3


def test_release_leaves_the_ball_on_its_stand():
    """Held, turned, released: the hand opens in under 2 s and the ball rests on the stand."""
    loop = Lockstep("VVV", start="open")
    assert _close(loop) is not None
    loop.run(np.array([0, 0, 0, 0, 0, 0.5]), 0.5)
    assert loop.loop.release()
    life = loop.loop.lifecycle
    t0 = loop.scene.time_s
    while life.state != "open" and loop.scene.time_s - t0 < 2.0:
        loop.tick(np.zeros(6))
    assert life.state == "open"
    loop.run(np.zeros(6), 0.5)
    rest = loop.scene.object_state().position_m
    # on the stand (it stepped back while the hand held the ball, and came back); not on
    # the palm 60 mm below
    assert rest[2] == pytest.approx(CENTRE[2], abs=2e-3)
    assert np.linalg.norm(rest[:2] - CENTRE[:2]) < 6e-3  # within the stand's radius


def test_fingers_stopped_short_of_any_ball_of_this_size_are_refused(model):
    """Every finger stopped at −10° (a stand, a ball too small): no fit, a refusal, not holding.

    Pure: the measured angles stand still 1.5° behind targets that keep closing.
    """
    from rollerctl.contact import Sphere
    from rollerctl.control.lifecycle import GraspLifecycle
    from rollerctl.model import PROXIMAL_IDX

    grasp = nominal_grasp("VVV", 0.03, model)
    life = GraspLifecycle(model, state="open")
    theta = life.open_pose(grasp.q, "VVV")
    life.update(theta, np.zeros(9), 0.002)
    life.close(theta, "VVV", Sphere(0.03))
    theta[PROXIMAL_IDX] = np.radians(-10.0)  # where something stops them
    for _ in range(2000):
        life.update(theta, np.zeros(9), 0.002)
        if life.state != "closing":
            break
    assert life.state == "releasing" and life.found_pose_G is None
    assert "mm from the object the others touch" in life.reason, life.reason
