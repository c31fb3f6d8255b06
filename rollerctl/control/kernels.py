"""PROTOTYPE (not used by the controller): per-tick computations as compiled kernels.

This module measures what compiling the per-tick math would gain (issue 8, "Speed"). It
holds the same computations as the NumPy path, compiled by numba (an optional dependency:
``pip install numba``):

- :func:`sphere_contacts`: :meth:`rollerctl.contact.Sphere.contacts_with_rollers`, the exact
  contact of a sphere with K finite roller cylinders (side, rim or end cap);
- :func:`contact_rows`: :meth:`rollerctl.control.context.ContactRows.of`, the (K, 5, 15)
  velocity rows of the contacts over x = (θ̇, ν);
- :func:`twist_from_joint_rates`: :func:`rollerctl.odometry.twist_from_joint_rates`, the
  estimate's tiered least squares.

``tests/test_kernels.py`` checks each against the NumPy path on the controller's inputs;
``tools/speed/kernel_swap.py`` puts them in the controller's path for the measurements
(``tools/speed/run_callgrind.sh … --kernels``, ``tools/speed/kernel_ratio.py``). Were they
made the one implementation, the NumPy formulas would stay only as the test reference
(docs/controller.md, "Performance").
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit

from rollerctl.contact import RollerContacts
from rollerctl.control.context import N_Q, N_X, NORMAL, ROWS_PER_CONTACT, SPIN, ContactRows
from rollerctl.exceptions import ContactError

__all__ = ["contact_rows", "sphere_contacts", "twist_from_joint_rates"]


@njit(cache=True)
def _sphere_contacts(centre, roller_centres, axes, radius, length, sphere_radius):
    k_count = roller_centres.shape[0]
    point = np.empty((k_count, 3))
    object_point = np.empty((k_count, 3))
    normal = np.empty((k_count, 3))
    gap = np.empty(k_count)
    axial = np.empty(k_count)
    on_side = np.empty(k_count, dtype=np.bool_)
    half = 0.5 * length
    for k in range(k_count):
        rel = centre - roller_centres[k]
        a = rel[0] * axes[k, 0] + rel[1] * axes[k, 1] + rel[2] * axes[k, 2]
        radial = rel - a * axes[k]
        rho = math.sqrt(radial[0] ** 2 + radial[1] ** 2 + radial[2] ** 2)
        if rho < 1e-12:
            return k, point, object_point, normal, gap, axial, on_side
        direction = radial / rho
        axial[k] = a
        on_side[k] = abs(a) <= half
        if on_side[k]:
            point[k] = roller_centres[k] + a * axes[k] + radius * direction
            normal[k] = direction
            gap[k] = rho - radius - sphere_radius
        else:  # the closest point of the solid cylinder: on the end cap disc or its rim
            foot = (
                roller_centres[k]
                + min(max(a, -half), half) * axes[k]
                + min(rho, radius) * direction
            )
            d = centre - foot
            dist = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
            point[k] = foot
            normal[k] = d / dist
            gap[k] = dist - sphere_radius
        object_point[k] = centre - sphere_radius * normal[k]
    return -1, point, object_point, normal, gap, axial, on_side


def sphere_contacts(
    centre_G: np.ndarray,
    roller_centres_G: np.ndarray,
    roller_axes_G: np.ndarray,
    radius_m: float,
    length_m: float,
    sphere_radius_m: float,
    fingers: tuple[int, ...],
) -> RollerContacts:
    """:meth:`rollerctl.contact.Sphere.contacts_with_rollers`, compiled.

    Raises:
        ContactError: the centre lies on a roller axis.
    """
    bad, point, object_point, normal, gap, axial, on_side = _sphere_contacts(
        centre_G, roller_centres_G, roller_axes_G, radius_m, length_m, sphere_radius_m
    )
    if bad >= 0:
        raise ContactError(f"finger {fingers[bad]}: object centre on the roller axis")
    return RollerContacts(tuple(fingers), point, object_point, normal, gap, axial, on_side)


@njit(cache=True)
def _cross(a, b):
    return np.array(
        (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    )


@njit(cache=True)
def _contact_rows(point, object_point, normal, roller_centres, jacobians, centre):
    k_count = point.shape[0]
    block = np.zeros((k_count, ROWS_PER_CONTACT, N_X))
    for k in range(k_count):
        lever = point[k] - roller_centres[k]  # p − C: the roller's point from its centre
        arm = object_point[k] - centre  # s − o: the object's point from its centre
        n = normal[k]
        for j in range(N_Q):  # J_full(p) θ̇: v_C + ω × (p − C), per joint rate
            w = jacobians[k, 3:, j]
            v = jacobians[k, :3, j] + _cross(w, lever)
            block[k, :3, j] = v
            block[k, SPIN, j] = n[0] * w[0] + n[1] * w[1] + n[2] * w[2]
        for r in range(3):  # −G_fullᵀ(s) ν = −v − ω × (s − o) = −v + (s − o) × ω
            block[k, r, N_Q + r] = -1.0
        block[k, 0, N_Q + 4], block[k, 0, N_Q + 5] = -arm[2], arm[1]
        block[k, 1, N_Q + 3], block[k, 1, N_Q + 5] = arm[2], -arm[0]
        block[k, 2, N_Q + 3], block[k, 2, N_Q + 4] = -arm[1], arm[0]
        for r in range(3):  # the spin's object part: −nᵀω
            block[k, SPIN, N_Q + 3 + r] = -n[r]
        for j in range(N_X):  # the normal row: nᵀ of the linear rows
            linear = block[k, :3, j]
            block[k, NORMAL, j] = n[0] * linear[0] + n[1] * linear[1] + n[2] * linear[2]
    return block


def contact_rows(
    contacts: RollerContacts,
    roller_centres_G: np.ndarray,
    roller_jacobians: np.ndarray,
    centre_G: np.ndarray,
) -> ContactRows:
    """:meth:`rollerctl.control.context.ContactRows.of`, compiled."""
    return ContactRows(
        _contact_rows(
            contacts.point_G,
            contacts.object_point_G,
            contacts.normal_G,
            roller_centres_G,
            roller_jacobians,
            np.ascontiguousarray(centre_G),
        )
    )


@njit(cache=True)
def _twist_from_tiers(j_rows, g_rows, bounds, theta_dot, rank_tol):
    nu = np.zeros(6)
    null = np.eye(6)  # basis of the directions not yet observed
    for t in range(len(bounds) - 1):
        lo, hi = bounds[t], bounds[t + 1]
        if hi == lo:
            continue
        g_t = g_rows[lo:hi]
        a = g_t @ null
        gram = a.T @ a
        rhs = a.T @ (j_rows[lo:hi] @ theta_dot - g_t @ nu)
        if null.shape[1] == 6:  # the common, full-rank case: Cholesky, if it passes the test
            full = True
            try:
                chol = np.linalg.cholesky(gram)
            except Exception:
                full = False
            if full and np.diag(chol).min() ** 2 > rank_tol * np.trace(gram):
                return np.linalg.solve(chol.T, np.linalg.solve(chol, rhs))
        eigval, eigvec = np.linalg.eigh(gram)
        keep = eigval > rank_tol * max(eigval[-1], 1e-300)
        seen = eigvec[:, keep]
        nu = nu + null @ (seen @ ((seen.T @ rhs) / eigval[keep]))
        null = null @ np.ascontiguousarray(eigvec[:, ~keep])
        if null.shape[1] == 0:
            break
    return nu


def twist_from_joint_rates(
    tiers: Sequence[tuple[np.ndarray, np.ndarray]], theta_dot: np.ndarray, rank_tol: float = 1e-9
) -> np.ndarray:
    """:func:`rollerctl.odometry.twist_from_joint_rates`, compiled (tiers stacked for the call)."""
    bounds = np.cumsum([0] + [len(j) for j, _ in tiers])
    return _twist_from_tiers(
        np.concatenate([j for j, _ in tiers]),
        np.concatenate([g for _, g in tiers]),
        bounds,
        np.ascontiguousarray(theta_dot, dtype=float),
        rank_tol,
    )
