"""The per-tick QP controller: problem structure, no slip, limits, Table II motions."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rollerctl.analysis import AXES, reachable_twists
from rollerctl.configurations import MODES, nominal_grasp
from rollerctl.contact import Sphere, contacts
from rollerctl.control import (
    DEFAULT_SETTINGS,
    N_NU,
    N_Q,
    Controller,
    ControllerState,
    JointState,
    Role,
    Target,
    build_problem,
    solve_reference,
)
from rollerctl.grasp import ContactType
from rollerctl.kinematic_plant import KinematicPlant
from rollerctl.model import HandModel
from rollerctl.params import JOINT_NAMES, NOMINAL_SPHERE

DT = 0.001
R = NOMINAL_SPHERE.radius
DRIVE_TYPES = {1: ContactType.SOFT, 2: ContactType.SOFT}


@pytest.fixture(scope="module")
def grasps(model: HandModel):
    return {m: nominal_grasp(m, R, model) for m in MODES}


def _state(grasp, mode: str) -> ControllerState:
    return ControllerState(grasp.q.copy(), pin.SE3(np.eye(3), grasp.object_position_G), mode)


def _unit(axis: str) -> np.ndarray:
    nu = np.zeros(N_NU)
    k = AXES.index(axis)
    nu[k] = 0.01 if k < 3 else 0.5  # 10 mm/s or 0.5 rad/s
    return nu


def test_problem_rows_follow_the_role_table(model, grasps):
    """VVV: no-slip rows for fingers 1, 2 (spin penalised), a normal row for 3, pivots held."""
    p = build_problem(model, _state(grasps["VVV"], "VVV"), Target(_unit("RZ"), "VVV"), DT)
    assert p.H.shape == (15, 15) and p.A.shape == (len(p.eq_labels), 15)
    assert p.roles == {1: Role.DRIVE_TORSION, 2: Role.DRIVE_TORSION, 3: Role.SUPPORT}
    for i in (1, 2):
        assert {f"noslip/{i}/{r}" for r in ("x", "y", "z")} <= set(p.eq_labels)
        assert f"noslip/{i}/spin" not in p.eq_labels
    # The estimate: the drive's linear rows, then the support's, then the drive's spin.
    (drive_J, _), (support_J, _), (spin_J, spin_G_T) = p.odometry_rows()
    assert drive_J.shape[0] == 6 and support_J.shape[0] == 3 and spin_J.shape[0] == 2
    # The spin rows are in the cost: a spin mismatch of fingers 1/2 costs weight·spin².
    spin_rows = np.hstack((spin_J, -spin_G_T))
    h_spin = DEFAULT_SETTINGS.torsion_weight * spin_rows.T @ spin_rows
    assert np.all(np.linalg.eigvalsh(p.H - h_spin) > -1e-9)
    assert "noslip/3/n" in p.eq_labels and "noslip/3/x" not in p.eq_labels
    assert {"fix/pivot_1", "fix/pivot_2", "fix/pivot_3"} <= set(p.eq_labels)
    np.testing.assert_allclose(p.H, p.H.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(p.H) > 0)


def test_unused_finger_is_opened_and_its_roller_stopped(model, grasps):
    """HHx: finger 3 has no contact row; its roller rate is fixed to 0, its proximal opens."""
    g = grasps["HHx"]
    st = _state(g, "HHx")
    st.theta_rad[6] = 0.0  # finger 3 proximal closed: must open (toward -25°)
    p = build_problem(model, st, Target(np.zeros(6), "HHx"), DT)
    assert not any(lbl.startswith("noslip/3") for lbl in p.eq_labels)
    rows = {lbl: (p.A[k], p.b[k]) for k, lbl in enumerate(p.eq_labels)}
    assert rows["fix/roller_3"][1] == 0.0
    assert rows["fix/proximal_3"][1] < 0.0


def test_ppx_pivots_are_synchronised_and_other_joints_held(model, grasps):
    """PPx: a sync row ties the pivots (finger 2 mirrored); proximals and rollers kept still."""
    p = build_problem(model, _state(grasps["PPx"], "PPx"), Target(_unit("RX"), "PPx"), DT)
    assert "sync/pivots" in p.eq_labels
    for j in (0, 2, 3, 5):  # proximal and roller of fingers 1, 2: penalised, not locked
        assert f"fix/{JOINT_NAMES[j]}" not in p.eq_labels
        assert p.H[j, j] >= DEFAULT_SETTINGS.still_weight
    x = solve_reference(p)
    assert x[1] == pytest.approx(-x[4], abs=1e-9) and abs(x[1]) > 0.1
    assert np.abs(x[[0, 2, 3, 5]]).max() < 1e-6  # at the exact pose they need not move


def _random_walk_states(model, grasps, rng, ticks=40):
    """States reached by the controller under random twists (reachable, in contact)."""
    out = []
    for mode in MODES:
        g = grasps[mode]
        ctl = Controller(model, mode)
        plant = KinematicPlant(model, Sphere(R), g.q, pin.SE3(np.eye(3), g.object_position_G))
        q_dot = np.zeros(N_Q)
        scale = np.array([0.05, 0.05, 0.05, 3.0, 3.0, 3.0])  # saturating on purpose
        nu_d = rng.uniform(-1, 1, 6) * scale
        for _ in range(ticks):
            cmd, _diag = ctl.step(JointState(plant.theta_rad, q_dot), Target(nu_d, mode), DT, DT)
            q_dot = cmd.velocity_rad_s
            plant.step(q_dot, DT, DRIVE_TYPES)
        out.append((mode, plant.theta_rad.copy(), ctl.object_pose_G, nu_d))
    return out


def test_random_reachable_states_keep_no_slip_and_limits(model, grasps):
    """From random reachable states, rates satisfy no slip to 1e-6 and stay within limits."""
    rng = np.random.default_rng(7)
    states = _random_walk_states(model, grasps, rng)
    checked = 0
    for mode, theta, pose, _ in states:
        for _ in range(5):
            nu_d = rng.uniform(-1, 1, 6) * np.array([0.05, 0.05, 0.05, 3.0, 3.0, 3.0])
            dt = float(rng.uniform(0.0005, 0.01))
            ctl = Controller(model, mode, object_pose_G=pose)
            cmd, diag = ctl.step(JointState(theta, np.zeros(N_Q)), Target(nu_d, mode), dt, dt)
            assert diag.status == "solved"
            p = ctl.last_problem
            x = np.concatenate((cmd.velocity_rad_s, diag.twist))
            tangential = [k for k, lbl in enumerate(p.eq_labels) if lbl.startswith("noslip")]
            assert np.max(np.abs(p.A[tangential] @ x - p.b[tangential])) < 1e-6
            nxt = theta + cmd.velocity_rad_s * dt
            assert np.all(nxt >= model.lower_rad - 1e-9) and np.all(nxt <= model.upper_rad + 1e-9)
            assert np.all(np.abs(cmd.velocity_rad_s) <= model.velocity_limit_rad_s + 1e-9)
            assert np.all(cmd.position_rad >= model.lower_rad - 1e-12)
            assert np.all(cmd.position_rad <= model.upper_rad + 1e-12)
            checked += 1
    assert checked == 5 * len(MODES)


def test_joint_at_its_limit_is_not_pushed_beyond(model, grasps):
    """HHx T_Z upward with the proximals near their upper limit: no rate past the limit."""
    g = grasps["HHx"]
    st = _state(g, "HHx")
    st.theta_rad[[0, 3]] = model.upper_rad[0] - 1e-5
    p = build_problem(model, st, Target(np.array([0, 0, -0.05, 0, 0, 0]), "HHx"), DT)
    x = solve_reference(p)
    nxt = st.theta_rad + x[:N_Q] * DT
    assert np.all(nxt <= model.upper_rad + 1e-9)


# The pure motions of the controller (the model's Table II under the control roles: the
# support finger 3 makes VVV T_Y pure, at a slip cost that leaves a remainder below 0.2 %).
PURE = {
    "HHx": ("TX", "TZ", "RY"),
    "VVx": ("TY", "RZ"),
    "PPx": ("RX",),
    "VVV": ("TY", "RZ"),
    "HHH": ("TZ",),
}


@pytest.mark.parametrize("mode", list(PURE))
def test_pure_motions_are_produced_exactly(model, grasps, mode):
    """Each pure motion of Table II is produced with (almost) no remainder and no side axis."""
    for axis in PURE[mode]:
        nu_d = _unit(axis)
        ctl = Controller(model, mode)
        _cmd, diag = ctl.step(JointState(grasps[mode].q, np.zeros(N_Q)), Target(nu_d, mode), DT, DT)
        assert diag.status == "solved"
        rel = np.abs(diag.remainder) / np.abs(nu_d).max()
        assert rel.max() < 2e-3, (mode, axis, diag.twist)
        assert diag.noslip_residual < 1e-7


def test_none_motions_are_not_produced(model, grasps):
    """Axes Table II marks impossible stay (almost) zero: HHx T_Y, PPx T_Z, HHH R_Z.

    Measured in length-scaled units (rotation × R): the penalised drive spin lets through
    a leak of the order of 1/drive_spin_weight, never more than 1 % of the command.
    """
    scale = np.array([1.0, 1.0, 1.0, R, R, R])
    for mode, axis in (("HHx", "TY"), ("PPx", "TZ"), ("HHH", "RZ"), ("VVx", "TZ")):
        p = build_problem(model, _state(grasps[mode], mode), Target(_unit(axis), mode), DT)
        x = solve_reference(p)
        produced = np.abs(x[N_Q:] * scale).max()
        assert produced < 1e-2 * np.abs(_unit(axis) * scale).max(), (mode, axis)


def test_coupled_motion_follows_the_predicted_coupling(model, grasps):
    """VVx T_X: produced partly, with the R_Y the model predicts, inside the reachable space."""
    basis = reachable_twists("VVx", model, R, grasp=grasps["VVx"])
    p = build_problem(model, _state(grasps["VVx"], "VVx"), Target(_unit("TX"), "VVx"), DT)
    nu = solve_reference(p)[N_Q:]
    assert 0.1 < nu[0] / 0.01 < 1.0  # partly
    assert abs(nu[4]) > 1e-3  # with R_Y
    assert np.linalg.norm(nu - basis @ (basis.T @ nu)) < 1e-6 * np.linalg.norm(nu)
    others = [1, 2, 3, 5]
    assert np.abs(nu[others]).max() < 1e-6


def test_vvh_ty_couples_rx_and_dont_care_weights_free_it(model, grasps):
    """VVH T_Z with R_X weighted 0 ("don't care"): T_Z produced, with R_X ≈ −v_z/R_eff."""
    w = np.array([1, 1, 1, 0, 1, 1], dtype=float)
    st = _state(grasps["VVH"], "VVH")
    p = build_problem(model, st, Target(_unit("TZ"), "VVH", w), DT)
    nu = solve_reference(p)[N_Q:]
    assert nu[2] == pytest.approx(0.01, rel=1e-2)
    c1 = p.contacts[1]
    d = c1.point_G - st.object_pose_G.translation
    r_eff = float(np.hypot(d[1], d[2]))
    assert abs(nu[3]) == pytest.approx(0.01 / r_eff, rel=0.05)


def test_hot_path_matches_reference(model, grasps):
    """The warm-started proxsuite workspace gives the qpsolvers reference solution."""
    for mode in MODES:
        ctl = Controller(model, mode)
        nu_d = np.array([0.003, 0.004, -0.002, 0.2, -0.1, 0.3])
        for _ in range(3):
            cmd, diag = ctl.step(
                JointState(grasps[mode].q, np.zeros(N_Q)), Target(nu_d, mode), DT, DT
            )
        x = solve_reference(ctl.last_problem)
        np.testing.assert_allclose(cmd.velocity_rad_s, x[:N_Q], atol=1e-5)
        np.testing.assert_allclose(diag.twist, x[N_Q:], atol=1e-6)


@pytest.mark.parametrize(
    "bad",
    [
        {"theta": np.full(9, np.nan)},
        {"theta": np.zeros(8)},
        {"twist": np.array([np.inf, 0, 0, 0, 0, 0])},
        {"mode": "XYZ"},
        {"dt": 0.0},
    ],
)
def test_bad_input_gives_a_safe_command(model, grasps, bad):
    """NaN, wrong length, unknown mode or dt <= 0: zero rates, finite positions within limits."""
    ctl = Controller(model, "VVV")
    theta = bad.get("theta", grasps["VVV"].q)
    twist = bad.get("twist", np.zeros(6))
    cmd, diag = ctl.step(
        JointState(theta, np.zeros(len(theta))),
        Target(twist, bad.get("mode", "VVV")),
        elapsed_s=bad.get("dt", DT),
        horizon_s=DT,
    )
    assert diag.status == "invalid input"
    assert np.all(cmd.velocity_rad_s == 0.0)
    assert np.all(np.isfinite(cmd.position_rad)) and cmd.position_rad.shape == (9,)
    assert np.all(cmd.position_rad >= model.lower_rad) and np.all(
        cmd.position_rad <= model.upper_rad
    )


def test_command_presses_proximals_into_the_object(model, grasps):
    """Used fingers' proximal targets lie a preload angle past the kinematic target, inward."""
    ctl = Controller(model, "VVx")
    cmd, _diag = ctl.step(
        JointState(grasps["VVx"].q, np.zeros(N_Q)), Target(np.zeros(6), "VVx"), DT, DT
    )
    p = ctl.last_problem
    for k in (0, 1):
        j = 3 * k
        press = cmd.position_rad[j] - (grasps["VVx"].q[j] + cmd.velocity_rad_s[j] * DT)
        assert press == pytest.approx(ctl.settings.preload_rad * p.proximal_closing[k])
        # closing = the proximal direction that moves the roller along the normal, into the ball
        normal = p.contacts[k + 1].normal_G
        drive_J = p.odometry_rows()[0][0]
        assert p.proximal_closing[k] * (normal @ drive_J[3 * k : 3 * k + 3, j]) > 0


