"""Closed-form decompositions of a rotation onto one, two or three given axes.

``A = Rot(e_k, θ_k) ⋯ Rot(e_1, θ_1)`` for unit axes ``e_i`` (Davenport angles; Z-X-Z Euler
angles are the case e = (z, x, z)): the middle angle from the scalar condition
``e_3ᵀ A e_1 = e_3ᵀ Rot(e_2, θ_2) e_1`` (an equation ``a cos θ + b sin θ = c``), the outer
ones from Paden–Kahan's first subproblem (the angle about an axis taking one vector to
another). With fewer than three axes (or a middle condition out of reach), the candidates
are the nearest such angles. Every candidate comes with its residual rotation, each angle
wrapped to (−π, π]; the caller decides which residual is close enough.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

__all__ = ["angle_about", "decompose", "rotation_about", "wrap_rad"]


def wrap_rad(angle_rad: float) -> float:
    """The angle [rad] wrapped to (−π, π]."""
    out = math.remainder(angle_rad, 2.0 * math.pi)
    return math.pi if out == -math.pi else out


def rotation_about(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """Rotation matrix of ``angle_rad`` about the unit vector ``axis``."""
    return pin.exp3(np.asarray(axis, dtype=float) * angle_rad)


def angle_about(axis: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
    """Angle [rad] about ``axis`` that takes ``p`` closest to ``q`` (Paden–Kahan 1).

    0 when ``p`` or ``q`` lies on the axis (every angle is as good).
    """
    p_perp = p - axis * (axis @ p)
    q_perp = q - axis * (axis @ q)
    if np.linalg.norm(p_perp) < 1e-12 or np.linalg.norm(q_perp) < 1e-12:
        return 0.0
    return math.atan2(float(axis @ np.cross(p_perp, q_perp)), float(p_perp @ q_perp))


def _residual_rad(a: np.ndarray, axes: Sequence[np.ndarray], angles: Sequence[float]) -> float:
    r = np.eye(3)
    for e, t in zip(axes, angles, strict=True):
        r = rotation_about(e, t) @ r
    return float(np.linalg.norm(pin.log3(r.T @ a)))


def _middle_angles(a: np.ndarray, e1: np.ndarray, e2: np.ndarray, e3: np.ndarray) -> list[float]:
    """θ_2 with e_3ᵀ Rot(e_2, θ_2) e_1 = e_3ᵀ A e_1: two roots, one (the nearest) if none."""
    c12, c23 = float(e2 @ e1), float(e3 @ e2)
    alpha, beta, gamma = float(e3 @ e1), float(e3 @ np.cross(e2, e1)), c12 * c23
    ca, sb, rhs = alpha - gamma, beta, float(e3 @ a @ e1) - gamma
    rho = math.hypot(ca, sb)
    if rho < 1e-12:  # e_2 parallel to e_1 or e_3: θ_2 is not determined by the condition
        return [0.0]
    ratio = rhs / rho
    phi, delta = math.atan2(sb, ca), math.acos(max(-1.0, min(1.0, ratio)))
    return [phi + delta, phi - delta] if delta > 1e-12 else [phi]


def decompose(
    a: np.ndarray, axes: Sequence[np.ndarray], tol_rad: float = 1e-6
) -> list[tuple[tuple[float, ...], float]]:
    """Angles ``(θ_1, …, θ_k)`` with ``A ≈ Rot(e_k, θ_k) ⋯ Rot(e_1, θ_1)``, k ≤ 3.

    Args:
        a: the rotation matrix to decompose.
        axes: the unit axes e_1 … e_k, in the order they act (e_1 first).
        tol_rad: largest residual rotation [rad] of a returned decomposition.

    Returns:
        (angles, residual [rad]) of each candidate within ``tol_rad`` (none when ``a`` is
        out of reach of these axes), angles wrapped.
    """
    axes = [np.asarray(e, dtype=float) for e in axes]
    candidates: list[tuple[float, ...]] = []
    if len(axes) == 0:
        candidates = [()]
    elif len(axes) == 1:
        (e1,) = axes
        candidates = [(float(pin.log3(a) @ e1),)]
    elif len(axes) == 2:
        e1, e2 = axes
        t2 = angle_about(e2, e1, a @ e1)
        r1 = rotation_about(e2, t2).T @ a
        candidates = [(float(pin.log3(r1) @ e1), t2)]
    elif len(axes) == 3:
        e1, e2, e3 = axes
        for t2 in _middle_angles(a, e1, e2, e3):
            v = rotation_about(e2, t2) @ e1
            t3 = angle_about(e3, v, a @ e1)
            r1 = (rotation_about(e3, t3) @ rotation_about(e2, t2)).T @ a
            candidates.append((float(pin.log3(r1) @ e1), t2, t3))
    else:
        raise ValueError(f"decompose: at most 3 axes, got {len(axes)}")
    out = []
    for c in candidates:
        wrapped = tuple(wrap_rad(t) for t in c)
        residual = _residual_rad(a, axes, wrapped)
        if residual <= tol_rad:
            out.append((wrapped, residual))
    return out
