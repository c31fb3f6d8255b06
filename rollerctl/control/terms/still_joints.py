"""Still joints: ``w_still Σ θ̇_j²`` over the joints of used fingers the configuration does not move.

A P finger's proximal and roller: penalised, not locked, so that they absorb the small
geometric mismatches of a real grasp (a hard lock makes PPx ill-posed off the exact pose).
"""

from __future__ import annotations

import numpy as np

from rollerctl.control.context import TickContext
from rollerctl.control.interface import Target
from rollerctl.control.limits.base import Box
from rollerctl.control.terms.base import Residual, Term, unit_rows

__all__ = ["StillJoints"]


class StillJoints(Term):
    """The rates of ``joints`` (indices in the 9-vector) toward 0, [cost] / [rad/s]²."""

    name = "still_joints"

    def __init__(self, joints: tuple[int, ...], weight: float) -> None:
        rows = unit_rows(np.array(joints, dtype=int))
        self._residual = Residual(rows, np.zeros(len(joints)), np.full(len(joints), weight))

    def residual(self, ctx: TickContext, target: Target, box: Box) -> Residual:
        """θ̇_j − 0."""
        return self._residual  # the same every tick
