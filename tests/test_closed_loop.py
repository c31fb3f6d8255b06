"""Kinematic closed loop: the controller drives a kinematic plant (no physics).

The plant integrates the joint angles and moves the object by the least-squares twist of
its own no-slip rows (built by :mod:`rollerctl.grasp`, independent of the controller's
assembly); the controller only sees the joint state and estimates the object by odometry.
"""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest

from rollerctl.configurations import nominal_grasp
from rollerctl.contact import Sphere
from rollerctl.control import (
    Controller,
    ControllerSettings,
    JointState,
    Target,
)
from rollerctl.grasp import ContactType
from rollerctl.kinematic_plant import RIGID_SETTINGS, KinematicPlant
from rollerctl.odometry import integrate_pose
from rollerctl.params import NOMINAL_SPHERE

R = NOMINAL_SPHERE.radius
SOFT12 = {1: ContactType.SOFT, 2: ContactType.SOFT}
POINT123 = {1: ContactType.POINT, 2: ContactType.POINT, 3: ContactType.POINT}


def _setup(model, mode, settings=RIGID_SETTINGS):
    g = nominal_grasp(mode, R, model)
    ctl = Controller(model, mode, settings=settings)
    plant = KinematicPlant(model, Sphere(R), g.q, pin.SE3(np.eye(3), g.object_position_G))
    return ctl, plant


def _track(model, mode, nu_d, seconds=2.0, dt=0.002, goal=None, types=SOFT12):
    ctl, plant = _setup(model, mode)
    reference = pin.SE3(plant.object_pose_G)
    q_dot = np.zeros(9)
    gaps = []
    diag = None
    for _ in range(round(seconds / dt)):
        cmd, diag = ctl.step(JointState(plant.theta_rad, q_dot), Target(nu_d, goal or mode), dt, dt)
        assert diag.status == "solved"
        q_dot = cmd.velocity_rad_s
        plant.step(q_dot, dt, types)
        reference = integrate_pose(reference, nu_d, dt)
        gaps.append([c.gap_m for c in plant.contacts().values()])
    return ctl, plant, reference, np.array(gaps), diag


def test_vvv_rz_tracked_within_1_percent(model):
    """VVV R_Z at 1 rad/s for 2 s: the object turns 2 rad within 1 %, the centre stays put."""
    ctl, plant, ref, gaps, _ = _track(model, "VVV", np.array([0, 0, 0, 0, 0, 1.0]))
    angle = pin.log3(plant.object_pose_G.rotation)
    assert angle[2] == pytest.approx(2.0, rel=0.01)
    assert np.linalg.norm(angle[:2]) < 1e-3
    assert np.linalg.norm(plant.object_pose_G.translation - ref.translation) < 1e-4
    assert np.abs(gaps).max() < 1e-4  # all three contacts kept (finger 3 rolls along)
    # the odometry estimate follows the plant
    assert np.linalg.norm(ctl.object_pose_G.translation - plant.object_pose_G.translation) < 1e-5


@pytest.mark.parametrize("axis, speed", [(0, 0.002), (2, -0.002)])
def test_hhx_translation_tracked_within_1_percent(model, axis, speed):
    """HHx T_X and T_Z at 2 mm/s for 2 s: displacement within 1 % of 4 mm, no rotation."""
    nu_d = np.zeros(6)
    nu_d[axis] = speed
    _, plant, ref, gaps, _ = _track(model, "HHx", nu_d)
    travel = abs(speed) * 2.0
    err = np.linalg.norm(plant.object_pose_G.translation - ref.translation)
    assert err < 0.01 * travel
    assert np.linalg.norm(pin.log3(plant.object_pose_G.rotation)) < 1e-3
    assert np.abs(gaps[:, :2]).max() < 1e-5


