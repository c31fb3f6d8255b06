"""Hand Jacobian and grasp matrix against finite differences of the real rigid motions."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rollerctl.configurations import nominal_grasp
from rollerctl.contact import Contact, Sphere, contacts
from rollerctl.grasp import (
    ContactType,
    GraspModel,
    build_grasp,
    contact_frame,
    selection,
)
from rollerctl.model import HandModel
from rollerctl.params import FINGERS

ALL_POINT = dict.fromkeys(FINGERS, ContactType.POINT)
MIXED = {1: ContactType.POINT, 2: ContactType.SOFT, 3: ContactType.SUPPORT}


def grasp_at(
    model: HandModel, name: str, types: dict[int, ContactType], orientation: np.ndarray
) -> tuple[np.ndarray, pin.SE3, dict[int, Contact], GraspModel]:
    """A nominal grasp, the object pose (with ``orientation``), contacts and grasp model."""
    g = nominal_grasp(name, model=model)
    theta = g.q.copy()
    theta[[2, 5, 8]] = [0.4, -1.1, 2.0]  # roller angles do not change the geometry
    pose = pin.SE3(orientation, g.object_position_G.copy())
    cs = contacts(model, theta, Sphere(g.radius_m), pose)
    return theta, pose, cs, build_grasp(model, cs, types, pose.translation)


def rollers_fd(model: HandModel, theta: np.ndarray, theta_dot: np.ndarray, finger: int, point_G):
    """[v; ω] of the roller's material point at ``point_G`` by central differences along θ̇."""
    model.update(theta)
    local = model.roller_placement(finger).actInv(point_G)
    eps = 1e-6
    out = []
    for s in (1.0, -1.0):
        model.update(theta + s * eps * theta_dot)
        m = model.roller_placement(finger).copy()
        out.append((m.act(local), m.rotation))
    v = (out[0][0] - out[1][0]) / (2 * eps)
    w = pin.log3(out[0][1] @ out[1][1].T) / (2 * eps)
    model.update(theta)
    return np.concatenate((v, w))


def moved_pose(pose: pin.SE3, twist_G: np.ndarray, eps: float) -> pin.SE3:
    """Object pose after ``exp`` of the twist (centre velocity, ω, both in G) for time eps."""
    body = np.concatenate((pose.rotation.T @ twist_G[:3], pose.rotation.T @ twist_G[3:]))
    return pose * pin.exp6(pin.Motion(eps * body))


@pytest.mark.parametrize("name", ["VVH", "HHH", "VVV"])
def test_hand_jacobian_matches_material_point_velocity(model: HandModel, name: str) -> None:
    """J_h θ̇ equals the selected components of the roller material point's FD velocity."""
    rng = np.random.default_rng(7)
    theta, _, cs, gm = grasp_at(model, name, MIXED, np.eye(3))
    for _ in range(5):
        theta_dot = rng.normal(size=9)
        model.update(theta)
        jh = gm.J_h @ theta_dot
        for i in FINGERS:
            fd = rollers_fd(model, theta, theta_dot, i, cs[i].point_G)
            h = selection(MIXED[i], contact_frame(cs[i].normal_G))
            assert np.allclose(jh[gm.rows[i]], h @ fd, atol=1e-8, rtol=0.0)
            assert np.linalg.norm(h @ fd) > 1e-3  # the check is not vacuous


def test_grasp_matrix_matches_rigid_body_velocity_field(model: HandModel) -> None:
    """Gᵀ ν equals the selected components of the object's material-point FD velocity."""
    rng = np.random.default_rng(8)
    orientation = pin.exp3(np.array([0.3, -0.5, 0.9]))
    _, pose, cs, gm = grasp_at(model, "VVH", MIXED, orientation)
    eps = 1e-6
    for _ in range(10):
        twist = rng.normal(size=6) * np.array([0.05, 0.05, 0.05, 1.0, 1.0, 1.0])
        gt = gm.G_T @ twist
        for i in FINGERS:
            local = pose.actInv(cs[i].point_G)
            plus, minus = moved_pose(pose, twist, eps), moved_pose(pose, twist, -eps)
            v = (plus.act(local) - minus.act(local)) / (2 * eps)
            w = pin.log3(plus.rotation @ minus.rotation.T) / (2 * eps)
            h = selection(MIXED[i], contact_frame(cs[i].normal_G))
            assert np.allclose(gt[gm.rows[i]], h @ np.concatenate((v, w)), atol=1e-9, rtol=0.0)
    # G maps a unit normal force at contact k to the wrench [n; (p − o) × n] at the centre.
    n = cs[3].normal_G
    col = gm.G[:, gm.rows[3].start]
    assert np.allclose(col, np.concatenate((n, np.cross(cs[3].point_G - pose.translation, n))))


