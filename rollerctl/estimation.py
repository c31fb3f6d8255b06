"""Object position from the fingers' contact geometry: the estimate the joints imply.

Odometry integrates the object twist from joint rates; nothing in it keeps the estimated
centre where the fingers actually touch the object. On a real (or simulated) hand the
contacts are compliant and the squeeze moves the object by fractions of a millimetre,
which the no-slip model does not see, and those errors pile up. The contacts themselves
measure the centre along their normals: with the joints measured, each contact gap is a
residual of the centre position. :func:`fit_centre_to_contacts` solves

    min_δ  Σ_i w_i (gap_i + n_i·δ)²,   δ in the span the normals observe

(a Gauss-Newton step on the contact gaps; directions no contact sees stay as they are)
and returns the corrected pose: orientation untouched, centre moved by δ. The controller
service blends it into the odometry every tick (``Controller.correct``).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from rollerctl.contact import ObjectShape, contacts
from rollerctl.exceptions import ContactError
from rollerctl.model import HandModel

#: Largest correction [m] applied in one call (a contact lost by more is not a measurement).
MAX_STEP_M = 0.003
#: A contact with a gap above this [m] is clear of the object and takes no part in the fit.
CLEAR_M = 5e-4
#: Directions whose squared sum of normal components is below this are not observed by the
#: contacts and are left to odometry (a tilted V roller's normal has a ~1 % vertical part).
MIN_OBSERVABILITY = 0.05

Vec3 = tuple[float, float, float]


def _centre_step(
    normals: np.ndarray, gaps_all: np.ndarray, sqrt_w: np.ndarray, target_gap_m: float
) -> np.ndarray:
    """One Gauss-Newton step δ (3) of the centre, within the span the normals observe."""
    normals = normals * sqrt_w[:, None]
    gaps = (gaps_all - target_gap_m) * sqrt_w
    eigval, eigvec = np.linalg.eigh(normals.T @ normals)
    seen = eigval > MIN_OBSERVABILITY
    rhs = eigvec.T @ (normals.T @ gaps)
    if seen.all():
        delta = -(eigvec @ (rhs / eigval))
    else:
        delta = -eigvec[:, seen] @ (rhs[seen] / eigval[seen])
    norm = float(np.sqrt(delta @ delta))
    if norm > MAX_STEP_M:
        delta *= MAX_STEP_M / norm
    return delta


def _solve_sym3(
    m00: float, m01: float, m02: float, m11: float, m12: float, m22: float, v: Vec3
) -> Vec3:
    """M⁻¹ v for a symmetric, invertible 3×3 M, by the adjugate."""
    k00 = m11 * m22 - m12 * m12
    k01 = m02 * m12 - m01 * m22
    k02 = m01 * m12 - m11 * m02
    k11 = m00 * m22 - m02 * m02
    k12 = m01 * m02 - m00 * m12
    k22 = m00 * m11 - m01 * m01
    det = m00 * k00 + m01 * k01 + m02 * k02
    v0, v1, v2 = v
    return (
        (k00 * v0 + k01 * v1 + k02 * v2) / det,
        (k01 * v0 + k11 * v1 + k12 * v2) / det,
        (k02 * v0 + k12 * v1 + k22 * v2) / det,
    )


def _eigvec_sym3(
    m00: float, m01: float, m02: float, m11: float, m12: float, m22: float, lam: float
) -> Vec3:
    """Unit eigenvector of a symmetric 3×3 M for a simple eigenvalue ``lam``.

    The largest cross product of two rows of M − λI (they span the orthogonal complement).
    """
    a0 = (m00 - lam, m01, m02)
    a1 = (m01, m11 - lam, m12)
    a2 = (m02, m12, m22 - lam)
    best = (0.0, 0.0, 0.0)
    best_n = -1.0
    for x, y in ((a0, a1), (a0, a2), (a1, a2)):
        c = (x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0])
        n = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
        if n > best_n:
            best, best_n = c, n
    scale = 1.0 / math.sqrt(best_n)
    return best[0] * scale, best[1] * scale, best[2] * scale


def _observed_step(
    m00: float,
    m01: float,
    m02: float,
    m11: float,
    m12: float,
    m22: float,
    v0: float,
    v1: float,
    v2: float,
) -> Vec3:
    """δ = −Σ_seen u uᵀ v / λ over the eigenpairs (λ, u) of M with λ > MIN_OBSERVABILITY.

    The float form of :func:`_centre_step` (M = NᵀN, v = Nᵀ gaps). Every direction seen:
    δ = −M⁻¹ v (Sylvester's criterion on M − λ_min I). One direction unseen, eigenpair
    (λ₁, u₁): δ = −((M + (1 − λ₁) u₁u₁ᵀ)⁻¹ v − u₁ (u₁·v)). One seen, (λ₃, u₃):
    δ = −u₃ (u₃·v) / λ₃. Eigenvalues by the trigonometric method; each one used is
    well conditioned there (simple, and separated from the threshold's other side).
    """
    lim = MIN_OBSERVABILITY
    v = (v0, v1, v2)
    a00, a11, a22 = m00 - lim, m11 - lim, m22 - lim
    c0 = a11 * a22 - m12 * m12
    c1 = m02 * m12 - m01 * a22
    c2 = m01 * m12 - a11 * m02
    if a00 > 0.0 and a00 * a11 - m01 * m01 > 0.0 and a00 * c0 + m01 * c1 + m02 * c2 > 0.0:
        d = _solve_sym3(m00, m01, m02, m11, m12, m22, v)
        return -d[0], -d[1], -d[2]
    q = (m00 + m11 + m22) / 3.0
    b00, b11, b22 = m00 - q, m11 - q, m22 - q
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (m01 * m01 + m02 * m02 + m12 * m12)
    if p2 <= 1e-30:  # M = q I: nothing seen (q ≤ lim, or Sylvester would have passed)
        return 0.0, 0.0, 0.0
    p = math.sqrt(p2 / 6.0)
    det_b = (
        b00 * (b11 * b22 - m12 * m12)
        - m01 * (m01 * b22 - m12 * m02)
        + m02 * (m01 * m12 - b11 * m02)
    )
    r = min(max(0.5 * det_b / (p * p * p), -1.0), 1.0)
    phi = math.acos(r) / 3.0
    lam3 = q + 2.0 * p * math.cos(phi)
    lam1 = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    lam2 = 3.0 * q - lam1 - lam3
    if lam3 <= lim:
        return 0.0, 0.0, 0.0
    if lam2 <= lim:  # one direction seen
        u = _eigvec_sym3(m00, m01, m02, m11, m12, m22, lam3)
        k = -(u[0] * v0 + u[1] * v1 + u[2] * v2) / lam3
        return k * u[0], k * u[1], k * u[2]
    u = _eigvec_sym3(m00, m01, m02, m11, m12, m22, lam1)
    s = 1.0 - lam1
    y = _solve_sym3(
        m00 + s * u[0] * u[0],
        m01 + s * u[0] * u[1],
        m02 + s * u[0] * u[2],
        m11 + s * u[1] * u[1],
        m12 + s * u[1] * u[2],
        m22 + s * u[2] * u[2],
        v,
    )
    k = u[0] * v0 + u[1] * v1 + u[2] * v2
    return -(y[0] - k * u[0]), -(y[1] - k * u[1]), -(y[2] - k * u[2])


def fit_sphere_centre(
    sphere_radius_m: float,
    centre_G: np.ndarray,
    roller_centres_G: np.ndarray,
    roller_axes_G: np.ndarray,
    roller_radius_m: float,
    roller_length_m: float,
    target_gap_m: float = 0.0,
    iterations: int = 2,
) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`fit_centre_to_contacts` for a sphere on the rollers' sides (the hot path).

    The roller placements (K×3 centres and Z axes, from one kinematics update) are inputs,
    so that the caller computes them once per tick and shares them with the QP assembly.
    The K ≤ 3 contacts are 3-vectors: plain float arithmetic, and the normal equations
    ``M δ = −Σ wᵢ (gapᵢ − target) nᵢ`` with ``M = Σ wᵢ nᵢ nᵢᵀ`` solved in closed form when
    every eigenvalue of M exceeds :data:`MIN_OBSERVABILITY` (M − λ_min I positive definite,
    Sylvester's criterion); otherwise the eigen-decomposition of :func:`_centre_step`.

    Returns:
        The fitted centre (3) and the gaps at the start (K), or ``None`` when a contact
        lies off a roller's side (the caller then uses :func:`fit_centre_to_contacts`).

    Raises:
        ContactError: the centre lies on a roller axis.
    """
    px, py, pz = np.asarray(centre_G, dtype=float).tolist()
    half = 0.5 * roller_length_m
    rollers = list(zip(roller_centres_G.tolist(), roller_axes_G.tolist(), strict=True))
    offset = roller_radius_m + sphere_radius_m
    gaps0: list[float] = [0.0] * len(rollers)
    weights: list[float] = gaps0
    for it in range(iterations):
        # Per contact: normal, gap, weight (first iteration), and the normal equations
        # accumulated in the same pass (contact order as a separate loop would take).
        gaps: list[float] = []
        if it == 0:
            weights = []
        m00 = m01 = m02 = m11 = m12 = m22 = v0 = v1 = v2 = 0.0
        for k, ((cx, cy, cz), (ax, ay, az)) in enumerate(rollers):
            rx, ry, rz = px - cx, py - cy, pz - cz
            axial = ax * rx + ay * ry + az * rz
            if abs(axial) > half:
                return None
            rx, ry, rz = rx - axial * ax, ry - axial * ay, rz - axial * az
            rho = math.sqrt(rx * rx + ry * ry + rz * rz)
            if rho < 1e-12:
                raise ContactError("object centre on a roller axis")
            nx, ny, nz = rx / rho, ry / rho, rz / rho
            gap = rho - offset
            gaps.append(gap)
            if it == 0:
                # A finger clear of the object does not measure its centre: each contact
                # counts with a weight falling from 1 (touching or compressed) to 0 at CLEAR_M.
                w = 1.0 - gap / CLEAR_M
                w = 0.0 if w < 0.0 else 1.0 if w > 1.0 else w  # min(max(w, 0), 1)
                weights.append(w)
            else:
                w = weights[k]
            m00 += w * nx * nx
            m01 += w * nx * ny
            m02 += w * nx * nz
            m11 += w * ny * ny
            m12 += w * ny * nz
            m22 += w * nz * nz
            e = w * (gap - target_gap_m)
            v0 += e * nx
            v1 += e * ny
            v2 += e * nz
        if it == 0:
            gaps0 = gaps
            if not any(weights):
                break
        dx, dy, dz = _observed_step(m00, m01, m02, m11, m12, m22, v0, v1, v2)
        norm = math.sqrt(dx * dx + dy * dy + dz * dz)
        if norm > MAX_STEP_M:
            scale = MAX_STEP_M / norm
            dx, dy, dz = dx * scale, dy * scale, dz * scale
        px, py, pz = px + dx, py + dy, pz + dz
        if norm < 1e-9:
            break
    return np.array((px, py, pz)), np.array(gaps0)


def fit_centre_to_contacts(
    model: HandModel,
    theta: np.ndarray,
    shape: ObjectShape,
    pose_G: pin.SE3,
    fingers: tuple[int, ...],
    target_gap_m: float = 0.0,
    iterations: int = 2,
) -> tuple[pin.SE3, np.ndarray]:
    """Object pose whose centre best fits the contact gaps of ``fingers`` at ``theta``.

    Args:
        model: the hand model (its data is overwritten).
        theta: measured joint angles [rad].
        shape: the object shape.
        pose_G: current estimate.
        fingers: fingers in contact.
        target_gap_m: the gap the fit aims at (negative: the contacts' compression).
        iterations: Gauss-Newton iterations.

    Returns:
        The corrected pose and the gaps [m] of ``fingers`` at the start.
    """
    position = np.array(pose_G.translation, dtype=float)
    gaps0 = np.zeros(len(fingers))
    if not fingers:
        return pose_G, gaps0
    model.update(theta)
    for it in range(iterations):
        pose = pin.SE3(pose_G.rotation, position)
        cs = contacts(model, theta, shape, pose, fingers, update=False)
        gaps_all = np.array([cs[i].gap_m for i in fingers])
        if it == 0:
            gaps0 = gaps_all
            # A finger clear of the object does not measure its centre: each contact counts
            # with a weight falling from 1 (touching or compressed) to 0 at CLEAR_M, so that
            # a finger drifting in and out of contact never switches the fit abruptly.
            weights = np.clip(1.0 - gaps_all / CLEAR_M, 0.0, 1.0)
            if not weights.any():
                break
        normals = np.array([cs[i].normal_G for i in fingers])
        delta = _centre_step(normals, gaps_all, np.sqrt(weights), target_gap_m)
        position = position + delta
        if float(np.linalg.norm(delta)) < 1e-9:
            break
    return pin.SE3(pose_G.rotation, position), gaps0