def _press_and_effort(ctl: Controller, cmd, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per finger: the preload [rad] in the proximal target (inward) and the effort limit.

    The target's reference integrates the rates from the measured angle: after k ticks it
    is k·θ̇·dt (≤ 3e-4 rad here) off ``theta``, which is the tolerance of PRESS_TOL_RAD.
    """
    p = ctl.last_problem
    j = np.array([0, 3, 6])
    press = (cmd.position_rad[j] - (theta[j] + cmd.velocity_rad_s[j] * DT)) * p.proximal_closing
    return press, cmd.effort[j]


PRESS_TOL_RAD = 3e-4  # vs a 1.7e-2 rad preload


def test_the_finger_the_object_moves_toward_yields(model, grasps):
    """HHx T_X +: finger 2 drops its preload and may push harder; finger 1 presses; it sticks.

    Two saturated current-limited fingers hold the ball still whatever their targets do; the
    one the ball moves toward must hold the position (below saturation) instead.
    """
    g = grasps["HHx"]
    ctl = Controller(model, "HHx")
    grip = ctl.effort_limits[[0, 3, 6]]
    rest = JointState(g.q, np.zeros(N_Q))
    cmd, _ = ctl.step(rest, Target(np.zeros(6), "HHx"), DT, DT)
    press, effort = _press_and_effort(ctl, cmd, g.q)
    assert press[:2] == pytest.approx([ctl.settings.preload_rad] * 2, abs=PRESS_TOL_RAD)
    assert effort == pytest.approx(grip)

    for sign, pusher, yielder in ((+1, 0, 1), (-1, 1, 0)):
        twist = np.array([sign * 0.01, 0, 0, 0, 0, 0])
        cmd, _ = ctl.step(rest, Target(twist, "HHx"), DT, DT)
        press, effort = _press_and_effort(ctl, cmd, g.q)
        assert press[pusher] == pytest.approx(ctl.settings.preload_rad, abs=PRESS_TOL_RAD)
        assert abs(press[yielder]) < PRESS_TOL_RAD
        # The grip of this tick: the table's, raised by the hold to what 2 mm ahead needs.
        grip_now = ctl.effort_limits[[0, 3, 6]]
        assert grip_now == pytest.approx(grip, rel=0.05)
        assert effort[pusher] == pytest.approx(grip_now[pusher])
        assert effort[yielder] == pytest.approx(2.0 * grip_now[yielder])
        # At rest the choice stands: the ball stays where the yielding finger holds it.
        cmd, _ = ctl.step(rest, Target(np.zeros(6), "HHx"), DT, DT)
        press, _ = _press_and_effort(ctl, cmd, g.q)
        assert abs(press[yielder]) < PRESS_TOL_RAD
        assert press[pusher] == pytest.approx(ctl.settings.preload_rad, abs=PRESS_TOL_RAD)


def test_the_finger_a_motion_makes_squeeze_presses_from_where_it_is(model, grasps):
    """HHx: finger 1 held the ball on its target at rest; T_X + makes it the squeezer.

    Its reference lags its measured angle by the preload (it reached its target while the
    other finger squeezed the ball against it). Pushing from that reference, it would have
    no press at all and be found on its target, lost, when the motion ends; the squeezer's
    reference is brought up to its measured angle, so its preload is real.
    """
    g = grasps["HHx"]
    ctl = Controller(model, "HHx")
    preload = ctl.settings.preload_rad
    ctl.step(JointState(g.q, np.zeros(N_Q)), Target(np.zeros(6), "HHx"), DT, DT)
    closing = ctl.last_problem.proximal_closing
    on_target = g.q.copy()
    on_target[0] += closing[0] * preload  # finger 1 went onto its target
    state = JointState(on_target, np.zeros(N_Q))
    cmd, _ = ctl.step(state, Target(np.zeros(6), "HHx"), DT, DT)
    press, _ = _press_and_effort(ctl, cmd, on_target)
    assert abs(press[0]) < PRESS_TOL_RAD  # at rest: on its target, as it was
    cmd, _ = ctl.step(state, Target(np.array([0.01, 0, 0, 0, 0, 0]), "HHx"), DT, DT)
    press, _ = _press_and_effort(ctl, cmd, on_target)
    assert ctl.yielding.squeezing.tolist() == [True, False, False]
    assert press[0] == pytest.approx(preload, abs=PRESS_TOL_RAD)
    assert abs(press[1]) < PRESS_TOL_RAD  # finger 2 yields
    # A squeezer held back behind its reference (blocked by the object) keeps its lead:
    # its reference stays at the angle of the last tick, 2 preloads ahead of it.
    blocked = on_target.copy()
    blocked[0] -= closing[0] * 2.0 * preload
    cmd, _ = ctl.step(
        JointState(blocked, np.zeros(N_Q)), Target(np.array([0.01, 0, 0, 0, 0, 0]), "HHx"), DT, DT
    )
    press, _ = _press_and_effort(ctl, cmd, blocked)
    assert press[0] == pytest.approx(3.0 * preload, abs=2 * PRESS_TOL_RAD)


def test_fingers_that_are_not_opposite_do_not_yield(model, grasps):
    """VVV T_Y toward finger 3: its neighbours are at right angles, every finger presses."""
    g = grasps["VVV"]
    ctl = Controller(model, "VVV")
    for sign in (+1, -1):
        cmd, _ = ctl.step(
            JointState(g.q, np.zeros(N_Q)),
            Target(np.array([0, sign * 0.01, 0, 0, 0, 0]), "VVV"),
            DT,
            DT,
        )
        press, effort = _press_and_effort(ctl, cmd, g.q)
        assert press == pytest.approx([ctl.settings.preload_rad] * 3, abs=PRESS_TOL_RAD)
        assert effort == pytest.approx(ctl.effort_limits[[0, 3, 6]])


def test_contact_rows_are_the_derivative_of_the_contact_geometry(model, grasps):
    """Each contact's normal row is −d(gap)/dt, by finite differences of the contact solver."""
    from rollerctl.odometry import integrate_pose

    rng = np.random.default_rng(1)
    h = 1e-6
    for mode in MODES:
        g = grasps[mode]
        theta = g.q + rng.normal(0, 0.01, 9)
        pose = pin.SE3(np.eye(3), g.object_position_G + rng.normal(0, 1e-4, 3))
        p = build_problem(model, ControllerState(theta, pose, mode), Target(np.zeros(6), mode), DT)
        x = rng.normal(0, 1, 15)
        gaps = {}
        for sign in (+1, -1):
            moved = integrate_pose(pose, sign * x[N_Q:], h)
            cs = contacts(model, theta + sign * x[:N_Q] * h, Sphere(R), moved, p.context.fingers)
            gaps[sign] = np.array([cs[i].gap_m for i in p.context.fingers])
        rate = (gaps[1] - gaps[-1]) / (2 * h)
        np.testing.assert_allclose(p.context.rows.normal @ x, -rate, atol=1e-6)


def test_the_objective_is_the_sum_of_its_terms(model, grasps):
    """H and g are Σ Jᵀ W J and −Σ Jᵀ W e over the layout's terms, and H is positive definite."""
    from rollerctl.control.limits import Box

    for src in MODES:
        for goal in MODES:
            g = grasps[src]
            st = ControllerState(g.q.copy(), pin.SE3(np.eye(3), g.object_position_G), src)
            tg = Target(_unit("RZ"), goal)
            p = build_problem(model, st, tg, DT)
            box = Box(p.lb, p.ub)
            H = sum(
                r.jacobian.T @ np.diag(r.weight) @ r.jacobian
                for r in (t.residual(p.context, tg, box) for t in p.layout.terms)
            )
            np.testing.assert_allclose(p.H, H, atol=1e-9)
            assert np.linalg.eigvalsh(p.H).min() > 0
            names = {t.name for t in p.layout.terms}
            assert {"twist_tracking", "regularisation"} <= names
            assert src != goal or "pivot_drive" not in names  # a settled layout holds pivots hard
