"""Grasp matrix and hand Jacobian (Prattichizzo & Trinkle, Springer Handbook ch. 28).

For contact k at point p_k with unit normal n_k (roller → object) and object centre o, all
in G, the *full* contact twists are

- of the roller's material point at p_k: ``J_full,k θ̇ = [J_v − [p_k − C_k]× J_ω; J_ω] θ̇``
  (the roller frame's LOCAL_WORLD_ALIGNED Jacobian shifted to the contact point);
- of the object's material point at p_k: ``G_full,kᵀ ν = [v_o + ω × (p_k − o); ω]`` for the
  object twist ν = (v_o, ω) of its centre, in G.

A contact type selects which relative components must vanish (rows of ``H_k``, in the
contact frame [t1, t2, n]):

- ``POINT`` (point contact with friction): the three linear components — no slip, Eq. 3;
- ``SOFT``  (soft finger): also the spin about the normal, n·ω — it is what transmits the
  pivot-driven R_X of PPx;
- ``SUPPORT``: only the normal linear component — contact is kept, tangential slip allowed
  (finger 3's stabilising role in Fig. 5).

No slip over the contacts is ``J_h θ̇ = Gᵀ ν`` with ``J_h = H J_full`` and ``Gᵀ = H G_fullᵀ``.
The grasp matrix ``G`` maps the transmitted contact force components to the object wrench.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from rollerctl.contact import Contact
from rollerctl.linalg import skew
from rollerctl.model import HandModel

__all__ = [
    "ContactType",
    "GraspModel",
    "build_grasp",
    "contact_frame",
    "object_point_map",
    "object_point_maps",
    "roller_point_jacobian",
    "roller_point_jacobians",
    "selection",
]


class ContactType(Enum):
    """Which relative velocity components a contact constrains to zero."""

    POINT = "point"
    SOFT = "soft"
    SUPPORT = "support"

    @property
    def rows(self) -> int:
        """Number of constrained components."""
        return {ContactType.POINT: 3, ContactType.SOFT: 4, ContactType.SUPPORT: 1}[self]


def contact_frame(normal_G: np.ndarray) -> np.ndarray:
    """Rotation [t1 t2 n] (columns, in G) of a contact frame whose Z axis is the normal."""
    n = normal_G / np.linalg.norm(normal_G)
    helper = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    t1 = np.cross(helper, n)
    t1 /= np.linalg.norm(t1)
    return np.column_stack((t1, np.cross(n, t1), n))


def selection(kind: ContactType, frame: np.ndarray) -> np.ndarray:
    """Rows (k×6, in G) that pick a contact type's components of a 6-D contact twist."""
    rt = frame.T
    zero = np.zeros(3)
    if kind is ContactType.POINT:
        return np.hstack((rt, np.zeros((3, 3))))
    if kind is ContactType.SOFT:
        return np.vstack((np.hstack((rt, np.zeros((3, 3)))), np.hstack((zero, frame[:, 2]))))
    return np.hstack((frame[:, 2], zero))[None, :]


def roller_point_jacobians(
    roller_jacobians: np.ndarray, roller_centres_G: np.ndarray, points_G: np.ndarray
) -> np.ndarray:
    """``J_full`` (K, 6, 9) of the rollers' material points at ``points_G`` (K, 3): [v_p; ω].

    ``roller_jacobians`` (K, 6, 9) are the roller frames' LOCAL_WORLD_ALIGNED Jacobians at
    their centres ``roller_centres_G`` (K, 3); the linear part shifts by −[p − C]× J_ω.
    """
    out = roller_jacobians.copy()
    out[:, :3] -= skew(points_G - roller_centres_G) @ roller_jacobians[:, 3:]
    return out


def object_point_maps(points_G: np.ndarray, centre_G: np.ndarray) -> np.ndarray:
    """``G_fullᵀ`` (K, 6, 6): the object's twist at ``points_G`` (K, 3) from its centre twist."""
    out = np.zeros((len(points_G), 6, 6))
    out[:, range(6), range(6)] = 1.0
    out[:, :3, 3:] = -skew(points_G - centre_G)
    return out


def roller_point_jacobian(model: HandModel, finger: int, point_G: np.ndarray) -> np.ndarray:
    """Full 6×9 Jacobian of the roller's material point at ``point_G``: [v_p; ω] in G."""
    c = model.roller_placement(finger).translation
    return roller_point_jacobians(model.roller_jacobian(finger)[None], c[None], point_G[None])[0]


def object_point_map(point_G: np.ndarray, centre_G: np.ndarray) -> np.ndarray:
    """Full 6×6 ``G_fullᵀ``: the object's twist at ``point_G`` from its centre twist."""
    return object_point_maps(np.asarray(point_G)[None], centre_G)[0]


@dataclass
class GraspModel:
    """Stacked no-slip model of a set of contacts: ``J_h θ̇ = Gᵀ ν`` (rows per contact)."""

    J_h: np.ndarray  # (m×9)
    G_T: np.ndarray  # (m×6): Gᵀ
    rows: dict[int, slice]  # finger -> its rows
    types: dict[int, ContactType]

    @property
    def G(self) -> np.ndarray:
        """Grasp matrix (6×m): contact force components → object wrench at the centre."""
        return self.G_T.T


def build_grasp(
    model: HandModel,
    contacts: dict[int, Contact],
    types: dict[int, ContactType],
    centre_G: np.ndarray,
) -> GraspModel:
    """Grasp matrix and hand Jacobian of the contacts (the model must be updated at θ)."""
    blocks_j, blocks_g, rows = [], [], {}
    start = 0
    for finger, kind in types.items():
        c = contacts[finger]
        h = selection(kind, contact_frame(c.normal_G))
        blocks_j.append(h @ roller_point_jacobian(model, finger, c.point_G))
        blocks_g.append(h @ object_point_map(c.object_point_G, centre_G))
        rows[finger] = slice(start, start + kind.rows)
        start += kind.rows
    if not blocks_j:
        return GraspModel(np.zeros((0, 9)), np.zeros((0, 6)), {}, {})
    return GraspModel(np.vstack(blocks_j), np.vstack(blocks_g), rows, dict(types))
