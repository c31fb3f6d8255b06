"""The hot path's shortcuts compute what the readable code does (speed without new behaviour)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rollerctl.configurations import MODES, nominal_grasp
from rollerctl.contact import Sphere
from rollerctl.controller import CONTROL_ROLES, Role, roller_kinematics
from rollerctl.estimation import fit_centre_to_contacts, fit_sphere_centre
from rollerctl.model import HandModel
from rollerctl.params import NOMINAL_SPHERE


@pytest.fixture(scope="module")
def model() -> HandModel:
    return HandModel()


@pytest.mark.parametrize("mode", MODES)
def test_vectorised_fit_equals_the_contact_fit(model: HandModel, mode: str) -> None:
    """fit_sphere_centre on shared roller placements equals fit_centre_to_contacts."""
    rng = np.random.default_rng(7)
    radius = NOMINAL_SPHERE.radius
    g = nominal_grasp(mode, radius, model)
    used = tuple(i for i, r in CONTROL_ROLES[mode].items() if r is not Role.OPEN)
    checked = 0
    for fingers in {used, used[:2], used[:1]}:
        for _ in range(20):
            theta = g.q + rng.normal(0, 0.01, 9)
            pose = pin.SE3(np.eye(3), g.object_position_G + rng.normal(0, 5e-4, 3))
            model.update(theta)
            c, axis, _ = roller_kinematics(model)
            sel = np.array(fingers) - 1
            fast = fit_sphere_centre(
                radius,
                pose.translation,
                c[sel],
                axis[sel],
                model.params.roller_radius,
                model.params.roller_length,
            )
            ref, gaps = fit_centre_to_contacts(model, theta, Sphere(radius), pose, fingers)
            if fast is None:  # a contact off a roller's side: the exact method is used
                continue
            np.testing.assert_allclose(fast[0], ref.translation, rtol=0, atol=1e-13)
            np.testing.assert_allclose(fast[1], gaps, rtol=0, atol=1e-13)
            checked += 1
    assert checked >= 20


def test_float_cholesky_twist_equals_least_squares() -> None:
    """The odometry's float Cholesky solve gives numpy's least-squares twist (full rank)."""
    from rollerctl.odometry import twist_from_joint_rates

    rng = np.random.default_rng(3)
    for m in (6, 7, 8, 9):
        g_t = rng.normal(size=(m, 6))
        j_h = rng.normal(size=(m, 9))
        theta_dot = rng.normal(size=9)
        nu = twist_from_joint_rates(j_h, g_t, theta_dot)
        ref = np.linalg.lstsq(g_t, j_h @ theta_dot, rcond=None)[0]
        np.testing.assert_allclose(nu, ref, rtol=1e-9, atol=1e-12)


def test_float_cholesky_fallback_solves_and_rejects_rank_deficiency() -> None:
    """The SciPy-less float Cholesky solves a full-rank gram and rejects a singular one."""
    from rollerctl.odometry import _cholesky_solve

    rng = np.random.default_rng(5)
    a = rng.normal(size=(8, 6))
    gram, rhs = a.T @ a, rng.normal(size=6)
    x = _cholesky_solve(gram.tolist(), rhs.tolist(), 1e-9)
    np.testing.assert_allclose(x, np.linalg.solve(gram, rhs), rtol=1e-9, atol=1e-12)
    a[:, 5] = a[:, 4]  # two equal columns: rank 5
    assert _cholesky_solve((a.T @ a).tolist(), rhs.tolist(), 1e-9) is None


class _OtherShape:
    """A sphere that is not a :class:`Sphere`: takes the exact contact method everywhere."""

    def __init__(self, radius_m: float) -> None:
        self.radius_m = radius_m
        self._sphere = Sphere(radius_m)

    def contact_with_roller(self, object_pose_G, roller_pose_G, radius_m, length_m, finger):
        return self._sphere.contact_with_roller(
            object_pose_G, roller_pose_G, radius_m, length_m, finger
        )


@pytest.mark.parametrize("mode", MODES)
def test_float_fast_path_equals_the_exact_contact_path(model: HandModel, mode: str) -> None:
    """A tick on the float sphere path commands what the generic contact method gives."""
    from rollerctl.bench import DT, representative_plant
    from rollerctl.controller import Controller, JointState

    fast = Controller(model, mode)
    exact = Controller(model, mode, shape=_OtherShape(NOMINAL_SPHERE.radius))
    plant, target, types = representative_plant(model, mode)
    q_dot = np.zeros(9)
    for _ in range(15):
        js = JointState(plant.theta_rad.copy(), q_dot)
        cmd, diag = fast.step(js, target, DT)
        cmd_x, diag_x = exact.step(js, target, DT)
        assert diag.status == diag_x.status == "solved"
        np.testing.assert_allclose(
            fast.object_pose_G.translation, exact.object_pose_G.translation, atol=1e-12
        )
        np.testing.assert_allclose(fast.last_problem.A, exact.last_problem.A, atol=1e-12)
        np.testing.assert_allclose(fast.last_problem.b, exact.last_problem.b, atol=1e-12)
        np.testing.assert_allclose(cmd.velocity_rad_s, cmd_x.velocity_rad_s, atol=1e-6)
        q_dot = cmd.velocity_rad_s
        plant.step(q_dot, DT, types)
