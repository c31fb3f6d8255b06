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
    """:func:`fit_centre_to_contacts` for a sphere, vectorised over the rollers (hot path).

    The roller placements (K×3 centres and Z axes, from one kinematics update) are inputs,
    so that the caller computes them once per tick and shares them with the QP assembly.

    Returns:
        The fitted centre (3) and the gaps at the start (K), or ``None`` when a contact
        lies off a roller's side (the caller then uses :func:`fit_centre_to_contacts`).

    Raises:
        ContactError: the centre lies on a roller axis.
    """
    position = np.array(centre_G, dtype=float)
    half = 0.5 * roller_length_m
    gaps0 = np.zeros(len(roller_centres_G))
    sqrt_w = gaps0
    for it in range(iterations):
        rel = position - roller_centres_G
        axial = (roller_axes_G * rel).sum(axis=1)
        if np.abs(axial).max() > half:
            return None
        radial = rel - axial[:, None] * roller_axes_G
        rho = np.sqrt((radial * radial).sum(axis=1))
        if rho.min() < 1e-12:
            raise ContactError("object centre on a roller axis")
        gaps_all = rho - roller_radius_m - sphere_radius_m
        if it == 0:
            gaps0 = gaps_all
            weights = np.clip(1.0 - gaps_all / CLEAR_M, 0.0, 1.0)
            if not weights.any():
                break
            sqrt_w = np.sqrt(weights)
        delta = _centre_step(radial / rho[:, None], gaps_all, sqrt_w, target_gap_m)
        position = position + delta
        if float(np.sqrt(delta @ delta)) < 1e-9:
            break
    return position, gaps0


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
