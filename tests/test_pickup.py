"""The draw-in pick-up of the paper's Fig. 8 in simulation (lockstep): a ball off a table.

The hand starts open in HHH, the ball on a table lower than any grasp holds it
(``Lockstep(start="table")``: fingers 1 and 2's H rollers meet it 20° above its centre);
``grasp(pickup=True)`` closes fingers 1 and 2 on it, counter-rotates their rollers to draw it
up, closes finger 3 under it and holds in HHH from the contact fit. Ground truth from
PyBullet; the controller sees only the joints.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pybullet
import pytest
from rollerctl.sim.lockstep import Lockstep

from rollerctl.configurations import nominal_grasp
from rollerctl.contact import Sphere, pose_from_position, solve_proximal
from rollerctl.control.drawin import resting_centre, touching_proximals, upward_surface_rate
from rollerctl.model import PROXIMAL_IDX, HandModel


def _pickup(loop: Lockstep, seconds: float = 8.0, on_tick=None) -> tuple[float | None, set[str]]:
    """Pick up and tick until holding or open again: (time taken [s] or None, states seen)."""
    loop.tick(np.zeros(6))
    assert loop.loop.grasp("HHH", pickup=True)
    life = loop.loop.lifecycle
    seen = {life.state}
    for k in range(round(seconds / loop.dt_s)):
        loop.tick(np.zeros(6))
        seen.add(life.state)
        if on_tick is not None:
            on_tick(loop)
        if life.holding:
            return (k + 1) * loop.dt_s, seen
        if life.state == "open":
            return None, seen
    return None, seen


def _table(radius_m: float, offset_m: tuple[float, float] = (0.0, 0.0), **kw) -> Lockstep:
    """The hand open in HHH, the ball on the table ``offset_m`` off the Z axis."""
    at = resting_centre(HandModel(), radius_m) + np.array([*offset_m, 0.0])
    return Lockstep("HHH", radius_m=radius_m, start="table", object_at=at, **kw)


@pytest.mark.parametrize(
    ("radius_m", "offset_mm"),
    [(0.02, (0.0, 0.0)), (0.03, (0.0, 0.0)), (0.045, (0.0, 0.0)), (0.03, (-2.0, 2.0))],
)
def test_a_ball_on_the_table_is_drawn_up_and_held_with_its_centre_found(radius_m, offset_mm):
    """Drawn up 25+ mm in under 7 s, held in HHH (estimate within 2 mm), then T_Z within 20 %."""
    loop = _table(radius_m, tuple(1e-3 * v for v in offset_mm))
    start = loop.scene.object_state().position_m.copy()
    grasp = nominal_grasp("HHH", radius_m)
    # out of reach of a plain close: far below the grasp, resting on the table
    assert start[2] < grasp.object_position_G[2] - 0.025
    took, seen = _pickup(loop)
    life = loop.loop.lifecycle
    assert took is not None and took < 7.0, life.reason
    assert "drawing" in seen and life.configuration == "HHH"
    truth = loop.scene.object_state().position_m
    assert truth[2] == pytest.approx(grasp.object_position_G[2], abs=2e-3)  # drawn in
    assert np.linalg.norm(loop.controller.object_pose_G.translation - truth) < 2e-3
    trace = loop.run(np.zeros(6), 0.3)  # held by the controller: it stays
    assert set(trace.status) == {"solved"}
    assert trace.drift_m() < 1e-3
    trace = loop.run(np.array([0, 0, 0.005, 0, 0, 0]), 0.6)  # and moves it: HHH's T_Z
    assert set(trace.status) == {"solved"}
    assert trace.average_twist()[2] == pytest.approx(0.005, rel=0.2)


def test_nothing_on_the_table_is_refused_and_the_hand_opens():
    """The ball 0.2 m away: fingers 1 and 2 close to their end, refused, the hand opens."""
    loop = _table(0.03, (0.2, 0.0))
    took, seen = _pickup(loop)
    life = loop.loop.lifecycle
    assert took is None and "drawing" not in seen
    assert life.reason.startswith("pick-up refused: finger"), life.reason
    assert "without meeting an object" in life.reason
    effort = loop.scene.joint_state().effort[[0, 3, 6]]
    assert np.abs(effort).max() <= life.settings.close_effort_nm + 1e-6  # never the grip
    for _ in range(1500):
        loop.tick(np.zeros(6))
        if life.state == "open":
            break
    assert life.state == "open"
    assert np.abs(loop.scene.joint_state().velocity_rad_s[[2, 5, 8]]).max() < 0.05  # stopped


def test_a_ball_taken_away_while_drawing_in_is_refused_as_lost():
    """The ball vanishes halfway up: the fingers press on nothing, refused, rollers stop."""
    loop = _table(0.03)

    def take_away(lp: Lockstep) -> None:
        if lp.loop.lifecycle.state == "drawing" and lp.scene.object_state().position_m[2] > 0.09:
            pybullet.resetBasePositionAndOrientation(
                lp.scene.object, [0.3, 0.0, 0.05], [0, 0, 0, 1], physicsClientId=lp.scene.client
            )

    took, seen = _pickup(loop, on_tick=take_away)
    life = loop.loop.lifecycle
    assert took is None and "drawing" in seen
    assert "the ball was lost while drawing it in" in life.reason, life.reason
    assert not life.targets().velocity_rad_s.any()  # rollers stopped, fingers opening


def test_a_ball_that_slips_is_refused_after_the_time_limit():
    """μ = 0.2: the rollers slip on it, it stays on the table; refused after 3 s of drawing."""
    loop = _table(0.03, friction=0.2)
    took, seen = _pickup(loop)
    life = loop.loop.lifecycle
    assert took is None and "drawing" in seen
    assert "not drawn in within 3 s" in life.reason, life.reason
    assert loop.scene.object_state().position_m[2] < 0.08  # still on the table


def test_touching_proximals_converge_to_solve_proximal(model):
    """A few Newton steps from 5° away reach solve_proximal's root to 1e-6 rad, both fingers."""
    radius = 0.03
    theta = nominal_grasp("HHx", radius, model).q.copy()
    shape = Sphere(radius)
    pose = pose_from_position(np.array([0.002, 0.0, 0.085]))
    exact = [solve_proximal(model, theta, i, shape, pose) for i in (1, 2)]
    work = theta.copy()
    work[[PROXIMAL_IDX[0], PROXIMAL_IDX[1]]] = np.array(exact) + math.radians(5.0)
    for _ in range(6):
        work[[PROXIMAL_IDX[0], PROXIMAL_IDX[1]]] = touching_proximals(
            model, work, shape, pose, (1, 2)
        )
    assert work[[PROXIMAL_IDX[0], PROXIMAL_IDX[1]]] == pytest.approx(exact, abs=1e-6)


def test_the_rollers_surfaces_move_up_for_opposite_roller_rates(model):
    """HH: the contact surfaces move +Z for roller rates of opposite signs (counter-rotation)."""
    grasp = nominal_grasp("HHx", 0.03, model)
    up = upward_surface_rate(
        model, grasp.q, Sphere(0.03), pin.SE3(np.eye(3), grasp.object_position_G), (1, 2)
    )
    assert up[0] * up[1] < 0.0
    assert np.abs(up) == pytest.approx(
        model.params.roller_radius * math.cos(math.radians(27.2)), rel=0.02
    )
