"""Closed-form planar HH× kinematics (Eq. 4–11) against the Pinocchio model + contact solver."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollerctl import planar
from rollerctl.contact import Sphere, pose_from_position, solve_proximal
from rollerctl.grasp import ContactType, build_grasp
from rollerctl.model import HandModel
from rollerctl.params import HAND, NOMINAL_SPHERE

R = NOMINAL_SPHERE.radius
r = HAND.roller_radius
SHAPE = Sphere(R)
N_POSES = 200


def hh_theta(theta_a1: float, theta_a2: float, rollers=(0.0, 0.0)) -> np.ndarray:
    """9-vector of HH×: pivots ±90°, finger 3 at rest."""
    theta = np.zeros(9)
    theta[[0, 1, 2]] = [theta_a1, math.pi / 2, rollers[0]]
    theta[[3, 4, 5]] = [theta_a2, -math.pi / 2, rollers[1]]
    return theta


def infinite_gaps(model: HandModel, theta: np.ndarray, centre: np.ndarray) -> list[float]:
    model.update(theta)
    pose = pose_from_position(centre)
    return [
        SHAPE.contact_with_roller(pose, model.roller_placement(i), r, math.inf, i).gap_m
        for i in (1, 2)
    ]


def workspace(n: int, seed: int = 10) -> list[tuple[float, float, np.ndarray]]:
    """``n`` reachable HH× grasps (θ_A1, θ_A2, D) that satisfy the paper's selection rule.

    Ball on top (+ sign of Eq. 4), rollers apart by more than 2r + 5 mm, the two branches of
    Eq. 5 at least 4° apart (so the grid-bracketing contact solver separates the roots).
    """
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        t1, t2 = rng.uniform(math.radians(-30), math.radians(60), size=2)  # proximal limits
        c1, c2 = planar.roller_centre(1, t1), planar.roller_centre(2, t2)
        if np.linalg.norm(c2 - c1) < 2 * r + 0.005:
            continue
        try:
            d = planar.forward(t1, t2, R, +1)
            alphas = [planar.alpha_beta(i, d, R)[0] for i in (1, 2)]
        except Exception:
            continue
        if min(alphas) < math.radians(2.0):
            continue
        if not planar.selection_rule_holds((t1, t2), d):
            continue
        out.append((t1, t2, d))
    return out


WORKSPACE = workspace(N_POSES)


def test_roller_centres_and_axes_match_pinocchio(model: HandModel) -> None:
    """C_i of the planar model equals Pinocchio's roller frame origin; both axes are −Y_G."""
    rng = np.random.default_rng(11)
    for _ in range(100):
        t1, t2 = rng.uniform(-1.0, 1.5, size=2)
        model.update(hh_theta(t1, t2, rng.uniform(-3, 3, size=2)))
        for i, t in ((1, t1), (2, t2)):
            m = model.roller_placement(i)
            assert np.allclose(planar.roller_centre(i, t), m.translation, atol=1e-12, rtol=0)
            assert np.allclose(m.rotation[:, 2], -planar.Y_G, atol=1e-12, rtol=0)


@pytest.mark.parametrize("sign", [1, -1])
def test_forward_touches_both_rollers(model: HandModel, sign: int) -> None:
    """Eq. 4 (either sign) puts D at r + R from both rollers; the solver recovers θ_A (1e-9)."""
    worst = 0.0
    for t1, t2, _ in WORKSPACE:
        d = planar.forward(t1, t2, R, sign)
        assert planar.forward_sign(t1, t2, d) == sign
        mid = 0.5 * (planar.roller_centre(1, t1) + planar.roller_centre(2, t2))
        assert (d[2] > mid[2]) == (sign > 0)  # + : ball on top of the rollers
        theta = hh_theta(t1, t2)
        assert max(abs(g) for g in infinite_gaps(model, theta, d)) < 1e-12
        pose = pose_from_position(d)
        for i, t in ((1, t1), (2, t2)):
            solved = solve_proximal(model, theta, i, SHAPE, pose, guess_rad=t, infinite=True)
            worst = max(worst, abs(solved - t))
    assert worst < 1e-9, worst


def test_inverse_matches_contact_solver_on_both_branches(model: HandModel) -> None:
    """Both branches of Eq. 5 touch (gap 1e-12) and equal the contact solver's roots (1e-9)."""
    worst = 0.0
    lo, hi = model.lower_rad[0], model.upper_rad[0]
    checked = 0
    for _, _, d in WORKSPACE:
        pose = pose_from_position(d)
        branches = planar.inverse_branches(d, R)
        assert abs(branches[1][0] - branches[-1][0]) > math.radians(4)
        for s in (-1, 1):
            t1, t2 = branches[s]
            theta = hh_theta(t1, t2)
            assert max(abs(g) for g in infinite_gaps(model, theta, d)) < 1e-12
            for i, t in ((1, t1), (2, t2)):
                if not lo + 0.02 < t < hi - 0.02:
                    continue  # the solver searches within the proximal limits only
                solved = solve_proximal(model, theta, i, SHAPE, pose, guess_rad=t, infinite=True)
                worst = max(worst, abs(solved - t))
                checked += 1
            # The branch sign is the pressing condition of the paper's selection rule.
            for i, t in ((1, t1), (2, t2)):
                assert planar.presses_toward_ball(i, t, d) == (s == -1)
    assert worst < 1e-9, worst
    assert checked > 2.5 * len(WORKSPACE)  # all − roots and most + roots lie within limits


