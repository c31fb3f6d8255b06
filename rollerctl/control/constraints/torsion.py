"""Torsional friction decides what the contacts leave free: the object turns with least spin slip.

The hard contact rows fix the object's twist only up to the directions their ν-part does not
see: two contacts, for example, leave the rotation about the line through them free (with
off-centre contacts, a rotation combined with a translation). Nothing actuated moves the
object along such a direction; what does is the contacts' torsional friction, which drags
the object with the least spin slip. For fixed joint rates, the twist with the least
weighted spin slip ``‖S_θ θ̇ + S_ν ν‖²_W`` among those the hard rows allow satisfies

    Nᵀ S_νᵀ W (S_θ θ̇ + S_ν ν) = 0,      N: a basis of the free directions of ν,

one row per free direction, labelled ``torsion/k``. Without these rows a penalised spin lets
the QP claim a twist along a free direction that no joint produces (HHx T_Y with a rotation
about X, at zero joint rates); with them, the spin weight only prices the spin that the
actuated motion forces (VVV R_Z with tilted rollers). PPx's R_X, a pivot-driven spin, is
the case where the free direction is the motion.
"""

from __future__ import annotations

import numpy as np

from rollerctl.control.constraints.base import Constraint, Equality
from rollerctl.control.context import N_Q, ROWS_PER_CONTACT, SPIN, TickContext
from rollerctl.control.limits.base import Box
from rollerctl.linalg import symmetric_eigen

__all__ = ["SpinFollows"]

#: Singular values of the hard rows' ν-part below this fraction of the largest are free
#: (compared as eigenvalues of its Gram matrix, squared).
RANK_TOL = 1e-6


class SpinFollows(Constraint):
    """Rows that put the object's free directions where the contacts' spin slip is least."""

    name = "torsion"

    def __init__(
        self, hard_rows: np.ndarray, spin_contacts: tuple[int, ...], weights: np.ndarray
    ) -> None:
        """The rows for one layout.

        Args:
            hard_rows: the hard contact rows (indices into ``ContactRows.flat``).
            spin_contacts: positions, among the tick's contacts, of those whose spin resists.
            weights: their spin weights.
        """
        self.hard_rows = hard_rows
        self.spin_rows = np.array([ROWS_PER_CONTACT * k + SPIN for k in spin_contacts], dtype=int)
        self.weights = np.asarray(weights, dtype=float)

    def equality(self, ctx: TickContext, box: Box) -> Equality:
        """One unit row per free direction of ν (none when the hard rows fix ν)."""
        flat = ctx.rows.flat
        g_nu = flat[self.hard_rows][:, N_Q:]
        eigval, eigvec = symmetric_eigen(g_nu.T @ g_nu)  # ascending
        free = eigvec[:, eigval <= RANK_TOL**2 * eigval[-1]].T  # (f, 6): Nᵀ
        spin = flat[self.spin_rows]  # (K, 15): S = [S_θ, S_ν]
        rows = free @ (spin[:, N_Q:].T @ (self.weights[:, None] * spin))
        norms = np.sqrt((rows**2).sum(axis=1))
        rows = rows[norms > 1e-12] / norms[norms > 1e-12, None]
        labels = tuple(f"torsion/{k}" for k in range(len(rows)))
        return Equality(rows, np.zeros(len(rows)), labels)
