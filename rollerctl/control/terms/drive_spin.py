"""Drive spin: ``Σ w_k (n_kᵀ(ω_roller,k − ω))²`` over the driving contacts that resist spin.

A soft finger (PPx, a pivot turning in a transition) transmits spin: its weight is high,
``drive_spin_weight``. Where the rollers move the object, a spin about the normal is slip
that torsional friction resists but cannot forbid (off the nominal size the rollers tilt
and R_Z or T_Z need some): ``torsion_weight``, low. Never hard: a hard spin row makes VVV
R_Z infeasible as soon as a roller tilts by a fraction of a degree.
"""

from __future__ import annotations

import numpy as np

from rollerctl.control.context import TickContext
from rollerctl.control.interface import Target
from rollerctl.control.limits.base import Box
from rollerctl.control.roles import Role
from rollerctl.control.terms.base import Residual, Term

__all__ = ["DriveSpin"]


class DriveSpin(Term):
    """The relative spin about the normal of ``fingers``' contacts, weighted [cost]/[rad/s]²."""

    name = "drive_spin"

    def __init__(
        self, fingers: tuple[int, ...], weights: dict[Role, float], roles: dict[int, Role]
    ) -> None:
        self.fingers = fingers
        self.weight = np.array([weights[roles[i]] for i in fingers])

    def residual(self, ctx: TickContext, target: Target, box: Box) -> Residual:
        """The spin rows of the driving contacts, toward 0."""
        k = [ctx.index(i) for i in self.fingers]
        return Residual(ctx.rows.spin[k], np.zeros(len(k)), self.weight)