def test_transition_vvv_to_hhx_keeps_contact(model):
    """VVV → HHx: finger 3 leaves, pivots 1, 2 turn ±90° at 1 rad/s; contacts 1, 2 within 0.1 mm."""
    _, plant, _, gaps, diag = _track(model, "VVV", np.zeros(6), seconds=2.0, goal="HHx")
    assert diag.active and diag.configuration == "HHx" and diag.progress == 1.0
    assert np.abs(gaps[:, :2]).max() < 1e-4
    theta = plant.theta_rad
    assert theta[1] == pytest.approx(np.pi / 2, abs=1e-2)
    assert theta[4] == pytest.approx(-np.pi / 2, abs=1e-2)
    assert theta[6] < np.radians(-20)  # finger 3 opened
    # the synchronous pivot turn rolls the ball about X (PPx's motion), by the pivots' angle
    assert pin.log3(plant.object_pose_G.rotation)[0] == pytest.approx(np.pi / 2, abs=2e-2)


def test_transition_reports_progress(model):
    """Progress rises monotonically from 0 to 1 and `active` only at the end."""
    ctl, plant = _setup(model, "VVV")
    q_dot = np.zeros(9)
    progress = []
    for _ in range(1000):
        cmd, diag = ctl.step(
            JointState(plant.theta_rad, q_dot), Target(np.zeros(6), "HHx"), 0.002, 0.002
        )
        q_dot = cmd.velocity_rad_s
        plant.step(q_dot, 0.002, SOFT12)
        progress.append((diag.progress, diag.active))
        if diag.active:
            break
    values = [p for p, _ in progress]
    assert values[0] < 0.05 and values[-1] == 1.0
    assert all(b >= a - 1e-9 for a, b in itertools.pairwise(values))
    assert not any(active for _, active in progress[:-1])
    assert 1.3 < 0.002 * len(progress) < 2.0  # π/2 at 1 rad/s


def test_fig5_circuit_leaves_net_rx(model):
    """VVH circuit +Δy, +Δz, −Δy, −Δz: centre back at start, net R_X = Δz(1/R1 − 1/R2)."""
    dt = 0.002
    ctl, plant = _setup(model, "VVH")
    start = plant.object_pose_G.translation.copy()
    dy, dz = 0.004, 0.006
    q_dot = np.zeros(9)
    radii: dict[int, list[float]] = {1: [], 3: []}
    for phase, (axis, delta) in enumerate([(1, dy), (2, dz), (1, -dy), (2, -dz)]):
        goal = ctl.object_pose_G.translation.copy()
        goal[axis] += delta
        if axis == 1:
            goal[1] = start[1] + (dy if delta > 0 else 0.0)
        # T_Z rolls the ball about X on fingers 1, 2: R_X is "don't care" (weight 0) then
        weights = np.array([1, 1, 1, 0 if axis == 2 else 1, 1, 1.0])
        for _ in range(800):
            v = np.clip(8.0 * (goal - ctl.object_pose_G.translation), -0.005, 0.005)
            if axis == 1:
                v[2] = 0.0
            target = Target(np.r_[v, 0.0, 0.0, 0.0], "VVH", weights)
            cmd, diag = ctl.step(JointState(plant.theta_rad, q_dot), target, dt, dt)
            assert diag.status == "solved"
            q_dot = cmd.velocity_rad_s
            plant.step(q_dot, dt, POINT123)
            if axis == 2:
                # effective radius: contact 1 to the X axis through the centre
                d = ctl.last_problem.contacts[1].point_G - plant.object_pose_G.translation
                radii[phase].append(float(np.hypot(d[1], d[2])))
    r1, r2 = np.mean(radii[1]), np.mean(radii[3])
    # The nominal VVH ball sits on the +Y side of the X axis (toward finger 3): +Δy takes it
    # further out, so the effective radius is larger going up than coming down.
    assert r1 > r2 + 1e-3
    assert np.linalg.norm(plant.object_pose_G.translation - start) < 5e-5
    net = pin.log3(plant.object_pose_G.rotation)
    predicted = dz * (1.0 / r1 - 1.0 / r2)
    # Rolling up at contacts on −Y of the centre turns the ball about −X in G: the net
    # R_X is the paper's Δz(1/R1 − 1/R2), sign included, here negative as in the paper.
    assert predicted < 0.0
    assert net[0] == pytest.approx(predicted, rel=0.02)
    assert np.linalg.norm(net[1:]) < 1e-6


