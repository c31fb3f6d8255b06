"""The prototype compiled kernels give the NumPy path's contacts and rows (numba: optional)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from trajectories import DATA, DT, EVERY, MOTIONS, PLANT_TYPES, SETTINGS, SOFT, R, kinematic

from rollerctl import odometry
from rollerctl.configurations import MODES, coupling_weights, nominal_grasp
from rollerctl.contact import Sphere
from rollerctl.control import Controller, JointState, Target
from rollerctl.control import context as context_mod
from rollerctl.control.context import ContactRows
from rollerctl.exceptions import ContactError
from rollerctl.kinematic_plant import KinematicPlant
from rollerctl.params import FINGERS

ck = pytest.importorskip("rollerctl.control.kernels", exc_type=ImportError)


def _rollers(model, mode: str, offset_m: np.ndarray):
    g = nominal_grasp(mode, 0.02, model)
    model.update(g.q)
    return model.roller_kinematics(), g.object_position_G + offset_m


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize(
    "offset_mm", [(0.0, 0.0, 0.0), (0.4, -0.3, 0.2), (14.0, 0.0, 0.0), (0.0, 14.0, 0.0)]
)
def test_kernels_equal_the_numpy_path(model, mode, offset_mm):
    """Side, rim and end-cap contacts (14 mm off, an unused finger's roller is passed its end)."""
    rollers, centre = _rollers(model, mode, 1e-3 * np.array(offset_mm))
    p, sphere = model.params, Sphere(0.02)
    pose = pin.SE3(np.eye(3), centre)
    want = sphere.contacts_with_rollers(
        pose, rollers.centres_G, rollers.axes_G, p.roller_radius, p.roller_length, FINGERS
    )
    got = ck.sphere_contacts(
        centre, rollers.centres_G, rollers.axes_G, p.roller_radius, p.roller_length, 0.02, FINGERS
    )
    for field in ("point_G", "object_point_G", "normal_G", "gap_m", "axial_m"):
        np.testing.assert_allclose(getattr(got, field), getattr(want, field), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(got.on_side, want.on_side)
    rows = ck.contact_rows(want, rollers.centres_G, rollers.jacobians, centre)
    expected = ContactRows.of(want, rollers, centre).block
    np.testing.assert_allclose(rows.block, expected, rtol=0, atol=1e-14)


def test_kernel_refuses_a_centre_on_a_roller_axis(model):
    rollers, _ = _rollers(model, "VVV", np.zeros(3))
    p = model.params
    with pytest.raises(ContactError, match="finger 2"):
        ck.sphere_contacts(
            rollers.centres_G[1] + 0.001 * rollers.axes_G[1],
            rollers.centres_G,
            rollers.axes_G,
            p.roller_radius,
            p.roller_length,
            0.02,
            FINGERS,
        )


def test_kinematic_loop_with_the_kernels_replays_the_recording(model, monkeypatch):
    """The controller with the three kernels in its path gives the recorded trajectory.

    Within 1e-7, not the 1e-9 of tests/test_trajectories.py: the kernels round differently
    (rows within 1e-18, twist within 1e-13 per call), and the closed loop amplifies that in
    directions the configuration does not control (VVx's R_X moves 2e-8 of 3e-5; PPx's
    joint rates 1.2e-8 through the estimate).
    """

    def contacts(self, pose, centres, axes, radius, length, fingers):
        return ck.sphere_contacts(
            pose.translation, centres, axes, radius, length, self.radius_m, fingers
        )

    def rows(cls, contacts, rollers, centre):
        return ck.contact_rows(contacts, rollers.centres_G, rollers.jacobians, centre)

    monkeypatch.setattr(Sphere, "contacts_with_rollers", contacts)
    monkeypatch.setattr(context_mod.ContactRows, "of", classmethod(rows))
    monkeypatch.setattr(odometry, "twist_from_joint_rates", ck.twist_from_joint_rates)
    recorded = np.load(DATA)
    for mode in MODES:
        got = kinematic(model, mode)[::EVERY]
        np.testing.assert_allclose(got, recorded[f"kin_{mode}"], rtol=0, atol=1e-7)


@pytest.mark.parametrize("mode", MODES)
def test_twist_kernel_equals_the_numpy_path(model, mode):
    """The tiered least squares on each tick's rows of a motion (rank-deficient tiers too)."""
    g = nominal_grasp(mode, R, model)
    ctl = Controller(model, mode, settings=SETTINGS)
    plant = KinematicPlant(model, Sphere(R), g.q, pin.SE3(np.eye(3), g.object_position_G))
    q_dot = np.zeros(9)
    for _ in range(40):
        target = Target(MOTIONS[mode], mode, coupling_weights(mode, MOTIONS[mode]))
        cmd, _ = ctl.step(JointState(plant.theta_rad.copy(), q_dot), target, DT, DT)
        q_dot = cmd.velocity_rad_s
        plant.step(q_dot, DT, PLANT_TYPES.get(mode, SOFT))
        tiers = ctl.last_problem.odometry_rows()
        want = odometry.twist_from_joint_rates(tiers, q_dot)
        np.testing.assert_allclose(ck.twist_from_joint_rates(tiers, q_dot), want, atol=1e-12)
