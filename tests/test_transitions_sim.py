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
    ("cell", "planned_mm"),
    [("HHx>VVx", 18.6), ("HHx>PPx", 18.6), ("VVH>HHx", 6.0), ("VVH>VVx", 5.5)],
)
def test_a_turn_first_brings_the_centre_onto_the_pivot_axes(cell, planned_mm):
    """The centre goes where VV× holds it (18.6 mm below HH×, 6 mm from VVH's), within 3 mm."""
    r = run_cell(NOMINAL, parse_transition(cell))
    assert r.planned_move_mm == pytest.approx(planned_mm, abs=0.5), r
    assert r.centre_move_mm < BOUNDS.centre_move_mm, r


@pytest.mark.parametrize(
    ("cell", "radius_m"), [("HHH>VVV", 0.03), ("HHH>VVH", 0.03), ("HHx>VVV", 0.02)]
)
def test_the_centre_is_held_while_fingers_1_and_2_turn(cell, radius_m):
    """Within 3 mm of where the turn started: HHH → VVV at 30 mm moved it 6.8 mm unheld.

    The pivots roll the ball about the line through fingers 1 and 2's contacts, which
    misses the centre when finger 3 turns too or when the fingers lean (3.1 mm at 20 mm).
    """
    r = run_cell(
        Ball(radius_m, NOMINAL_SPHERE.mass_kg, NOMINAL_SPHERE.friction), parse_transition(cell)
    )
    assert r.ran and not r.dropped and r.held, r
    assert r.centre_move_mm < BOUNDS.centre_move_mm, r
    assert r.achieved_pct == pytest.approx(100.0, abs=BOUNDS.achieved_pct), r


@pytest.mark.parametrize("radius_m", [0.03, 0.045])
def test_a_joining_finger_waits_for_the_turn_and_the_estimate_follows_it(radius_m):
    """VV× → HHH: finger 3 stays 1 mm off the ball until the pivots are 3° from their targets.

    It used to meet the ball 10° early and hold it: the ball stopped at 80° while the pivots
    turned on to 90° and the estimate read it turning with them (9.2° off at 30 mm; at
    45 mm the switch never finished).
    """
    r = run_cell(
        Ball(radius_m, NOMINAL_SPHERE.mass_kg, NOMINAL_SPHERE.friction), parse_transition("VVx>HHH")
    )
    assert r.ran and not r.dropped and r.held, r
    assert r.transition_s is not None and r.transition_s <= BOUNDS.transition_s, r
    assert r.orientation_error_deg < BOUNDS.orientation_deg, r


@pytest.mark.parametrize(("radius_m", "friction"), [(0.03, 1.0), (0.045, 0.5)])
def test_finger_3_lets_go_of_two_v_rollers_only_over_them(radius_m, friction):
    """VVH → VV× with a 200 g ball: centred onto fingers 1 and 2's plane before finger 3 opens.

    Let go where VVH holds it (toward finger 3), the ball tipped 34° about the line
    between the two contacts and sank 2.6 mm, the estimate seeing nothing (30 mm, μ 1.0);
    at 45 mm it fell.
    """
    r = run_cell(Ball(radius_m, 0.2, friction), parse_transition("VVH>VVx"))
    assert r.held and not r.dropped, r
    assert r.position_error_mm < 1.0, r
    assert r.orientation_error_deg <= max(BOUNDS.orientation_deg, r.orientation_uncertainty_deg)
    assert r.centre_move_mm < BOUNDS.centre_move_mm, r


def test_a_heavy_ball_keeps_the_switch_s_grip_into_the_goal():
    """VV× → HH× at 20 mm, 200 g, μ 0.5: held through the switch and HH×'s T_Z+ after it.

    The switch's grip (0.45 N·m) fell to HH×'s table (0.12) when it ended, the hold began
    to slew up from there, and the ball fell out.
    """
    r = run_cell(Ball(0.02, 0.2, 0.5), parse_transition("VVx>HHx"))
    assert r.ran and not r.dropped and r.held, r
    assert r.transition_s is not None and r.transition_s <= BOUNDS.transition_s, r
    assert r.achieved_pct == pytest.approx(100.0, abs=BOUNDS.achieved_pct), r
    assert r.statuses == ["solved"], r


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


