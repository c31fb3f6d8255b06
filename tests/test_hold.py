"""The grip where the object is, and the workspace edge (rollerctl.control.hold).

The static checks build the contacts of a nominal grasp with the object moved; the closed
loops step PyBullet (lockstep) and push the ball along a pure axis until the edge.
"""

from __future__ import annotations

import numpy as np
import pytest

from rollerctl.configurations import configuration, nominal_grasp
from rollerctl.contact import Sphere, contacts, pose_from_position, solve_proximal
from rollerctl.exceptions import SolverError
from rollerctl.grasp_force import grip_table, hold_grip
from rollerctl.model import PROXIMAL_IDX, HandModel
from rollerctl.params import NOMINAL_SPHERE
from services.control_loop import limited_axes

R = NOMINAL_SPHERE.radius
MASS = NOMINAL_SPHERE.mass_kg
MU = NOMINAL_SPHERE.friction
TORSION = NOMINAL_SPHERE.torsional_friction_m


def _hold_moved(model: HandModel, name: str, offset_G: np.ndarray, most: float = 0.5):
    """hold_grip at ``name``'s nominal grasp with the object moved by ``offset_G`` [m]."""
    grasp = nominal_grasp(name, R, model)
    used = configuration(name).used
    least = grip_table(model, R, MASS, MU)[name][PROXIMAL_IDX[[i - 1 for i in used]]]
    centre = grasp.object_position_G + offset_G
    pose = pose_from_position(centre)
    q = grasp.q.copy()
    for i in used:  # the fingers closed onto the moved object
        q[PROXIMAL_IDX[i - 1]] = solve_proximal(model, q, i, Sphere(R), pose)
    cs = contacts(model, q, Sphere(R), pose, used)
    return hold_grip(model, cs, centre, MASS, MU, TORSION, least, most)


def test_vvx_off_centre_needs_a_harder_squeeze(model: HandModel) -> None:
    """Along VVx's Y the weight's moment about the contacts' line is torsional friction's.

    The contacts lie between the roller axes and the centre, r/(R + r) of the way: moved y
    along Y, the weight (× the margin 2) has an arm of y·R/(R + r) about the line through
    them, carried by two contacts at ``TORSION`` newton-metres per newton of normal force.
    The table's 0.1 N·m holds that up to about 5 mm; past the ceiling, nothing holds.
    """
    effort = {
        y: _hold_moved(model, "VVx", np.array([0.0, y, 0.0])).effort[PROXIMAL_IDX[0]]
        for y in (0.0, 0.005, 0.01, 0.015)
    }
    assert effort[0.0] == pytest.approx(0.1, abs=1e-3)
    assert effort[0.005] == pytest.approx(0.1, abs=1e-3)
    assert 0.1 < effort[0.01] < effort[0.015]
    r = model.params.roller_radius
    arm_m = 0.01 * R / (R + r)
    normal_N = 2.0 * MASS * 9.80665 * arm_m / (2.0 * TORSION)
    lever_m = model.params.a  # the normal's moment arm about the proximal axis
    assert effort[0.01] == pytest.approx(normal_N * lever_m, rel=0.1)
    with pytest.raises(SolverError):
        _hold_moved(model, "VVx", np.array([0.0, 0.015, 0.0]), most=0.2)


def test_hhx_squeeze_pops_the_ball_up(model: HandModel) -> None:
    """HHx holds the ball from below; moved up, the contacts tilt past the friction cone.

    A current-limited finger pushes with its whole effort: from some height the squeeze
    lifts a light load out, whatever the grip (no ceiling helps).
    """
    for z in (-0.01, 0.0, 0.004, 0.008):
        _hold_moved(model, "HHx", np.array([0.0, 0.0, z]))
    with pytest.raises(SolverError):
        _hold_moved(model, "HHx", np.array([0.0, 0.0, 0.012]), most=4.0)


@pytest.mark.parametrize(
    ("mode", "axis", "sign", "at_least_mm"),
    [("VVx", 1, 1.0, 12.0), ("HHx", 2, 1.0, 6.0), ("VVV", 1, -1.0, 12.0), ("HHH", 2, 1.0, 3.0)],
)
def test_a_push_stops_at_the_workspace_edge_and_says_so(
    mode: str, axis: int, sign: float, at_least_mm: float
) -> None:
    """Pushed along a pure axis for 4 s at 10 mm/s, the ball stops held, reported limited.

    Without the hold, VVx T_Y+ swung the ball down about the contacts' line after 11.6 mm
    (it fell 31 mm before the joints saw it), HHx T_Z+ lost both fingers after 12.6 mm,
    VVV T_Y− lost finger 3 after 15.5 mm, HHH T_Z+ lost finger 3 after 7.4 mm.
    """
    from sim.lockstep import Lockstep

    loop = Lockstep(mode)
    try:
        loop.run(np.zeros(6), 0.3)
        start = np.array(loop.scene.object_state().position_m)
        twist = np.zeros(6)
        twist[axis] = sign * 0.01
        reports = set()
        for _ in range(2000):
            diag = loop.tick(twist)
            assert loop.controller.fault is None, loop.controller.fault
            if diag is not None and diag.status == "solved":
                reports.add(limited_axes(twist, diag))
        moved = np.array(loop.scene.object_state().position_m) - start
        used = set(configuration(mode).used)
        touching = {c.finger for c in loop.scene.contacts() if c.distance_m < 1e-3}
    finally:
        loop.scene.close()
    axis_name = "T_" + "XYZ"[axis]
    assert used <= touching
    assert sign * 1e3 * moved[axis] > at_least_mm  # it went somewhere before the edge
    assert abs(1e3 * moved[2 if axis != 2 else 1]) < 2.0  # and did not fall or wander
    assert any(f"{axis_name} at" in r and "workspace edge" in r for r in reports), reports


def test_the_look_ahead_covers_the_braking_distance() -> None:
    """Slow, 2 mm ahead; at speed, what the command covers in 20 ms plus its braking."""
    from rollerctl.control.controller import Controller

    hold = Controller(HandModel(), "VVV").hold
    assert hold.lookahead(0.01) == pytest.approx(0.002)
    # 0.11 m/s (VVV's bound): 2.2 mm in 20 ms + 0.3 mm braking at 20 m/s²
    assert hold.lookahead(0.11) == pytest.approx(0.11 * 0.02 + 0.11**2 / 40.0)
    assert hold.lookahead(0.49) > 0.015


def test_a_given_grip_is_used_as_it_is() -> None:
    """A fixed grip (``effort_limits``) is not raised: the hold is the default table's."""
    from rollerctl.control.controller import Controller
    from rollerctl.grasp_force import uniform_grip

    model = HandModel()
    fixed = Controller(model, "VVx", effort_limits=uniform_grip(model, 0.1))
    assert fixed.hold is None
    assert Controller(model, "VVx").hold is not None
