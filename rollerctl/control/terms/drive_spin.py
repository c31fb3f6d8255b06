"""Drive spin: ``w_spin Σ (n_kᵀ(ω_roller,k − ω))²`` over the soft-finger driving contacts.

Penalised rather than hard: a hard spin row makes R_Z in VVV infeasible as soon as a roller
tilts by a fraction of a degree (its normal gains a vertical component), and torsional
friction is finite anyway.
"""

from __future__ import annotations

import numpy as np

from rollerctl.control.context import TickContext
from rollerctl.control.interface import Target
from rollerctl.control.limits.base import Box
from rollerctl.control.terms.base import Residual, Term

__all__ = ["DriveSpin"]


class DriveSpin(Term):
    """The relative spin about the normal of ``fingers``' contacts, weighted [cost]/[rad/s]²."""

    name = "drive_spin"

    def __init__(self, fingers: tuple[int, ...], weight: float) -> None:
        self.fingers = fingers
        self.weight = np.full(len(fingers), weight)

    def residual(self, ctx: TickContext, target: Target, box: Box) -> Residual:
        """The spin rows of the driving contacts, toward 0."""
        k = [ctx.index(i) for i in self.fingers]
        return Residual(ctx.rows.spin[k], np.zeros(len(k)), self.weight)