def test_a_centring_that_times_out_says_so_and_the_status_is_degraded(caplog):
    """HH× → VV× with 0.2 s to centre 18.6 mm: the turn starts, and the warning says why."""
    import logging
    from dataclasses import replace

    import numpy as np
    from rollerctl.sim.lockstep import Lockstep

    loop = Lockstep("HHx")
    transition = loop.controller.transition
    transition.settings = replace(transition.settings, centring_timeout_s=0.2)
    loop.mode = "VVx"
    with caplog.at_level(logging.WARNING, logger="rollerctl.controller"):
        stages = []
        for _ in range(150):  # 0.3 s
            diag = loop.tick(np.zeros(6))
            stages.append(transition.stage)
    assert "centre" in stages and stages[-1] == "turn"
    assert stages.index("turn") * loop.dt_s == pytest.approx(0.2, abs=0.01)
    assert "HHx→VVx: centre stopped" in diag.warning and "mm short after 0.2 s" in diag.warning
    short_mm = float(diag.warning.split("stopped ")[1].split(" mm")[0])
    assert 10.0 < short_mm < 18.0  # 18.6 mm asked, at most 20 mm/s for 0.2 s
    assert loop.loop.stats.warning == diag.warning
    assert sum("centre stopped" in r.getMessage() for r in caplog.records) == 1  # logged once


def test_a_warning_makes_the_controller_status_degraded_with_the_reason():
    """``status/controller``: a transition's warning turns ``ok`` into ``degraded``, in detail."""
    from rollerctl.services.controller import ControllerService, build_parser

    service = ControllerService(build_parser().parse_args([]))
    service.stats.detail = "running"
    assert service.status().state == "ok"
    service.stats.warning = "HHx→VVx: centre stopped 14.2 mm short after 2.0 s"
    status = service.status()
    assert status.state == "degraded"
    assert status.detail.endswith("; warning: HHx→VVx: centre stopped 14.2 mm short after 2.0 s")


def test_a_transition_that_goes_as_planned_leaves_no_warning():
    """HH× → VV× with the default timeout: the centre arrives, no warning at any tick."""
    import numpy as np
    from rollerctl.sim.lockstep import Lockstep

    loop = Lockstep("HHx")
    loop.mode = "VVx"
    warnings = set()
    for _ in range(1500):  # 3 s
        diag = loop.tick(np.zeros(6))
        warnings.add(diag.warning)
        if diag.active:
            break
    assert diag.active and warnings == {""}
    assert loop.controller.transition_stages[0] == "centre"


def test_the_estimate_follows_the_v_to_h_turn_about_x():
    """VV× → HH×: the pivots turn the ball 90° about X; the estimate within 0.5° of it.

    PyBullet's position-controlled pivots report rates 5 % below their motion: an estimate
    integrating the reported rates read 84.8° for the truth's 89.5°.
    """
    import numpy as np
    import pinocchio as pin
    from rollerctl.sim.lockstep import Lockstep

    loop = Lockstep("VVx")
    loop.run(np.zeros(6), 0.1)

    def truth():
        x, y, z, w = loop.scene.object_state().orientation_xyzw
        return pin.Quaternion(w, x, y, z).normalized().matrix()

    truth0, estimate0 = truth(), loop.controller.object_pose_G.rotation.copy()
    loop.mode = "HHx"
    for _ in range(1500):  # 3 s
        if loop.tick(np.zeros(6)).active:
            break
    turned = np.degrees(pin.log3(truth() @ truth0.T))
    estimated = np.degrees(pin.log3(loop.controller.object_pose_G.rotation @ estimate0.T))
    assert abs(turned[0]) > 85.0, turned
    assert np.linalg.norm(estimated - turned) < 0.5, (estimated, turned)
