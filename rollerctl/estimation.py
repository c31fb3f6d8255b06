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
controller blends it into the odometry every tick.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from rollerctl.contact import ObjectShape, roller_contacts
from rollerctl.linalg import clamp, symmetric_eigen
from rollerctl.model import HandModel, RollerKinematics
from rollerctl.params import HandParams

__all__ = ["CLEAR_M", "MAX_STEP_M", "MIN_OBSERVABILITY", "fit_centre", "fit_centre_to_contacts"]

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
    eigval, eigvec = symmetric_eigen(normals.T @ normals)
    seen = eigval > MIN_OBSERVABILITY
    rhs = eigvec.T @ (normals.T @ gaps)
    delta = -eigvec[:, seen] @ (rhs[seen] / eigval[seen])
    norm = float(np.sqrt(delta @ delta))
    if norm > MAX_STEP_M:
        delta *= MAX_STEP_M / norm
    return delta


def fit_centre(
    shape: ObjectShape,
    pose_G: pin.SE3,
    rollers: RollerKinematics,
    fingers: tuple[int, ...],
    params: HandParams,
    target_gap_m: float = 0.0,
    iterations: int = 2,
    clear_m: float = CLEAR_M,
) -> tuple[np.ndarray, np.ndarray]:
    """The centre (3) that best fits the contact gaps of ``fingers``, and their gaps at the start.

    Args:
        shape: the object shape.
        pose_G: current estimate (its orientation is kept).
        rollers: the roller kinematics of ``fingers`` (rows in that order), from the
            measured joints.
        fingers: fingers in contact.
        params: the hand's dimensions (roller radius and length).
        target_gap_m: the gap the fit aims at (negative: the contacts' compression).
        iterations: Gauss-Newton iterations.
        clear_m: a finger this far from the object at the start is clear of it (weight 0;
            ``inf``: every finger is known to touch it).

    Raises:
        ContactError: the centre lies on a roller axis.
    """
    position = np.array(pose_G.translation, dtype=float)
    gaps0 = np.zeros(len(fingers))
    if not fingers:
        return position, gaps0
    for it in range(iterations):
        found = roller_contacts(shape, pin.SE3(pose_G.rotation, position), rollers, params, fingers)
        if it == 0:
            gaps0 = found.gap_m
            # A finger clear of the object does not measure its centre: each contact counts
            # with a weight falling from 1 (touching or compressed) to 0 at CLEAR_M, so that
            # a finger drifting in and out of contact never switches the fit abruptly.
            weights = clamp(1.0 - gaps0 / clear_m, 0.0, 1.0)
            if not weights.any():
                break
        delta = _centre_step(found.normal_G, found.gap_m, np.sqrt(weights), target_gap_m)
        position = position + delta
        if float(np.linalg.norm(delta)) < 1e-9:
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
    clear_m: float = CLEAR_M,
    update: bool = True,
) -> tuple[pin.SE3, np.ndarray]:
    """:func:`fit_centre` at joint angles ``theta``: the corrected pose and the starting gaps.

    Args:
        model: the hand model (its data is overwritten).
        theta: measured joint angles [rad].
        shape: the object shape.
        pose_G: current estimate.
        fingers: fingers in contact.
        target_gap_m: the gap the fit aims at (negative: the contacts' compression).
        iterations: Gauss-Newton iterations.
        clear_m: see :func:`fit_centre`.
        update: update the model's kinematics at ``theta`` first (False: it already is).
    """
    if update:
        model.update(theta)
    centre, gaps0 = fit_centre(
        shape,
        pose_G,
        model.roller_kinematics().rows(fingers),
        fingers,
        model.params,
        target_gap_m,
        iterations,
        clear_m,
    )
    return pin.SE3(pose_G.rotation, centre), gaps0
