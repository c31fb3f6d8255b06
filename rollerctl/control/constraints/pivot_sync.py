"""PPx: the P fingers' pivots move in sync, ``sign_1 θ̇_pivot_1 = sign_i θ̇_pivot_i``.

The sign is that of each finger's H angle (finger 2's range is mirrored), so that the
rollers turn together from V toward H and back.
"""

from __future__ import annotations

import math

import numpy as np

from rollerctl.configurations import H_PIVOT_RAD
from rollerctl.control.constraints.base import Constraint, Equality
from rollerctl.control.context import N_X, TickContext
from rollerctl.control.limits.base import Box
from rollerctl.model import PIVOT_IDX

__all__ = ["PivotSync"]


class PivotSync(Constraint):
    """One row per P finger after the first, tying its pivot rate to the first's."""

    name = "pivot_sync"

    def __init__(self, fingers: tuple[int, ...]) -> None:
        ref, others = fingers[0], fingers[1:]
        a = np.zeros((len(others), N_X))
        for row, i in enumerate(others):
            a[row, PIVOT_IDX[ref - 1]] = math.copysign(1.0, H_PIVOT_RAD[ref])
            a[row, PIVOT_IDX[i - 1]] = -math.copysign(1.0, H_PIVOT_RAD[i])
        self._rows = Equality(a, np.zeros(len(others)), ("sync/pivots",) * len(others))

    def equality(self, ctx: TickContext, box: Box) -> Equality:
        """The constant sync rows."""
        return self._rows