def test_joining_finger_approaches_then_supports(model):
    """VVx → VVV: finger 3 closes in (≤ 30 mm/s), joins within 0.2 mm, then contact is kept.

    The estimator's contact fit is off: the exact plant has no compliance to fit, and the
    test is about the QP's normal row closing the last 0.2 mm.
    """
    ctl, plant = _setup(model, "VVx", ControllerSettings(contact_fit_gain=0.0))
    q_dot = np.zeros(9)
    start_gap = plant.contacts()[3].gap_m
    assert start_gap > 0.03
    ticks_to_active = None
    gaps3 = []
    for k in range(1500):
        cmd, diag = ctl.step(
            JointState(plant.theta_rad, q_dot), Target(np.zeros(6), "VVV"), 0.002, 0.002
        )
        assert diag.status == "solved"
        q_dot = cmd.velocity_rad_s
        plant.step(q_dot, 0.002, SOFT12)
        cs = plant.contacts()
        assert max(abs(cs[1].gap_m), abs(cs[2].gap_m)) < 1e-6  # fingers 1, 2 never let go
        gaps3.append(cs[3].gap_m)
        if diag.active and ticks_to_active is None:
            ticks_to_active = k
            assert ctl.last_problem.approach_gap_m <= 2e-4
        if ticks_to_active is not None and k > ticks_to_active + 100:
            break
    assert ticks_to_active is not None and 0.002 * ticks_to_active > start_gap / 0.03
    assert abs(gaps3[-1]) < 1e-5  # the support's normal row closed the rest
    assert min(gaps3) > -1e-5  # no overshoot into the ball


def test_leaving_finger_opens_and_holds_its_pivot(model):
    """HHH → HHx: finger 3 opens toward −25°, its roller stops, its pivot stays at 90°."""
    ctl, plant = _setup(model, "HHH")
    q_dot = np.zeros(9)
    for _ in range(300):
        cmd, diag = ctl.step(
            JointState(plant.theta_rad, q_dot), Target(np.zeros(6), "HHx"), 0.002, 0.002
        )
        q_dot = cmd.velocity_rad_s
        plant.step(q_dot, 0.002, SOFT12)
    assert diag.active
    assert plant.theta_rad[7] == pytest.approx(np.pi / 2, abs=1e-9)
    assert q_dot[8] == 0.0
    assert plant.theta_rad[6] < np.radians(-20.0)


def test_the_estimate_follows_the_joint_angles_not_the_reported_rates(model):
    """VVV R_Z for 1 s with every joint reporting a zero rate: the estimate turns as with the true.

    It integrates the joints' displacement (a micro servo reports no rate at all).
    """
    nu_d = np.array([0, 0, 0, 0, 0, 0.5])
    poses = {}
    for reported in ("true", "zero"):
        ctl, plant = _setup(model, "VVV")
        q_dot = np.zeros(9)
        for _ in range(500):
            rates = q_dot if reported == "true" else np.zeros(9)
            cmd, _ = ctl.step(JointState(plant.theta_rad, rates), Target(nu_d, "VVV"), 0.002, 0.002)
            q_dot = cmd.velocity_rad_s
            plant.step(q_dot, 0.002, SOFT12)
        poses[reported] = (ctl.object_pose_G, plant.object_pose_G)
    turned = pin.log3(poses["true"][0].rotation)[2]
    assert turned == pytest.approx(0.5, rel=0.02)
    gap = pin.log3(poses["zero"][0].rotation @ poses["true"][0].rotation.T)
    assert np.linalg.norm(gap) < 1e-3  # the first tick's rate (zero) is the only difference