def test_inverse_of_forward_is_identity() -> None:
    """inverse(forward(θ)) = θ with the paper's negative sign over the workspace (1e-12)."""
    worst = 0.0
    for t1, t2, d in WORKSPACE:
        back = planar.inverse(d, R)
        worst = max(worst, abs(back[0] - t1), abs(back[1] - t2))
        assert np.allclose(planar.forward(*back, R), d, atol=1e-12, rtol=0)
    assert worst < 1e-12, worst


def test_printed_eq7_and_eq11_would_be_wrong() -> None:
    """Eq. 7's |atan2| (unmirrored) and Eq. 11's −θ̇_C2 as printed disagree with Table III."""
    _, t2, d = WORKSPACE[0]
    g = planar.finger_geometry(2)
    delta = d - g.origin_G
    alpha, beta = planar.alpha_beta(2, d, R)
    printed_beta = abs(math.atan2(delta[2], delta[0]))
    assert printed_beta == pytest.approx(math.pi - beta, abs=1e-12)
    printed = math.pi / 2 - alpha - printed_beta - g.gamma_rad
    assert abs(printed - t2) > 0.1
    assert planar.inverse_finger(2, d, R) == pytest.approx(t2, abs=1e-12)


def grasp_model(model: HandModel, t1: float, t2: float, d: np.ndarray):
    """POINT-contact grasp model of fingers 1 and 2 holding the ball at D (contacts mid-roller)."""
    theta = hh_theta(t1, t2, (0.3, -0.8))
    model.update(theta)
    pose = pose_from_position(d)
    cs = {
        i: SHAPE.contact_with_roller(pose, model.roller_placement(i), r, HAND.roller_length, i)
        for i in (1, 2)
    }
    assert all(c.on_side and abs(c.gap_m) < 1e-12 for c in cs.values())
    return build_grasp(model, cs, {1: ContactType.POINT, 2: ContactType.POINT}, d)


def test_inverse_rates_satisfy_the_grasp_model(model: HandModel) -> None:
    """Rates from joint_rates(Ḋ, θ̇_D) satisfy J_h θ̇ = Gᵀ ν of the Pinocchio grasp (1e-9)."""
    rng = np.random.default_rng(12)
    worst = 0.0
    for t1, t2, d in WORKSPACE:
        gm = grasp_model(model, t1, t2, d)
        d_dot = np.array([rng.normal(), 0.0, rng.normal()]) * 0.02
        ball_rate = rng.normal()
        rates = planar.joint_rates(d, d_dot, ball_rate, R)
        theta_dot = np.zeros(9)
        theta_dot[[0, 3]] = rates.proximal
        theta_dot[[2, 5]] = rates.roller
        nu = np.concatenate((d_dot, ball_rate * planar.Y_G))
        residual = gm.J_h @ theta_dot - gm.G_T @ nu
        worst = max(worst, float(np.max(np.abs(residual))))
        # Ḋ from the proximal rates by differentiating Eq. 4 gives back the commanded Ḋ.
        assert np.allclose(
            planar.forward_velocity((t1, t2), rates.proximal, R), d_dot, atol=1e-12, rtol=0
        )
    assert worst < 1e-9, worst


def test_eq_10_11_give_the_ball_rate_of_the_grasp_model(model: HandModel) -> None:
    """On no-slip motions of the Pinocchio grasp, Eq. 10 and corrected Eq. 11 give θ̇_D (1e-9)."""
    rng = np.random.default_rng(13)
    cols = [0, 2, 3, 5]  # θ̇_A1, θ̇_C1, θ̇_A2, θ̇_C2
    worst = 0.0
    printed_off = 0.0
    for t1, t2, d in WORKSPACE:
        gm = grasp_model(model, t1, t2, d)
        a = np.hstack((gm.J_h[:, cols], -gm.G_T))
        _, s, vt = np.linalg.svd(a)
        null = vt[int(np.sum(s > 1e-10 * s[0])) :].T
        z = null @ rng.normal(size=null.shape[1])
        a1_dot, c1_dot, a2_dot, c2_dot = z[:4]
        d_dot, omega = z[4:7], z[7:]
        rate_1 = planar.ball_rotation_rate(1, t1, a1_dot, c1_dot, d, d_dot, R)
        rate_2 = planar.ball_rotation_rate(2, t2, a2_dot, c2_dot, d, d_dot, R)
        v = planar.forward_velocity((t1, t2), (a1_dot, a2_dot), R)
        worst = max(worst, abs(rate_1 - omega[1]), abs(rate_2 - omega[1]))
        worst = max(worst, abs(v[0] - d_dot[0]), abs(v[2] - d_dot[2]))
        # Eq. 11 as printed: R θ̇_D = r(−θ̇_C2 + θ̇_A2) + (r + R) θ̇_DC2.
        dc2 = planar.theta_dc_rate(2, t2, a2_dot, d, d_dot)
        printed = (r * (-c2_dot + a2_dot) + (r + R) * dc2) / R
        printed_off = max(printed_off, abs(printed - omega[1]))
        # And the inverse: the roller rates that realise that ball rate are the ones used.
        for i, t, ad, cd in ((1, t1, a1_dot, c1_dot), (2, t2, a2_dot, c2_dot)):
            got = planar.roller_rate(i, t, ad, d, d_dot, omega[1], R)
            worst = max(worst, abs(got - cd))
    assert worst < 1e-9, worst
    assert printed_off > 1e-3
