"""The twist the QP tracks: bounded per configuration, slewed, and the clipping reported."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rollerctl.configurations import nominal_grasp
from rollerctl.contact import Sphere
from rollerctl.control import DEFAULT_SETTINGS
from rollerctl.control.twist_shaping import TwistShaper, speed_bound
from rollerctl.params import NOMINAL_SPHERE

BOUND = np.array([0.1, 0.1, 0.05, 2.0, 2.0, np.inf])


def shaper() -> TwistShaper:
    return TwistShaper(lambda name: BOUND, DEFAULT_SETTINGS)


def test_a_twist_beyond_the_bound_is_clipped_and_named():
    s = shaper()
    for _ in range(200):
        out = s.shape(np.array([0.3, 0.0, -0.01, 0.0, 0.0, 9.0]), "VVV", 0.002)
    np.testing.assert_allclose(out, [0.1, 0.0, -0.01, 0.0, 0.0, 9.0])
    assert s.clipped == "T_X 0.300 → 0.100 m/s"


def test_the_tracked_twist_speeds_up_and_slows_down_at_most_the_limits():
    s = shaper()
    settings = DEFAULT_SETTINGS
    accel = np.array([settings.max_linear_accel_m_s2] * 3 + [settings.max_angular_accel_rad_s2] * 3)
    decel = np.array([settings.max_linear_decel_m_s2] * 3 + [settings.max_angular_decel_rad_s2] * 3)
    command = np.array([0.05, 0.0, 0.0, 0.0, 0.0, 1.0])
    first = s.shape(command, "VVV", 0.002)
    np.testing.assert_allclose(first, accel * 0.002 * (command != 0))
    for _ in range(100):
        s.shape(command, "VVV", 0.002)
    np.testing.assert_allclose(s.twist, command)
    down = s.shape(np.zeros(6), "VVV", 0.002)
    np.testing.assert_allclose(down, command - decel * 0.002 * (command != 0))
    reverse = s.shape(-command, "VVV", 0.002)  # through zero at the decel limit
    np.testing.assert_allclose(reverse, [-0.03, 0, 0, 0, 0, -0.2])
    slow = np.array([0.005, 0.0, 0.0, 0.0, 0.0, 0.2])
    s.reset()
    for _ in range(100):
        s.shape(slow, "VVV", 0.002)
    assert not s.shape(np.zeros(6), "VVV", 0.002).any()  # a slow motion stops in one tick
    assert s.clipped == ""
    s.reset()
    assert not s.twist.any()


def test_each_configuration_is_bounded_once():
    asked = []
    s = TwistShaper(lambda name: asked.append(name) or BOUND, DEFAULT_SETTINGS)
    for name in ("VVV", "VVV", "HHx", "VVV"):
        s.shape(np.zeros(6), name, 0.002)
    assert asked == ["VVV", "HHx"]


@pytest.mark.parametrize("name", ["HHx", "VVV"])
def test_the_bound_is_where_the_first_joint_reaches_its_velocity_limit(model, name):
    """A twist at bound / fraction along an axis needs one joint at its velocity limit."""
    from rollerctl.configurations import coupling_weights
    from rollerctl.control.interface import ControllerState, Target
    from rollerctl.control.problem import build_problem
    from rollerctl.control.solvers import make_solver

    settings = replace(DEFAULT_SETTINGS, twist_bound_fraction=1.0)
    shape = Sphere(NOMINAL_SPHERE.radius)
    grasp = nominal_grasp(name, NOMINAL_SPHERE.radius, model)
    bound = speed_bound(model, shape, settings, grasp)
    produced = np.flatnonzero(np.isfinite(bound))
    assert len(produced) >= 2  # HH×: T_X, T_Z, R_Y; VVV: T_X, T_Y, R_Z
    import pinocchio as pin

    state = ControllerState(grasp.q, pin.SE3(np.eye(3), grasp.object_position_G), name, shape)
    solver = make_solver(settings)
    rest = solver.solve(build_problem(model, state, Target(np.zeros(6), name), 0.002, settings)).x
    for axis in produced:
        twist = np.zeros(6)
        twist[axis] = 0.5 * bound[axis]  # inside the box: the QP is not clipped by it
        target = Target(twist, name, coupling_weights(name, twist))
        x = solver.solve(build_problem(model, state, target, 0.002, settings)).x
        ratio = np.abs(x[:9] - rest[:9]) / model.velocity_limit_rad_s
        assert ratio.max() == pytest.approx(0.5, rel=0.02)


def test_a_fast_command_is_clipped_and_the_ball_stays_in_the_hand():
    """HH× T_X at 0.49 m/s for 0.1 s, inside the protocol's bound: clipped, ramped, held.

    A step of it threw the ball out of the hand while the status said ``solved``.
    """
    from rollerctl.sim.lockstep import Lockstep

    loop = Lockstep("HHx")
    start = loop.scene.object_state().position_m.copy()
    twist = np.array([0.49, 0.0, 0.0, 0.0, 0.0, 0.0])
    statuses = {loop.tick(twist).status for _ in range(50)}
    statuses |= {loop.tick(np.zeros(6)).status for _ in range(250)}
    assert statuses == {"solved"}
    assert loop.loop.stats.twist_clipped_ticks == 50
    moved = loop.scene.object_state().position_m - start
    estimate = loop.controller.object_pose_G.translation - start
    assert 0.01 < moved[0] < 0.03 and abs(moved[2]) < 0.003
    np.testing.assert_allclose(estimate, moved, atol=1e-3)


def test_a_ball_thrown_out_is_found_lost_once_the_motion_stops(unshaped):
    """Unshaped, the same step throws the ball out: the loss is reported within 0.2 s of rest.

    At rest the squeezing finger runs onto its target. It used to stay ``solved``: the
    finger that last yielded kept every finger from being judged.
    """
    from rollerctl.sim.lockstep import Lockstep

    loop = Lockstep("HHx", settings=unshaped, grip_effort=0.1)  # fixed: no workspace edge
    twist = np.array([0.49, 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(50):
        loop.tick(twist)
    faults = [k for k in range(250) if loop.tick(np.zeros(6)).status.startswith("fault")]
    assert loop.scene.object_state().position_m[2] < -0.02  # the ball has fallen
    assert faults and faults[0] * loop.dt_s <= 0.2


def test_a_clipped_twist_makes_the_controller_status_degraded_with_the_axes():
    from rollerctl.services.controller import ControllerService, build_parser

    service = ControllerService(build_parser().parse_args([]))
    service.stats.detail = "running"
    assert service.status().state == "ok"
    service.stats.clipped = "T_X 0.490 → 0.284 m/s"
    service.stats.twist_clipped_ticks = 7
    status = service.status()
    assert status.state == "degraded"
    assert "; clipped: T_X 0.490 → 0.284 m/s (the speed bound of VVV)" in status.detail
    assert status.counters["twist_clipped_ticks"] == 7
