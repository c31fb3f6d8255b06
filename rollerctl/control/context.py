"""What one tick knows, computed once and shared by every term, constraint and limit.

The decision vector is x = (θ̇ ∈ R⁹, ν ∈ R⁶): joint rates and the object twist of its centre
in G (:data:`N_Q`, :data:`N_NU`, :data:`N_X`). Per contact k (point p_k on the roller's
surface, point s_k on the object's, normal n_k from the roller into the object, roller centre
C_k, object centre o), the rows over x are

- ``linear`` (3 × 15): the relative velocity of the contact's two material points in G,
  ``J_full,k(p_k) θ̇ − G_full,kᵀ(s_k) ν`` (linear parts; :mod:`rollerctl.grasp`). Each body
  moves at its own surface: a squeezed contact is compressed (p_k lies inside the object by
  the compression), and the roller's surface point rolls on the object's, so the object's
  lever arm is its radius, not the radius less the compression (at 20 mm and 0.3 mm
  compression, taking p_k for both read VVV's R_Z 1.5 % high);
- ``spin`` (15): the relative spin about the normal, ``n_kᵀ(ω_roller − ω)``;
- ``normal`` (15): the normal component of ``linear`` (positive: the roller moves into the
  object).

They are built here, vectorised over the contacts, from one kinematics update.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rollerctl.contact import ObjectShape, RollerContacts, roller_contacts
from rollerctl.grasp import object_point_maps, roller_point_jacobians
from rollerctl.model import HandModel, RollerKinematics

__all__ = [
    "LINEAR",
    "NORMAL",
    "N_NU",
    "N_Q",
    "N_X",
    "ROWS_PER_CONTACT",
    "SPIN",
    "ContactRows",
    "TickContext",
]

N_Q = 9  # joint rates θ̇
N_NU = 6  # object twist ν = (v, ω) of the centre, in G
N_X = N_Q + N_NU


#: Row k of a contact's block in :attr:`ContactRows.block`: the three linear rows, the
#: spin, the normal row.
LINEAR, SPIN, NORMAL = (0, 1, 2), 3, 4
ROWS_PER_CONTACT = 5


@dataclass(frozen=True)
class ContactRows:
    """The velocity rows over x of K contacts: one (5 × 15) block per contact, in G.

    ``block[k]`` stacks contact k's relative linear velocity (3 rows), spin and normal
    velocity; :attr:`flat` is every row at once, for picking rows by index.
    """

    block: np.ndarray  # (K, 5, 15)

    @property
    def linear(self) -> np.ndarray:
        """(K, 3, 15) relative linear velocity of the contact points."""
        return self.block[:, :3]

    @property
    def spin(self) -> np.ndarray:
        """(K, 15) relative spin about the normal."""
        return self.block[:, SPIN]

    @property
    def normal(self) -> np.ndarray:
        """(K, 15) relative normal velocity (positive: the roller moves into the object)."""
        return self.block[:, NORMAL]

    @property
    def flat(self) -> np.ndarray:
        """(5K, 15): row ``5k + r`` is row r of contact k."""
        return self.block.reshape(-1, self.block.shape[-1])

    @classmethod
    def of(
        cls, contacts: RollerContacts, rollers: RollerKinematics, centre_G: np.ndarray
    ) -> ContactRows:
        """The rows of ``contacts`` on ``rollers`` (same rows) about the object centre."""
        j_full = roller_point_jacobians(rollers.jacobians, rollers.centres_G, contacts.point_G)
        g_full = object_point_maps(contacts.object_point_G, centre_G)
        n = contacts.normal_G[:, None, :]
        block = np.empty((len(n), ROWS_PER_CONTACT, N_X))
        block[:, :3, :N_Q] = j_full[:, :3]
        block[:, :3, N_Q:] = -g_full[:, :3]
        block[:, SPIN, :N_Q] = (n @ j_full[:, 3:])[:, 0]
        block[:, SPIN, N_Q:] = -(n @ g_full[:, 3:])[:, 0]
        block[:, NORMAL] = (n @ block[:, :3])[:, 0]
        return cls(block)


@dataclass(frozen=True)
class TickContext:
    """One tick's measured joints, object estimate, contacts and rows, and its horizon.

    Attributes:
        theta_rad: measured joint angles (9).
        object_pose_G: the object estimate.
        horizon_s: the time the next command covers: joint limits, gap corrections and
            rate references look this far ahead.
        fingers: the fingers whose contact is computed (every finger not opened).
        contacts: their contacts (rows in ``fingers`` order).
        rows: their velocity rows over x.
    """

    theta_rad: np.ndarray
    object_pose_G: pin.SE3
    horizon_s: float
    fingers: tuple[int, ...]
    contacts: RollerContacts
    rows: ContactRows

    @classmethod
    def build(
        cls,
        model: HandModel,
        rollers: RollerKinematics,
        theta_rad: np.ndarray,
        object_pose_G: pin.SE3,
        shape: ObjectShape,
        fingers: tuple[int, ...],
        horizon_s: float,
    ) -> TickContext:
        """Contacts and rows of ``fingers`` from this tick's roller kinematics.

        Raises:
            ContactError: a contact's geometry is degenerate.
        """
        used = rollers.rows(fingers)
        p = model.params
        if fingers:
            contacts = roller_contacts(shape, object_pose_G, used, p, fingers)
            rows = ContactRows.of(contacts, used, object_pose_G.translation)
        else:
            empty = np.zeros((0, 3))
            contacts = RollerContacts(
                (), empty, empty, empty, np.zeros(0), np.zeros(0), np.zeros(0, bool)
            )
            rows = ContactRows(np.zeros((0, ROWS_PER_CONTACT, N_X)))
        return cls(theta_rad, object_pose_G, horizon_s, fingers, contacts, rows)

    def pivot_error_rad(self, pivots: tuple[tuple[int, float], ...]) -> float:
        """Largest |target − θ| [rad] over ``pivots`` ((joint index, target) pairs; 0: none)."""
        theta = self.theta_rad
        return max((abs(t - float(theta[j])) for j, t in pivots), default=0.0)

    def index(self, finger: int) -> int:
        """Row of ``finger`` in :attr:`contacts` and :attr:`rows`."""
        return self.fingers.index(finger)
