"""Object estimate from the joints (odometry), optionally corrected by a pose measurement.

Without vision the hand knows the object only through its joints: the object twist that
best explains the measured joint rates through the no-slip model of the contacts,

    ν = argmin_ν ‖Gᵀ ν − J_h θ̇_measured‖   (tier by tier: :func:`twist_from_joint_rates`),

is integrated over the period (centre: p += v dt; orientation: R ← exp3(ω dt) R, ω in G).
An external measurement (motion capture, vision, the sim's ground truth in tests) is blended
in by a complementary filter: position and rotation moved a fraction ``gain`` toward it.

The orientation is dead reckoning: nothing the joints measure fixes it, so its error can
only grow between measurements. :attr:`Odometry.orientation_uncertainty_rad` says by how
much it may have. It grows, per tick, by what the last tier of rows (the spin of contacts
whose spin may slip) says and the twist does not explain,

    dσ = (‖J θ̇ − Gᵀ ν‖_last tier + drift · ‖ω‖) dt,

a torsional slip the joints see: two such contacts that disagree leave the rotation they
alone observe (about the line through two point contacts) anywhere between their readings.
``drift`` covers what the rows cannot see: the model's error where nothing slips
(:data:`ORIENTATION_DRIFT`: the contact geometry, compliance) and, while fingers 1 and 2
turn in a transition, a torsional slip both contacts share (:data:`TURN_DRIFT`).
A measured pose takes back its gain's share of it; a reset to a known pose clears it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dpotrf, dpotrs

from rollerctl.linalg import symmetric_eigen

__all__ = [
    "ORIENTATION_DRIFT",
    "TURN_DRIFT",
    "Odometry",
    "Rows",
    "integrate_pose",
    "twist_from_joint_rates",
]

#: Orientation error the estimate may gather where nothing slips [rad per rad turned]: the
#: three-ball matrix's transitions and motions err by at most 0.5 % of their turn there.
ORIENTATION_DRIFT = 0.01
#: ... while fingers 1 and 2 turn: the ball turns with the pivots' spin, passed on by the
#: contacts' torsional friction, which a heavy ball or a low friction makes slip at both
#: contacts alike, unseen by their rows: the default grid's switches err by up to 7.3 %
#: of their turn (HHH → VV× with a 200 g ball of 30 mm at μ 1.0: the ball turned 96.5°,
#: the estimate 89.9°).
TURN_DRIFT = 0.08


#: Rows ``J θ̇ = Gᵀ ν`` of one tier of evidence: (J (m × 9), Gᵀ (m × 6)).
Rows = tuple[np.ndarray, np.ndarray]


def twist_from_joint_rates(
    tiers: Sequence[Rows], theta_dot: np.ndarray, rank_tol: float = 1e-9
) -> np.ndarray:
    """Least-squares object twist (6) of no-slip rows ``J θ̇ = Gᵀ ν``, tier by tier.

    The first tier (the driving contacts) fixes every twist direction it observes; each
    further tier (a support's rows, then the spin of contacts that may slip) only the
    directions the tiers before it leave unobserved, least squares within that null space.
    Two point contacts, for example, cannot see a rotation about the line through them
    (VVH's Fig. 5 rolling): a support contact does. Directions no tier observes are 0.
    """
    nu = np.zeros(6)
    null = np.eye(6)  # basis of the directions not yet observed
    for J, G_T in tiers:
        if not len(J):
            continue
        a = G_T @ null
        gram = a.T @ a
        rhs = a.T @ (J @ theta_dot - G_T @ nu)
        if null.shape[1] == 6:
            # The common, full-rank case: a Cholesky factor whose smallest pivot passes the
            # rank test solves the normal equations (LAPACK's flags positional: f2py parses
            # keywords at a cost above this 6×6 solve).
            chol, info = dpotrf(gram, 1)  # lower
            if info == 0 and np.diag(chol).min() ** 2 > rank_tol * np.trace(gram):
                return dpotrs(chol, rhs, 1)[0]
        eigval, eigvec = symmetric_eigen(gram)
        keep = eigval > rank_tol * max(float(eigval[-1]), 1e-300)
        nu = nu + null @ (eigvec[:, keep] @ ((eigvec[:, keep].T @ rhs) / eigval[keep]))
        null = null @ eigvec[:, ~keep]
        if not null.shape[1]:
            break
    return nu


class Odometry:
    """Integrates the object pose (in G) from joint rates; blends external measurements."""

    def __init__(self, pose_G: pin.SE3) -> None:
        self.pose_G = pin.SE3(pose_G)
        self.twist = np.zeros(6)
        #: How far the orientation may be from the truth [rad] (module docstring).
        self.orientation_uncertainty_rad = 0.0

    def reset(self, pose_G: pin.SE3) -> None:
        """Restart from a known pose."""
        self.pose_G = pin.SE3(pose_G)
        self.twist = np.zeros(6)
        self.orientation_uncertainty_rad = 0.0

    def integrate(
        self,
        tiers: Sequence[Rows],
        theta_dot: np.ndarray,
        dt: float,
        drift: float = ORIENTATION_DRIFT,
    ) -> np.ndarray:
        """Advance the estimate by the twist the joint rates imply over ``dt``; returns ν.

        ``drift``: the orientation error per radian turned that no row shows (the docstring).
        """
        nu = twist_from_joint_rates(tiers, theta_dot)
        self.twist = nu
        self.pose_G = integrate_pose(self.pose_G, nu, dt)
        slip = 0.0
        if tiers and len(tiers[-1][0]):
            J, G_T = tiers[-1]
            slip = float(np.linalg.norm(J @ theta_dot - G_T @ nu))
        self.orientation_uncertainty_rad += (slip + drift * float(np.linalg.norm(nu[3:]))) * dt
        return nu

    def correct(self, measured_pose_G: pin.SE3, gain: float) -> None:
        """Complementary blend toward a measured pose (gain 0: ignore, 1: replace)."""
        gain = float(np.clip(gain, 0.0, 1.0))
        self.orientation_uncertainty_rad *= 1.0 - gain
        p = self.pose_G.translation + gain * (measured_pose_G.translation - self.pose_G.translation)
        delta = pin.log3(measured_pose_G.rotation @ self.pose_G.rotation.T)
        r = pin.exp3(gain * delta) @ self.pose_G.rotation
        self.pose_G = pin.SE3(r, p)

    def correct_position(self, measured_position_G: np.ndarray, gain: float) -> None:
        """:meth:`correct` toward a measurement of the centre only (orientation kept)."""
        gain = min(max(float(gain), 0.0), 1.0)
        t = self.pose_G.translation
        self.pose_G = pin.SE3(self.pose_G.rotation, t + gain * (measured_position_G - t))


def integrate_pose(pose_G: pin.SE3, twist: np.ndarray, dt: float) -> pin.SE3:
    """Pose after ``dt`` under a twist (v of the centre, ω) expressed in G."""
    step = twist * dt  # one product for both halves (the same values as each half's)
    r = pin.exp3(step[3:]) @ pose_G.rotation
    return pin.SE3(r, pose_G.translation + step[:3])
