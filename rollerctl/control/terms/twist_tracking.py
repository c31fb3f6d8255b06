"""Twist tracking: ``‖W(ν − ν_d)‖²``, W = diag(1/L, 1/L, 1/L, 1, 1, 1) × per-axis user weights."""

from __future__ import annotations

import numpy as np

from rollerctl.control.context import N_NU, N_Q, TickContext
from rollerctl.control.interface import Target
from rollerctl.control.limits.base import Box
from rollerctl.control.terms.base import Residual, Term, unit_rows

__all__ = ["TwistTracking"]


class TwistTracking(Term):
    """The object twist ν follows the desired ν_d; linear errors weighted by 1/L (L [m])."""

    name = "twist_tracking"

    def __init__(self, length_scale_m: float) -> None:
        self.weight = np.array([1.0 / length_scale_m**2] * 3 + [1.0] * 3)
        self.rows = unit_rows(np.arange(N_Q, N_Q + N_NU))

    def residual(self, ctx: TickContext, target: Target, box: Box) -> Residual:
        """ν − ν_d, weighted (``target.weights`` scales each axis; 0: don't care)."""
        weight = self.weight if target.weights is None else self.weight * target.weights
        return Residual(self.rows, np.asarray(target.twist, dtype=float), weight)
