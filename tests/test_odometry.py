"""Object odometry: twist from joint rates, pose integration, measurement blending."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rollerctl.configurations import nominal_grasp
from rollerctl.contact import Sphere, contacts, pose_from_position
from rollerctl.grasp import ContactType, build_grasp
from rollerctl.odometry import ORIENTATION_DRIFT, Odometry, integrate_pose, twist_from_joint_rates

R = 0.03


def _grasp_rows(model, mode, types):
    g = nominal_grasp(mode, R, model)
    cs = contacts(model, g.q, Sphere(R), pose_from_position(g.object_position_G))
    return build_grasp(model, cs, types, g.object_position_G)


def test_twist_recovered_from_consistent_joint_rates(model):
    """Rates that realise a twist under no slip give that twist back (VVx, soft contacts)."""
    gm = _grasp_rows(model, "VVx", {1: ContactType.SOFT, 2: ContactType.SOFT})
    nu = np.array([0.0, 0.01, 0.0, 0.0, 0.0, 0.4])  # T_Y + R_Z: reachable in VVx
    theta_dot = np.linalg.lstsq(gm.J_h, gm.G_T @ nu, rcond=None)[0]
    assert np.allclose(gm.J_h @ theta_dot, gm.G_T @ nu, atol=1e-10)
    np.testing.assert_allclose(twist_from_joint_rates([(gm.J_h, gm.G_T)], theta_dot), nu, atol=1e-9)


def test_unobservable_direction_taken_from_secondary_rows(model):
    """Two point contacts miss the roll about their line; a support contact's rows fix it."""
    types = {1: ContactType.POINT, 2: ContactType.POINT, 3: ContactType.POINT}
    gm = _grasp_rows(model, "VVH", types)
    prim, sec = slice(0, 6), slice(6, 9)
    # the roll about the line through contacts 1 and 2 (Fig. 5's T_Z with R_X)
    null = np.linalg.svd(gm.G_T[prim])[2][-1]
    nu = 0.01 * null / np.abs(null).max()
    theta_dot = np.linalg.lstsq(gm.J_h, gm.G_T @ nu, rcond=None)[0]
    alone = twist_from_joint_rates([(gm.J_h[prim], gm.G_T[prim])], theta_dot)
    assert np.linalg.norm(alone) < 1e-9 * np.linalg.norm(nu) + 1e-12
    tiers = [(gm.J_h[prim], gm.G_T[prim]), (gm.J_h[sec], gm.G_T[sec])]
    np.testing.assert_allclose(twist_from_joint_rates(tiers, theta_dot), nu, atol=1e-9)


def test_a_later_tier_never_overrides_what_an_earlier_one_observes(model):
    """Contradicting rows in a later tier change only the directions the first leaves open."""
    types = {1: ContactType.POINT, 2: ContactType.POINT, 3: ContactType.POINT}
    gm = _grasp_rows(model, "VVH", types)
    prim, sec = slice(0, 6), slice(6, 9)
    rng = np.random.default_rng(3)
    theta_dot = rng.normal(0, 1, 9)
    first = twist_from_joint_rates([(gm.J_h[prim], gm.G_T[prim])], theta_dot)
    lie = (gm.J_h[sec] + rng.normal(0, 1, gm.J_h[sec].shape), gm.G_T[sec])
    both = twist_from_joint_rates([(gm.J_h[prim], gm.G_T[prim]), lie], theta_dot)
    seen = np.linalg.svd(gm.G_T[prim])[2][:5]  # the five directions contacts 1, 2 observe
    np.testing.assert_allclose(seen @ both, seen @ first, atol=1e-12)
    assert np.linalg.norm(both - first) > 1e-6  # the open direction did change


def test_pose_integration_uses_world_angular_velocity():
    """Integrating ω = (0, 0, 1) rad/s for π/2 s turns X_G into Y_G; the centre moves by v·t."""
    pose = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.09]))
    for _ in range(1000):
        pose = integrate_pose(pose, np.array([0.001, 0, 0, 0, 0, 1.0]), np.pi / 2 / 1000)
    np.testing.assert_allclose(pose.rotation[:, 0], [0.0, 1.0, 0.0], atol=1e-9)
    assert pose.translation[0] == pytest.approx(0.001 * np.pi / 2)


def test_measurement_blend_moves_a_fraction_toward_it():
    """Gain 0.25: a quarter of the way in position and in rotation angle; gain 1 replaces."""
    odo = Odometry(pin.SE3(np.eye(3), np.zeros(3)))
    measured = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.4])), np.array([0.01, 0.0, 0.0]))
    odo.correct(measured, 0.25)
    np.testing.assert_allclose(odo.pose_G.translation, [0.0025, 0, 0], atol=1e-12)
    np.testing.assert_allclose(pin.log3(odo.pose_G.rotation), [0, 0, 0.1], atol=1e-12)
    odo.correct(measured, 1.0)
    assert np.allclose(odo.pose_G.homogeneous, measured.homogeneous)


def test_the_orientation_uncertainty_grows_with_the_slip_the_joints_see():
    """Two spin readings of one rotation that disagree: the uncertainty grows by it.

    The estimate takes their mean; where they agree, the uncertainty grows by the drift only.
    """
    first = (np.eye(6)[:5], np.eye(6)[:5])  # five directions observed, R_Z not
    J_spin = np.array([[0.0] * 5 + [1.0, 0.0], [0.0] * 5 + [0.0, 1.0]])  # two joints' spin
    G_spin = np.array([[0.0] * 5 + [1.0], [0.0] * 5 + [1.0]])  # both read R_Z
    odometry = Odometry(pin.SE3.Identity())
    dt = 0.01
    nu = odometry.integrate([(np.pad(first[0], ((0, 0), (0, 1))), first[1]), (J_spin, G_spin)],
                            np.array([0, 0, 0, 0, 0, 0.3, 0.1]), dt)  # fmt: skip
    assert nu[5] == pytest.approx(0.2)  # the mean of the two readings
    slip = np.hypot(0.1, 0.1)  # |(0.3, 0.1) − (0.2, 0.2)|
    expected = (slip + ORIENTATION_DRIFT * 0.2) * dt
    assert odometry.orientation_uncertainty_rad == pytest.approx(expected)
    odometry.integrate([(np.pad(first[0], ((0, 0), (0, 1))), first[1]), (J_spin, G_spin)],
                       np.array([0, 0, 0, 0, 0, 0.2, 0.2]), dt)  # fmt: skip
    expected += ORIENTATION_DRIFT * 0.2 * dt  # they agree: the drift only
    assert odometry.orientation_uncertainty_rad == pytest.approx(expected)
    odometry.correct(pin.SE3.Identity(), gain=0.25)  # a measured pose takes back its share
    assert odometry.orientation_uncertainty_rad == pytest.approx(0.75 * expected)
    odometry.reset(pin.SE3.Identity())
    assert odometry.orientation_uncertainty_rad == 0.0
