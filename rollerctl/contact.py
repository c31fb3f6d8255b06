"""Contact geometry between an object and a finite roller cylinder (the paper's Eq. 1 generalised).

A roller is a cylinder of radius r and length L about Z_C, centred on C_i. For an object
shape, :meth:`ObjectShape.contact_with_roller` returns the closest points, the contact
normal (from the roller into the object) and the signed distance (negative: penetration).
The paper's Eq. 1, ``‖Z_B × (C − D)‖ = r + R``, is the case of a sphere touching the side
of an infinite roller; :func:`infinite_roller_gap` is that equation as written.

Shapes implement one method; the sphere is exact and closed form. A box (the die: a cube
with rounded edges, i.e. a smaller cube swept by a sphere) and a cylinder plug in by the
same interface: their closest point to a segment (the roller axis) swept by r.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pinocchio as pin

from rollerctl.exceptions import ContactError, NoContactSolution
from rollerctl.linalg import clamp, row_dot
from rollerctl.model import HandModel, RollerKinematics
from rollerctl.params import FINGERS, HandParams

__all__ = [
    "Contact",
    "ObjectShape",
    "RollerContacts",
    "Sphere",
    "contacts",
    "infinite_roller_gap",
    "pose_from_position",
    "roller_contacts",
    "solve_proximal",
]


@dataclass(frozen=True)
class Contact:
    """One roller-object contact, every vector in G.

    Attributes:
        finger: finger index i (1..3).
        point_G: contact point on the roller surface [m].
        object_point_G: closest point on the object surface [m].
        normal_G: unit normal from the roller into the object.
        gap_m: signed distance between the surfaces (0 in contact, < 0 penetration) [m].
        axial_m: coordinate of the contact along the roller axis Z_C from C_i [m].
        on_side: True when the contact lies on the cylindrical side (|axial| <= L/2); False
            when the closest point is on an end cap or its rim ("off the roller's end").
    """

    finger: int
    point_G: np.ndarray
    object_point_G: np.ndarray
    normal_G: np.ndarray
    gap_m: float
    axial_m: float
    on_side: bool


@dataclass(frozen=True)
class RollerContacts:
    """K roller-object contacts at once, one row per contact, every vector in G.

    The vectorised form of :class:`Contact` (same fields, stacked); ``contact(k)`` and
    ``as_dict()`` give the per-contact view.
    """

    fingers: tuple[int, ...]
    point_G: np.ndarray  # (K, 3)
    object_point_G: np.ndarray  # (K, 3)
    normal_G: np.ndarray  # (K, 3)
    gap_m: np.ndarray  # (K,)
    axial_m: np.ndarray  # (K,)
    on_side: np.ndarray  # (K,) bool

    def contact(self, k: int) -> Contact:
        """The k-th contact (row k) as a :class:`Contact`."""
        return Contact(
            finger=self.fingers[k],
            point_G=self.point_G[k].copy(),
            object_point_G=self.object_point_G[k].copy(),
            normal_G=self.normal_G[k].copy(),
            gap_m=float(self.gap_m[k]),
            axial_m=float(self.axial_m[k]),
            on_side=bool(self.on_side[k]),
        )

    def as_dict(self) -> dict[int, Contact]:
        """Every contact, by finger."""
        return {i: self.contact(k) for k, i in enumerate(self.fingers)}


class ObjectShape(Protocol):
    """An object the hand can hold: it computes its contacts with the rollers."""

    def contacts_with_rollers(
        self,
        object_pose_G: pin.SE3,
        roller_centres_G: np.ndarray,
        roller_axes_G: np.ndarray,
        radius_m: float,
        length_m: float,
        fingers: tuple[int, ...],
    ) -> RollerContacts:
        """Closest points, normals and signed distances to K rollers (finite cylinders).

        Args:
            object_pose_G: the object's pose in G.
            roller_centres_G: roller centres C_i (K, 3) [m].
            roller_axes_G: roller axes Z_C (K, 3), unit.
            radius_m: roller radius r.
            length_m: roller length L.
            fingers: the finger of each row.
        """
        ...

    def contact_with_roller(
        self,
        object_pose_G: pin.SE3,
        roller_pose_G: pin.SE3,
        radius_m: float,
        length_m: float,
        finger: int,
    ) -> Contact:
        """One contact: :meth:`contacts_with_rollers` for the roller at ``roller_pose_G``."""
        ...


@dataclass(frozen=True)
class Sphere:
    """A sphere of radius R [m]."""

    radius_m: float

    def contacts_with_rollers(
        self,
        object_pose_G: pin.SE3,
        roller_centres_G: np.ndarray,
        roller_axes_G: np.ndarray,
        radius_m: float,
        length_m: float,
        fingers: tuple[int, ...],
    ) -> RollerContacts:
        """Exact contacts of the sphere with K finite cylinders (side, rim or end cap).

        On the side (|axial| <= L/2) the normal is radial and the gap is Eq. 1's
        ``ρ − r − R``; beyond an end, the closest point of the solid cylinder is on the end
        cap disc or its rim.

        Raises:
            ContactError: the centre lies on a roller axis.
        """
        centre = object_pose_G.translation
        rel = centre - roller_centres_G
        axial = row_dot(rel, roller_axes_G)
        radial = rel - axial[:, None] * roller_axes_G
        rho = np.sqrt(row_dot(radial, radial))
        if rho.min() < 1e-12:
            finger = fingers[int(np.argmin(rho))]
            raise ContactError(f"finger {finger}: object centre on the roller axis")
        radial_dir = radial / rho[:, None]
        half = 0.5 * length_m
        on_side = np.abs(axial) <= half
        point = roller_centres_G + axial[:, None] * roller_axes_G + radius_m * radial_dir
        normal = radial_dir
        gap = rho - radius_m - self.radius_m
        off = ~on_side
        if off.any():
            # The closest point of the solid cylinder: on the end cap disc or its rim.
            foot = (
                roller_centres_G[off]
                + clamp(axial[off], -half, half)[:, None] * roller_axes_G[off]
                + np.minimum(rho[off], radius_m)[:, None] * radial_dir[off]
            )
            d = centre - foot
            dist = np.sqrt(row_dot(d, d))
            point, normal, gap = point.copy(), normal.copy(), gap.copy()
            point[off] = foot
            normal[off] = d / dist[:, None]
            gap[off] = dist - self.radius_m
        return RollerContacts(
            fingers=tuple(fingers),
            point_G=point,
            object_point_G=centre - self.radius_m * normal,
            normal_G=normal,
            gap_m=gap,
            axial_m=axial,
            on_side=on_side,
        )

    def contact_with_roller(
        self,
        object_pose_G: pin.SE3,
        roller_pose_G: pin.SE3,
        radius_m: float,
        length_m: float,
        finger: int = 0,
    ) -> Contact:
        """Exact contact of the sphere with one finite cylinder (side, rim or end cap)."""
        return self.contacts_with_rollers(
            object_pose_G,
            roller_pose_G.translation[None, :],
            roller_pose_G.rotation[:, 2][None, :],
            radius_m,
            length_m,
            (finger,),
        ).contact(0)


def infinite_roller_gap(
    roller_centre_G: np.ndarray,
    roller_axis_G: np.ndarray,
    sphere_centre_G: np.ndarray,
    r: float,
    sphere_radius: float,
) -> float:
    """Eq. 1 as printed: ``‖Z_B × (C − D)‖ − (r + R)``, zero when the sphere touches."""
    return float(
        np.linalg.norm(np.cross(roller_axis_G, roller_centre_G - sphere_centre_G))
        - (r + sphere_radius)
    )


def pose_from_position(position_G: np.ndarray, quat_xyzw: np.ndarray | None = None) -> pin.SE3:
    """SE3 of an object from its centre [m] and an optional x-y-z-w quaternion."""
    if quat_xyzw is None:
        return pin.SE3(np.eye(3), np.asarray(position_G, dtype=float))
    x, y, z, w = quat_xyzw
    return pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), np.asarray(position_G))


def roller_contacts(
    shape: ObjectShape,
    object_pose_G: pin.SE3,
    rollers: RollerKinematics,
    params: HandParams,
    fingers: tuple[int, ...],
) -> RollerContacts:
    """Contacts of the object with ``rollers`` (the kinematics of ``fingers``, rows in order)."""
    return shape.contacts_with_rollers(
        object_pose_G,
        rollers.centres_G,
        rollers.axes_G,
        params.roller_radius,
        params.roller_length,
        fingers,
    )


def contacts(
    model: HandModel,
    theta: np.ndarray,
    shape: ObjectShape,
    object_pose_G: pin.SE3,
    fingers: tuple[int, ...] = FINGERS,
    update: bool = True,
) -> dict[int, Contact]:
    """Contacts of the given fingers' rollers with the object at joint angles ``theta``."""
    if update:
        model.update(theta)
    if not fingers:
        return {}
    rollers = model.roller_kinematics().rows(fingers)
    return roller_contacts(shape, object_pose_G, rollers, model.params, fingers).as_dict()


