"""Transitions in simulation (lockstep): the ones that used to drop the ball or run it off.

Each cell is :func:`rollerctl.evaluation.run_cell`: a settled grasp of the nominal ball,
the switch at zero twist, then one motion of the goal configuration, ground truth from
PyBullet. Before the centring stage (rollerctl.control.centring) HH× → VV× and HHH → VV×
dropped the ball, HH× → VVV did not finish in 5 s; before the turning fingers' spin was
priced as torsional slip, VVV → HHH moved the centre 48 mm.
"""

from __future__ import annotations

import pytest

from rollerctl.evaluation import BOUNDS, Ball, parse_transition, run_cell
from rollerctl.params import NOMINAL_SPHERE

NOMINAL = Ball(NOMINAL_SPHERE.radius, NOMINAL_SPHERE.mass_kg, 1.0)


@pytest.mark.parametrize("cell", ["HHx>VVx", "HHx>PPx", "HHH>VVx", "HHH>PPx", "VVV>HHH"])
def test_the_switch_finishes_keeps_the_ball_and_the_goal_moves_it(cell):
    """Finished within 3 s, every roller on the ball, then the goal's motion within ±5 %."""
    r = run_cell(NOMINAL, parse_transition(cell))
    assert r.ran and not r.dropped and r.held, r
    assert r.transition_s is not None and r.transition_s <= BOUNDS.transition_s, r
    assert r.achieved_pct == pytest.approx(100.0, abs=BOUNDS.achieved_pct), r
    assert r.statuses == ["solved"], r
    assert r.position_error_mm < 1.5, r


@pytest.mark.parametrize(
    ("cell", "planned_mm"), [("HHx>VVx", 18.6), ("HHx>PPx", 18.6), ("VVH>HHx", 6.0)]
)
def test_a_turn_first_brings_the_centre_onto_the_pivot_axes(cell, planned_mm):
    """The centre goes where VV× holds it (18.6 mm below HH×, 6 mm from VVH's), within 3 mm."""
    r = run_cell(NOMINAL, parse_transition(cell))
    assert r.planned_move_mm == pytest.approx(planned_mm, abs=0.5), r
    assert r.centre_move_mm < BOUNDS.centre_move_mm, r


def test_a_switch_into_vvh_ends_off_the_x_axis_at_its_nominal_centre():
    """VVV → VVH: the ball on the X axis is moved 6 mm toward finger 3, VVH's T_Y after it."""
    r = run_cell(NOMINAL, parse_transition("VVV>VVH"))
    assert r.planned_move_mm == pytest.approx(6.0, abs=0.5), r
    assert r.centre_move_mm < 1.0, r
    assert r.achieved_pct == pytest.approx(100.0, abs=BOUNDS.achieved_pct), r


def test_progress_runs_through_the_stages_and_the_goal_is_active_only_at_the_end():
    """HH× → VVH: centre, turn, seat, settle; progress climbs through each quarter."""
    import numpy as np
    from rollerctl.sim.lockstep import Lockstep

    loop = Lockstep("HHx")
    loop.mode = "VVH"
    progress, active = [], []
    for _ in range(2500):  # 5 s
        diag = loop.tick(np.zeros(6))
        progress.append(diag.progress)
        active.append(diag.active)
        if diag.active:
            break
    assert active[-1] and not any(active[:-1])
    assert progress[-1] == 1.0
    assert loop.controller.transition_stages == ("centre", "turn", "seat", "settle")
    for k in range(4):
        assert any(k / 4 < p < (k + 1) / 4 for p in progress), k
    assert min(np.diff(progress)) > -0.05  # no stage starts progress over
    assert loop.controller.goal == "VVH" and loop.controller.settled