def _gaps(model: HandModel, theta: np.ndarray, pose: pin.SE3, fingers, radius: float):
    cs = contacts(model, theta, Sphere(radius), pose, fingers=fingers)
    return np.array([cs[i].gap_m for i in fingers])


@pytest.mark.parametrize(
    ("name", "kind"),
    [("HHx", ContactType.POINT), ("VVV", ContactType.SOFT), ("VVH", ContactType.SUPPORT)],
)
def test_step_along_constraint_keeps_contact_to_second_order(
    model: HandModel, name: str, kind: ContactType
) -> None:
    """A step ε along null([J_h, −Gᵀ]) leaves gaps O(ε²): halving ε quarters them."""
    g = nominal_grasp(name, model=model)
    used = _used(name)
    theta, pose, _, gm = grasp_at(model, name, dict.fromkeys(used, kind), np.eye(3))
    a = np.hstack((gm.J_h, -gm.G_T))
    _, s, vt = np.linalg.svd(a)
    rank = int(np.sum(s > 1e-10 * s[0]))
    null = vt[rank:].T
    rng = np.random.default_rng(9)
    z = null @ rng.normal(size=null.shape[1])
    z /= np.linalg.norm(z)
    assert np.linalg.norm(a @ z) < 1e-12
    assert np.linalg.norm(z[9:]) > 1e-3  # the object moves
    z_off = z + 0.3 * vt[0]  # a step violating the constraint, for contrast

    def gap_after(step: np.ndarray, eps: float) -> float:
        th = theta + eps * step[:9]
        moved = moved_pose(pose, step[9:], eps)
        return float(np.max(np.abs(_gaps(model, th, moved, used, g.radius_m))))

    eps = 2e-3
    ratio = gap_after(z, eps) / gap_after(z, eps / 2)
    assert 3.5 < ratio < 4.5, ratio
    ratio_off = gap_after(z_off, eps) / gap_after(z_off, eps / 2)
    assert 1.8 < ratio_off < 2.2, ratio_off  # first order off the constraint
    assert gap_after(z, eps) < 0.05 * gap_after(z_off, eps)


def _used(name: str) -> tuple[int, ...]:
    return tuple(i + 1 for i, ch in enumerate(name) if ch != "x")


def test_soft_adds_exactly_the_spin_row(model: HandModel) -> None:
    """SOFT rows are the POINT rows plus one row: the spin n·ω of the roller and the object."""
    _, pose, cs, point = grasp_at(model, "VVV", ALL_POINT, np.eye(3))
    soft = build_grasp(model, cs, dict.fromkeys(FINGERS, ContactType.SOFT), pose.translation)
    assert point.J_h.shape == (9, 9) and soft.J_h.shape == (12, 9)
    for i in FINGERS:
        p, s = point.rows[i], soft.rows[i]
        assert s.stop - s.start == 4 and p.stop - p.start == 3
        assert np.array_equal(soft.J_h[s][:3], point.J_h[p])
        assert np.array_equal(soft.G_T[s][:3], point.G_T[p])
        n = cs[i].normal_G
        assert np.allclose(soft.J_h[s][3], n @ model.roller_jacobian(i)[3:], atol=1e-15)
        assert np.allclose(soft.G_T[s][3], np.concatenate((np.zeros(3), n)), atol=1e-15)


def test_support_keeps_only_the_normal_row(model: HandModel) -> None:
    """SUPPORT has one row per contact: the POINT contact's normal (third) row."""
    _, pose, cs, point = grasp_at(model, "VVH", ALL_POINT, np.eye(3))
    support = build_grasp(model, cs, dict.fromkeys(FINGERS, ContactType.SUPPORT), pose.translation)
    assert support.J_h.shape == (3, 9) and support.G_T.shape == (3, 6)
    for i in FINGERS:
        row = support.rows[i]
        assert row.stop - row.start == 1
        assert np.allclose(support.J_h[row][0], point.J_h[point.rows[i]][2], atol=1e-15)
        assert np.allclose(support.G_T[row][0], point.G_T[point.rows[i]][2], atol=1e-15)
        n, p = cs[i].normal_G, cs[i].point_G
        expected = np.concatenate((n, np.cross(p - pose.translation, n)))
        assert np.allclose(support.G_T[row][0], expected, atol=1e-15)
