"""Object estimate from the joints (odometry), optionally corrected by a pose measurement.

Without vision the hand knows the object only through its joints: the object twist that
best explains the measured joint rates through the no-slip model of the driving contacts,

    ν = argmin_ν ‖Gᵀ ν − J_h θ̇_measured‖,

is integrated over the period (centre: p += v dt; orientation: R ← exp3(ω dt) R, ω in G).
An external measurement (motion capture, vision, the sim's ground truth in tests) is blended
in by a complementary filter: position and rotation moved a fraction ``gain`` toward it.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from rollerctl.contact import Contact, ObjectShape, contacts
from rollerctl.grasp import ContactType, build_grasp
from rollerctl.model import HandModel
from rollerctl.params import FINGERS

try:  # SciPy's LAPACK wrappers (a dependency of qpsolvers): the Cholesky of the 6×6 gram
    from scipy.linalg.lapack import dpotrf as _potrf
    from scipy.linalg.lapack import dpotrs as _potrs
except ImportError:  # pragma: no cover - depends on the environment
    _potrf = _potrs = None


def _cholesky_solve(
    gram: list[list[float]], rhs: list[float], rank_tol: float
) -> list[float] | None:
    """Solution of ``gram x = rhs`` by Cholesky, in floats (6×6: cheaper than numpy.linalg).

    ``None`` unless gram is positive definite with every squared pivot above
    ``rank_tol`` × trace (the rank test).
    """
    n = len(rhs)
    chol = [[0.0] * n for _ in range(n)]
    trace = 0.0
    for i in range(n):
        trace += gram[i][i]
    pivot_min = math.inf
    for j in range(n):
        lj = chol[j]
        acc = gram[j][j]
        for k in range(j):
            acc -= lj[k] * lj[k]
        if not acc > 0.0:
            return None
        d = math.sqrt(acc)
        lj[j] = d
        pivot_min = min(pivot_min, d)
        inv = 1.0 / d
        for i in range(j + 1, n):
            li = chol[i]
            acc = gram[i][j]
            for k in range(j):
                acc -= li[k] * lj[k]
            li[j] = acc * inv
    if not pivot_min * pivot_min > rank_tol * trace:
        return None
    y = [0.0] * n
    for i in range(n):
        li = chol[i]
        acc = rhs[i]
        for k in range(i):
            acc -= li[k] * y[k]
        y[i] = acc / li[i]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= chol[k][i] * x[k]
        x[i] = acc / chol[i][i]
    return x


def twist_from_joint_rates(
    J_h: np.ndarray,
    G_T: np.ndarray,
    theta_dot: np.ndarray,
    J_sec: np.ndarray | None = None,
    G_T_sec: np.ndarray | None = None,
    rank_tol: float = 1e-9,
) -> np.ndarray:
    """Least-squares object twist (6) of the no-slip rows ``J_h θ̇ = Gᵀ ν``.

    The primary rows (the driving contacts) fix every twist direction they observe; the
    directions they do not (two point contacts cannot see a rotation about the line
    through them — VVH's Fig. 5 rolling) are taken from the secondary rows (a support
    contact), least squares within that null space; without secondary rows they are 0.
    """
    gram = G_T.T @ G_T
    rhs = G_T.T @ (J_h @ theta_dot)
    # The common, full-rank case: Cholesky as the rank test, then the solve with its factor
    # (LAPACK directly: numpy.linalg's wrappers cost more than the 6×6 arithmetic).
    # (Positional flags lower=1, clean=0: f2py parses keywords slowly. The trace as a plain
    # left-to-right sum of the six diagonal floats: ndarray.trace's value, at a third of
    # its cost.)
    if _potrf is not None:
        chol, info = _potrf(gram, 1, 0)
        trace = sum(gram.diagonal().tolist())
        if info == 0 and min(chol.diagonal().tolist()) ** 2 > rank_tol * trace:
            return _potrs(chol, rhs, 1)[0]
    else:  # pragma: no cover - without SciPy (qpsolvers brings it): the same in floats
        nu = _cholesky_solve(gram.tolist(), rhs.tolist(), rank_tol)
        if nu is not None:
            return np.array(nu)
    eigval, eigvec = np.linalg.eigh(gram)
    keep = eigval > rank_tol * max(float(eigval[-1]), 1e-300)
    coords = (eigvec[:, keep].T @ rhs) / eigval[keep]
    nu = eigvec[:, keep] @ coords
    if J_sec is not None and G_T_sec is not None and not np.all(keep) and len(J_sec):
        null = eigvec[:, ~keep]
        a = G_T_sec @ null
        z = np.linalg.lstsq(a, J_sec @ theta_dot - G_T_sec @ nu, rcond=None)[0]
        nu = nu + null @ z
    return nu


class Odometry:
    """Integrates the object pose (in G) from joint rates; blends external measurements."""

    def __init__(self, pose_G: pin.SE3) -> None:
        self.pose_G = pin.SE3(pose_G)
        self.twist = np.zeros(6)

    def reset(self, pose_G: pin.SE3) -> None:
        """Restart from a known pose."""
        self.pose_G = pin.SE3(pose_G)
        self.twist = np.zeros(6)

    def integrate(
        self,
        J_h: np.ndarray,
        G_T: np.ndarray,
        theta_dot: np.ndarray,
        dt: float,
        J_sec: np.ndarray | None = None,
        G_T_sec: np.ndarray | None = None,
    ) -> np.ndarray:
        """Advance the estimate by the twist the joint rates imply over ``dt``; returns ν."""
        nu = twist_from_joint_rates(J_h, G_T, theta_dot, J_sec, G_T_sec)
        self.twist = nu
        self.pose_G = integrate_pose(self.pose_G, nu, dt)
        return nu

    def correct(self, measured_pose_G: pin.SE3, gain: float) -> None:
        """Complementary blend toward a measured pose (gain 0: ignore, 1: replace)."""
        gain = float(np.clip(gain, 0.0, 1.0))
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


class KinematicPlant:
    """A kinematic stand-in for the hand and object (no physics), for tests and benchmarks.

    Joint angles integrate the commanded rates; the object moves by the least-squares twist
    of the no-slip rows of the given contacts, built by :mod:`rollerctl.grasp` (a code path
    independent of the controller's own row assembly).
    """

    def __init__(
        self,
        model: HandModel,
        shape: ObjectShape,
        theta_rad: np.ndarray,
        object_pose_G: pin.SE3,
    ) -> None:
        self.model = model
        self.shape = shape
        self.theta_rad = np.array(theta_rad, dtype=float)
        self.object_pose_G = pin.SE3(object_pose_G)

    def contacts(self, fingers: tuple[int, ...] = FINGERS) -> dict[int, Contact]:
        """Contacts of the given fingers at the current state."""
        return contacts(self.model, self.theta_rad, self.shape, self.object_pose_G, fingers)

    def step(
        self,
        theta_dot: np.ndarray,
        dt: float,
        types: dict[int, ContactType],
    ) -> np.ndarray:
        """Advance by ``dt`` under joint rates ``theta_dot``; returns the object twist."""
        cs = self.contacts(tuple(types))
        gm = build_grasp(self.model, cs, types, self.object_pose_G.translation)
        nu = twist_from_joint_rates(gm.J_h, gm.G_T, theta_dot) if types else np.zeros(6)
        self.theta_rad = self.theta_rad + np.asarray(theta_dot) * dt
        self.object_pose_G = integrate_pose(self.object_pose_G, nu, dt)
        return nu