def solve_proximal(
    model: HandModel,
    theta: np.ndarray,
    finger: int,
    shape: ObjectShape,
    object_pose_G: pin.SE3,
    guess_rad: float | None = None,
    tol_m: float = 1e-13,
    infinite: bool = False,
) -> float:
    """Proximal angle [rad] that puts finger ``finger``'s roller on the object, pivot fixed.

    Eq. 1 leaves a one-dimensional family of (proximal, pivot) angles per finger; holding
    the pivot at ``theta``'s value leaves one equation in the proximal angle. All roots
    within the joint limits are bracketed on a grid and refined by bisection; the root
    closest to ``guess_rad`` (default: the current angle) is returned.

    Args:
        model: the hand model (its data is overwritten).
        theta: joint angles [rad]; only the finger's pivot (and roller) entries are used.
        finger: finger index.
        shape: the object shape.
        object_pose_G: the object pose in G.
        guess_rad: which root to prefer.
        tol_m: bisection tolerance on the gap.
        infinite: use the infinite roller of Eq. 1 (the side formula beyond the ends).

    Raises:
        NoContactSolution: no angle within the proximal limits touches the object.
    """
    idx = model.fingers[finger].proximal
    work = np.array(theta, dtype=float)
    length = np.inf if infinite else model.params.roller_length

    def gap(angle: float) -> float:
        work[idx] = angle
        model.update(work)
        c = shape.contact_with_roller(
            object_pose_G,
            model.roller_placement(finger),
            model.params.roller_radius,
            length,
            finger,
        )
        return c.gap_m

    lo, hi = model.lower_rad[idx], model.upper_rad[idx]
    grid = np.linspace(lo, hi, 91)
    values = np.array([gap(a) for a in grid])
    roots: list[float] = []
    for k in range(len(grid) - 1):
        g0, g1 = values[k], values[k + 1]
        if g0 == 0.0:
            roots.append(float(grid[k]))
        elif g0 * g1 < 0.0:
            a, b = float(grid[k]), float(grid[k + 1])
            ga = g0
            for _ in range(200):
                m = 0.5 * (a + b)
                gm = gap(m)
                if abs(gm) < tol_m or b - a < 1e-15:
                    break
                if ga * gm < 0.0:
                    b = m
                else:
                    a, ga = m, gm
            roots.append(m)
    if not roots:
        raise NoContactSolution(finger, float(np.min(np.abs(values))), "object out of reach")
    target = theta[idx] if guess_rad is None else guess_rad
    return min(roots, key=lambda a: abs(a - target))
