"""Regularisation: ``ε‖θ̇‖²`` (makes H positive definite; picks the smallest joint rates)."""

from __future__ import annotations

import numpy as np

from rollerctl.control.context import N_Q, TickContext
from rollerctl.control.interface import Target
from rollerctl.control.limits.base import Box
from rollerctl.control.terms.base import Residual, Term, unit_rows

__all__ = ["Regularisation"]


class Regularisation(Term):
    """Every joint rate pulled toward 0 with the weight ε [cost] / [rad/s]²."""

    name = "regularisation"

    def __init__(self, epsilon: float) -> None:
        self._residual = Residual(unit_rows(np.arange(N_Q)), np.zeros(N_Q), np.full(N_Q, epsilon))

    def residual(self, ctx: TickContext, target: Target, box: Box) -> Residual:
        """θ̇ − 0."""
        return self._residual  # the same every tick
