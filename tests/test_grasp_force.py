"""Grip force: the documented rule, the friction-cone QP and the efforts it commands."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollerctl.configurations import MODES, configuration, nominal_grasp
from rollerctl.control import Controller, JointState, Target
from rollerctl.exceptions import NoGrasp
from rollerctl.grasp_force import (
    GRAVITY_G,
    IDLE_PROXIMAL_EFFORT,
    STANDARD_GRAVITY,
    grip_table,
    nominal_grip,
    rule_normal_force,
)
from rollerctl.model import PROXIMAL_IDX
from rollerctl.params import NOMINAL_SPHERE, PROXIMAL

MASS, MU = NOMINAL_SPHERE.mass_kg, NOMINAL_SPHERE.friction


def test_rule_for_the_nominal_sphere():
    """0.05 kg, μ 0.8, margin 2: 0.613 N per contact with two contacts, 0.409 N with three."""
    for n in (2, 3):  # the friction the rule's forces can mobilise is margin × the weight
        capacity = n * MU * rule_normal_force(MASS, MU, n)
        assert capacity == pytest.approx(2.0 * MASS * STANDARD_GRAVITY)
    assert rule_normal_force(MASS, MU, 2) == pytest.approx(0.6129, abs=1e-4)
    assert rule_normal_force(MASS, MU, 3) == pytest.approx(0.4086, abs=1e-4)
    with pytest.raises(ValueError):
        rule_normal_force(MASS, 0.0, 2)


@pytest.mark.parametrize("mode", MODES)
def test_qp_forces_balance_twice_the_weight_inside_the_cones(model, mode):
    """Σf = −2 m g, Σ d × f = 0, every force inside its (true) friction cone."""
    gf = nominal_grip(mode, "qp", model)
    g = nominal_grasp(mode, NOMINAL_SPHERE.radius, model)
    assert set(gf.forces_G) == set(configuration(mode).used)
    total = sum(gf.forces_G.values())
    np.testing.assert_allclose(total, -2.0 * MASS * GRAVITY_G, atol=1e-6)
    from rollerctl.contact import Sphere, contacts, pose_from_position

    cs = contacts(
        model, g.q, Sphere(NOMINAL_SPHERE.radius), pose_from_position(g.object_position_G)
    )
    moment = sum(np.cross(cs[i].point_G - g.object_position_G, f) for i, f in gf.forces_G.items())
    np.testing.assert_allclose(moment, 0.0, atol=1e-7)
    for i, f in gf.forces_G.items():
        fn = float(cs[i].normal_G @ f)
        ft = np.linalg.norm(f - fn * cs[i].normal_G)
        assert fn >= -1e-7
        assert ft <= MU * fn + 1e-7


def test_vvv_needs_more_than_the_rule_on_fingers_1_and_2(model):
    """VVV: finger 3's push along −Y is carried by friction at 1, 2: the rule's share is short."""
    qp = nominal_grip("VVV", "qp", model)
    rule = rule_normal_force(MASS, MU, 3)
    assert qp.normal_N[1] > 1.5 * rule and qp.normal_N[2] > 1.5 * rule
    # VVx: two opposed horizontal contacts; the pyramid is inscribed (μ cos(π/8)), so the
    # QP asks the rule's force divided by cos(π/8) (a 0.2 kg ball: above the idle floor).
    vvx = nominal_grip("VVx", "qp", model, mass_kg=0.2)
    expected = rule_normal_force(0.2, MU, 2) / math.cos(math.pi / 8)
    assert vvx.normal_N[1] == pytest.approx(expected, rel=1e-4)


def test_every_finger_pushes_at_least_its_idle_effort_and_the_others_hold_it(model):
    """VVV at μ 0.5: fingers 1 and 2 press harder than the idle effort, to hold finger 3's push.

    Finger 3 pushes the ball along −Y with its idle effort's force; with the idle effort on
    1 and 2 as well, their friction could not hold it and the ball slid out at rest.
    """
    gf = nominal_grip("VVV", "qp", model, friction=0.5)
    assert gf.proximal_effort[3] == pytest.approx(IDLE_PROXIMAL_EFFORT, rel=1e-6)
    held = 2 * 0.5 * math.cos(math.pi / 8) * min(gf.normal_N[1], gf.normal_N[2])
    assert held >= gf.normal_N[3] - 1e-6  # the pyramids of 1 and 2 carry finger 3's push
    assert gf.proximal_effort[1] > 1.2 * IDLE_PROXIMAL_EFFORT


def test_efforts_are_clamped_to_the_xm430_limit(model):
    """A 20 kg object asks more than the XM430 gives: the effort is clamped to 4.1 N·m."""
    heavy = nominal_grip("VVx", "qp", model, mass_kg=20.0)
    for i in (1, 2):
        assert abs(heavy.torque[PROXIMAL_IDX[i - 1]]) > PROXIMAL.effort
        assert heavy.proximal_effort[i] == pytest.approx(PROXIMAL.effort)
    light = nominal_grip("VVx", "qp", model)
    assert light.proximal_effort[3] == IDLE_PROXIMAL_EFFORT  # finger 3 touches nothing
    assert all(IDLE_PROXIMAL_EFFORT <= e <= PROXIMAL.effort for e in light.proximal_effort.values())


def test_heavier_objects_need_proportionally_more_torque(model):
    """Forces and torques scale with the mass (linear in the load when no floor binds)."""
    a = nominal_grip("VVx", "qp", model, mass_kg=0.5)
    b = nominal_grip("VVx", "qp", model, mass_kg=1.0)
    np.testing.assert_allclose(b.torque, 2.0 * a.torque, rtol=1e-3, atol=1e-6)
    assert b.torque[0] / (1.0 * STANDARD_GRAVITY) > 0.01  # a lever of centimetres


def test_controller_commands_the_grip_table(model):
    """The command's effort limits are the active configuration's grip (heavy object)."""
    table = grip_table(model, mass_kg=5.0)
    ctl = Controller(model, "VVx", grip=table)
    g = nominal_grasp("VVx", NOMINAL_SPHERE.radius, model)
    cmd, _ = ctl.step(JointState(g.q, np.zeros(9)), Target(np.zeros(6), "VVx"), 0.001, 0.001)
    np.testing.assert_allclose(cmd.effort, table["VVx"])
    assert cmd.effort[0] > IDLE_PROXIMAL_EFFORT


def test_a_transition_commands_the_larger_grip_of_source_and_goal(model):
    """VVx → HHx (pivots turn 90°): while it runs, each effort is max(source, goal)."""
    table = grip_table(model, mass_kg=5.0)
    table["HHx"] = table["HHx"].copy()
    table["HHx"][PROXIMAL_IDX[0]] = table["VVx"][PROXIMAL_IDX[0]] + 0.5  # goal larger here
    table["HHx"][PROXIMAL_IDX[1]] = table["VVx"][PROXIMAL_IDX[1]] - 0.01  # source larger here
    ctl = Controller(model, "VVx", grip=table)
    g = nominal_grasp("VVx", NOMINAL_SPHERE.radius, model)
    cmd, diag = ctl.step(JointState(g.q, np.zeros(9)), Target(np.zeros(6), "HHx"), 0.001, 0.001)
    assert not diag.active and diag.goal == "HHx"
    np.testing.assert_allclose(cmd.effort, np.maximum(table["VVx"], table["HHx"]))
    assert cmd.effort[PROXIMAL_IDX[0]] == table["HHx"][PROXIMAL_IDX[0]]
    assert cmd.effort[PROXIMAL_IDX[1]] == table["VVx"][PROXIMAL_IDX[1]]


def test_fixed_effort_limits_override_the_table(model):
    """``effort_limits=`` (one vector) is commanded in every configuration."""
    fixed = np.array(model.effort_limit, dtype=float)
    fixed[PROXIMAL_IDX] = 0.3
    ctl = Controller(model, "VVV", effort_limits=fixed)
    g = nominal_grasp("VVV", NOMINAL_SPHERE.radius, model)
    cmd, _ = ctl.step(JointState(g.q, np.zeros(9)), Target(np.zeros(6), "VVV"), 0.001, 0.001)
    np.testing.assert_allclose(cmd.effort, fixed)


@pytest.mark.parametrize("radius_m", [0.020, 0.045])
def test_grip_table_exists_across_the_size_range(model, radius_m):
    """20 and 45 mm: every configuration has a grip, within the actuator limits."""
    table = grip_table(model, radius_m, 0.2, 0.5)
    assert set(table) == set(MODES)
    for effort in table.values():
        assert np.all(effort[PROXIMAL_IDX] <= PROXIMAL.effort)
        assert np.all(effort[PROXIMAL_IDX] >= IDLE_PROXIMAL_EFFORT)


def test_grip_table_refuses_a_sphere_naming_every_configuration_it_cannot_hold(model):
    """A 100 mm ball: one NoGrasp that names each configuration and the joint out of range."""
    with pytest.raises(NoGrasp) as info:
        grip_table(model, 0.100)
    assert set(info.value.failures) == set(MODES)
    assert "proximal_1 at" in str(info.value) and "100 mm" in str(info.value)
