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
from rollerctl.model import HandModel
from rollerctl.params import FINGERS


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


class ObjectShape(Protocol):
    """An object the hand can hold: it computes its contact with a roller."""

    def contact_with_roller(
        self,
        object_pose_G: pin.SE3,
        roller_pose_G: pin.SE3,
        radius_m: float,
        length_m: float,
        finger: int,
    ) -> Contact:
        """Closest points, normal and signed distance to the roller (a finite cylinder)."""
        ...


@dataclass(frozen=True)
class Sphere:
    """A sphere of radius R [m]."""

    radius_m: float

    def contact_with_roller(
        self,
        object_pose_G: pin.SE3,
        roller_pose_G: pin.SE3,
        radius_m: float,
        length_m: float,
        finger: int = 0,
    ) -> Contact:
        """Exact contact of the sphere with a finite cylinder (side, rim or end cap)."""
        centre = object_pose_G.translation
        c = roller_pose_G.translation
        axis = roller_pose_G.rotation[:, 2]
        rel = centre - c
        axial = float(axis @ rel)
        radial = rel - axial * axis
        rho = float(np.linalg.norm(radial))
        half = 0.5 * length_m
        on_side = abs(axial) <= half
        if rho < 1e-12:
            raise ContactError(f"finger {finger}: object centre on the roller axis")
        radial_dir = radial / rho
        if on_side:
            normal = radial_dir
            point = c + axial * axis + radius_m * radial_dir
            gap = rho - radius_m - self.radius_m
        else:
            # Closest point of the solid cylinder: on the end cap disc or its rim.
            foot = c + np.clip(axial, -half, half) * axis + min(rho, radius_m) * radial_dir
            d = centre - foot
            dist = float(np.linalg.norm(d))
            normal = d / dist
            point = foot
            gap = dist - self.radius_m
        return Contact(
            finger=finger,
            point_G=point,
            object_point_G=centre - self.radius_m * normal,
            normal_G=normal,
            gap_m=float(gap),
            axial_m=axial,
            on_side=on_side,
        )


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
    p = model.params
    return {
        i: shape.contact_with_roller(
            object_pose_G, model.roller_placement(i), p.roller_radius, p.roller_length, i
        )
        for i in fingers
    }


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
