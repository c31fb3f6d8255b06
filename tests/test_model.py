"""The Pinocchio hand model against the paper's Table III, computed independently here."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from rollerctl import urdf
from rollerctl.model import PIVOT_IDX, PROXIMAL_IDX, ROLLER_IDX, HandModel, index_of
from rollerctl.params import FINGERS, HAND, JOINT_NAMES, joint_name, limits_of


def rot_x(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def homogeneous(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


X, Y, Z = np.eye(3)


def table_iii(finger: int, theta_a: float, theta_b: float, theta_c: float) -> dict[str, np.ndarray]:
    """G→A_i, G→B_i, G→C_i of Table III with the parameters of rollerctl.params.HAND."""
    p = HAND
    g_a = {
        1: homogeneous(rot_y(theta_a), -p.d[1] * X),
        2: homogeneous(rot_z(math.pi) @ rot_y(theta_a), p.d[2] * X),
        3: homogeneous(rot_z(-math.pi / 2) @ rot_y(theta_a), p.d[3] * Y),
    }[finger]
    a_b = homogeneous(rot_x(theta_b), p.a * Z)
    b_c = homogeneous(rot_z(theta_c), p.b * X + p.c * Y)
    return {"A": g_a, "B": g_a @ a_b, "C": g_a @ a_b @ b_c}


def random_theta(rng: np.random.Generator, model: HandModel) -> np.ndarray:
    theta = rng.uniform(model.lower_rad.clip(-1.0), model.upper_rad.clip(max=1.0))
    theta[ROLLER_IDX] = rng.uniform(-4 * math.pi, 4 * math.pi, size=3)
    return theta


def test_placements_equal_table_iii(model: HandModel) -> None:
    """Frames A_i, B_i, C_i from Pinocchio equal Table III's chain for random angles (1e-9)."""
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(50):
        theta = random_theta(rng, model)
        # Also beyond the limits: the transforms hold for any angle.
        theta[PROXIMAL_IDX] += rng.uniform(-0.5, 0.5, size=3)
        model.update(theta)
        for i in FINGERS:
            f = model.fingers[i]
            ref = table_iii(i, theta[f.proximal], theta[f.pivot], theta[f.roller])
            got = {
                "A": model.link_placement("A", i).homogeneous,
                "B": model.link_placement("B", i).homogeneous,
                "C": model.roller_placement(i).homogeneous,
            }
            for k in ("A", "B", "C"):
                worst = max(worst, float(np.max(np.abs(got[k] - ref[k]))))
    assert worst < 1e-9, worst


def test_index_maps_follow_joint_names(model: HandModel) -> None:
    """JOINT_NAMES order is Pinocchio's v order; rollers are continuous (nq 12, nv 9)."""
    m = model.model
    assert (m.nq, m.nv) == (12, 9)
    for k, name in enumerate(JOINT_NAMES):
        joint = m.joints[m.getJointId(name)]
        assert joint.idx_v == k == index_of(name)
        assert joint.nv == 1
        assert joint.nq == (2 if name.startswith("roller") else 1)
    for n, i in enumerate(FINGERS):
        f = model.fingers[i]
        assert f.proximal == PROXIMAL_IDX[n] == JOINT_NAMES.index(joint_name("proximal", i))
        assert f.pivot == PIVOT_IDX[n] == JOINT_NAMES.index(joint_name("pivot", i))
        assert f.roller == ROLLER_IDX[n] == JOINT_NAMES.index(joint_name("roller", i))
    # The (cos, sin) pair of each roller in q encodes the angle of theta.
    theta = np.zeros(9)
    theta[ROLLER_IDX] = [0.3, -2.0, 3.0]
    q = model.to_pinocchio(theta)
    for i, angle in zip(FINGERS, theta[ROLLER_IDX], strict=True):
        k = model.fingers[i].q_roller_cos
        assert math.atan2(q[k + 1], q[k]) == pytest.approx(math.remainder(angle, 2 * math.pi))


def test_committed_urdf_is_up_to_date() -> None:
    """The committed URDF is exactly what rollerctl.urdf.generate() produces from params."""
    assert urdf.URDF_PATH.read_text() == urdf.generate()


def test_urdf_limits_equal_params(model: HandModel) -> None:
    """Every joint's limits in the URDF (and in the loaded model) are rollerctl.params'."""
    root = ET.parse(urdf.URDF_PATH).getroot()
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert set(joints) == set(JOINT_NAMES)
    for k, name in enumerate(JOINT_NAMES):
        lim = limits_of(name)
        elem = joints[name]
        limit = elem.find("limit")
        assert limit is not None
        assert float(limit.get("velocity")) == lim.velocity_rad_s
        assert float(limit.get("effort")) == lim.effort
        assert model.velocity_limit_rad_s[k] == lim.velocity_rad_s
        assert model.effort_limit[k] == lim.effort
        if lim.continuous:
            assert elem.get("type") == "continuous"
            assert math.isinf(model.lower_rad[k]) and math.isinf(model.upper_rad[k])
        else:
            assert elem.get("type") == "revolute"
            assert float(limit.get("lower")) == lim.lower_rad
            assert float(limit.get("upper")) == lim.upper_rad
            assert model.lower_rad[k] == lim.lower_rad
            assert model.upper_rad[k] == lim.upper_rad
    # The paper's pivot ranges: [0, 90°], [-90°, 0], [0, 90°].
    pivots = [limits_of(joint_name("pivot", i)) for i in FINGERS]
    assert [p.lower_rad for p in pivots] == [0, -math.pi / 2, 0]
    assert [p.upper_rad for p in pivots] == [math.pi / 2, 0, math.pi / 2]


def test_roller_jacobian_matches_finite_differences(model: HandModel) -> None:
    """The roller frame Jacobian equals central differences of its placement (1e-8)."""
    rng = np.random.default_rng(2)
    eps = 1e-6
    worst = 0.0
    for _ in range(10):
        theta = random_theta(rng, model)
        model.update(theta)
        jac = {i: model.roller_jacobian(i).copy() for i in FINGERS}
        for i in FINGERS:
            fd = np.zeros((6, 9))
            for k in range(9):
                plus, minus = theta.copy(), theta.copy()
                plus[k] += eps
                minus[k] -= eps
                model.update(plus)
                mp = model.roller_placement(i).copy()
                model.update(minus)
                mm = model.roller_placement(i).copy()
                fd[:3, k] = (mp.translation - mm.translation) / (2 * eps)
                fd[3:, k] = pin.log3(mp.rotation @ mm.rotation.T) / (2 * eps)
            worst = max(worst, float(np.max(np.abs(fd - jac[i]))))
            # Each roller moves only with its own finger's joints.
            others = [model.fingers[j] for j in FINGERS if j != i]
            cols = [c for f in others for c in (f.proximal, f.pivot, f.roller)]
            assert np.all(jac[i][:, cols] == 0.0)
    assert worst < 1e-8, worst
