"""The draw-in of the paper's Fig. 8: two horizontal rollers pull a ball up into the grasp.

Fingers 1 and 2 with H rollers (the HHx pivots) stand on the sides of a ball that rests
lower than any grasp holds it (on a table). Counter-rotating the rollers so that their
contact surfaces move up (+Z_G) lifts the ball by friction; the proximals follow it so
that the rollers keep touching. Three pieces of contact geometry, each from the model
(:mod:`rollerctl.contact`), no recorded trajectory:

- :func:`upward_surface_rate`: how fast each roller's surface at its contact moves along
  +Z_G per unit roller rate (its sign turns the rollers the right way; times the measured
  roller rates it predicts the ball's rise where the contacts do not see the height).
- :func:`touching_proximals`: the proximal angles at which the rollers touch the ball at a
  given centre (one Newton step of :func:`rollerctl.contact.solve_proximal`'s equation per
  call, from the previous answer: the centre moves little between ticks).
- :func:`resting_centre`: where the ball rests on a table that the hand's H rollers reach at
  a given contact elevation (the sim's table and the lockstep tests place it there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rollerctl.configurations import nominal_grasp
from rollerctl.contact import (
    Contact,
    ObjectShape,
    Sphere,
    contacts,
    pose_from_position,
    solve_proximal,
)
from rollerctl.model import PROXIMAL_IDX, HandModel, RollerKinematics

__all__ = [
    "DRAWING_FINGERS",
    "DrawInSettings",
    "resting_centre",
    "rise_rate_m_s",
    "touching_proximals",
    "upward_surface_rate",
]

#: The fingers whose H rollers draw the ball in (finger 3 closes once it is in).
DRAWING_FINGERS: tuple[int, ...] = (1, 2)


@dataclass(frozen=True)
class DrawInSettings:
    """Speeds, margins and limits of a draw-in pick-up."""

    roller_rate_rad_s: float = 3.0  # roller speed while drawing in (37.5 mm/s at the surface)
    lead_m: float = 2e-3  # the proximals follow the ball this far above its estimated centre
    #: Fingers 1 and 2's current limit while drawing [N·m]: ~3.6 N per contact, lifting 50 g
    #: from μ = 0.44 and 200 g from μ = 0.65 (the close effort's 1.8 N: 0.51 and 0.94).
    squeeze_effort_nm: float = 0.3
    timeout_s: float = 3.0  # not at the grasp's height by then: refused
    #: The contact fit sets the height only where both normals rise this much (sin of 20°):
    #: nearer the rollers' line a 0.3 mm compression would move it > 1 mm.
    fit_height_sin: float = math.sin(math.radians(20.0))
    lost_lag_rad: float = math.radians(0.3)  # a proximal this close to its target ...
    lost_time_s: float = 0.15  # ... for this long presses on nothing: the ball is lost
    #: Finger 3's current limit closing under the drawn-in ball [N·m] (~0.6 N at its roller:
    #: the close effort's 1.7 N lifts a ball off rollers 1 and 2 when μ ≤ 0.6).
    support_effort_nm: float = 0.05
    #: Where the sim's table puts the ball: its H rollers meet it this far above its centre.
    table_elevation_rad: float = math.radians(20.0)


def _contacts_and_rollers(
    model: HandModel,
    theta: np.ndarray,
    shape: ObjectShape,
    pose_G: pin.SE3,
    fingers: tuple[int, ...],
) -> tuple[dict[int, Contact], RollerKinematics]:
    """The fingers' contacts with the object and their rollers' kinematics at ``theta``."""
    found = contacts(model, theta, shape, pose_G, fingers)
    return found, model.roller_kinematics().rows(fingers)


def upward_surface_rate(
    model: HandModel,
    theta: np.ndarray,
    shape: ObjectShape,
    pose_G: pin.SE3,
    fingers: tuple[int, ...],
) -> np.ndarray:
    """Per finger, the +Z_G velocity [m/s] of the roller's surface at the contact per rad/s.

    The surface point p of roller i turning at ω about its axis a moves at ω a × (p − c)
    (c: the roller's centre).
    """
    found, k = _contacts_and_rollers(model, theta, shape, pose_G, fingers)
    return np.array(
        [np.cross(k.axes_G[n], found[i].point_G - k.centres_G[n])[2] for n, i in enumerate(fingers)]
    )


def rise_rate_m_s(up_m: np.ndarray, roller_rad_s: np.ndarray, roller_radius_m: float) -> float:
    """The ball's rise rate [m/s] between counter-rotating rollers, rolling without slip.

    By symmetry the ball does not spin, so its velocity v Z_G meets each roller's surface
    speed r·ω along the contact's tangent t: v t_z = r ω. With ``up_m`` = r t_z (the
    upward surface rate per rad/s, :func:`upward_surface_rate`), v = r² ω / up — more
    than the surfaces' own upward speed up·ω by 1/t_z², 13 % at contacts 20° off the
    rollers' line.
    """
    up = np.where(np.abs(up_m) > 1e-4, up_m, np.copysign(1e-4, up_m))
    return float(np.mean(roller_radius_m**2 * np.asarray(roller_rad_s) / up))


def touching_proximals(
    model: HandModel,
    theta: np.ndarray,
    shape: ObjectShape,
    pose_G: pin.SE3,
    fingers: tuple[int, ...],
) -> np.ndarray:
    """Proximal angles [rad] of ``fingers`` one Newton step closer to touching the object.

    ``theta``'s proximal entries are the starting guess (the last answer). The gap of
    roller i changes with its proximal angle at −n·v_c (n: the contact normal, from the
    roller to the object; v_c: the roller centre's velocity per unit proximal rate).
    """
    work = np.array(theta, dtype=float)
    found, k = _contacts_and_rollers(model, work, shape, pose_G, fingers)
    angles = np.empty(len(fingers))
    for n, i in enumerate(fingers):
        j = PROXIMAL_IDX[i - 1]
        slope = -float(found[i].normal_G @ k.jacobians[n][:3, j])  # d gap / d angle [m/rad]
        step = -found[i].gap_m / slope if abs(slope) > 1e-6 else 0.0
        angles[n] = work[j] + float(np.clip(step, -0.05, 0.05))
    j = [PROXIMAL_IDX[i - 1] for i in fingers]
    return np.clip(angles, model.lower_rad[j], model.upper_rad[j])


def resting_centre(
    model: HandModel,
    radius_m: float,
    xy_m: tuple[float, float] = (0.0, 0.0),
    elevation_rad: float = DrawInSettings.table_elevation_rad,
) -> np.ndarray:
    """The ball's centre [m] (G) on a table its H rollers reach ``elevation_rad`` above it.

    Searched on the height below the HHx grasp's: the contact of finger 1's H roller,
    touching (:func:`rollerctl.contact.solve_proximal`), rises above the centre as the ball
    goes lower.
    """
    grasp = nominal_grasp("HHx", radius_m, model)
    shape = Sphere(radius_m)
    top = float(grasp.object_position_G[2])
    guess = float(grasp.q[PROXIMAL_IDX[0]])

    def elevation(z_m: float) -> float:
        nonlocal guess
        pose = pose_from_position(np.array([0.0, 0.0, z_m]))
        theta = grasp.q.copy()
        theta[PROXIMAL_IDX[0]] = guess = solve_proximal(model, theta, 1, shape, pose, guess)
        contact = contacts(model, theta, shape, pose, (1,))[1]
        return math.asin(np.clip((contact.point_G[2] - z_m) / radius_m, -1.0, 1.0))

    lo, hi = top - radius_m - 0.02, top  # elevation(lo) > wanted > elevation(hi)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if elevation(mid) > elevation_rad else (lo, mid)
    return np.array([xy_m[0], xy_m[1], 0.5 * (lo + hi)])
