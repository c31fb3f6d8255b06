"""Approach: a joining finger closes its gap, ``w_a (n_kᵀ v_rel − rate(gap))²``, softly.

The closing rate is ``k_a · gap`` bounded to ``±v_a``: fast from afar, slowing as the roller
meets the object. Soft, so that the transition never fights the grasp for it.
"""

from __future__ import annotations

import numpy as np

from rollerctl.control.context import TickContext
from rollerctl.control.interface import Target
from rollerctl.control.limits.base import Box
from rollerctl.control.terms.base import Residual, Term
from rollerctl.linalg import clamp

__all__ = ["Approach"]


class Approach(Term):
    """The normal velocity of ``fingers``' rollers toward the object tracks a closing rate."""

    name = "approach"

    def __init__(
        self,
        fingers: tuple[int, ...],
        weight_s2_m2: float,
        gain_1_s: float,
        rate_max_m_s: float,
    ) -> None:
        self.fingers = fingers
        self.weight = np.full(len(fingers), weight_s2_m2)
        self.gain_1_s = gain_1_s
        self.rate_max_m_s = rate_max_m_s

    def gaps_m(self, ctx: TickContext) -> np.ndarray:
        """The joining fingers' gaps [m] this tick."""
        return ctx.contacts.gap_m[[ctx.index(i) for i in self.fingers]]

    def residual(self, ctx: TickContext, target: Target, box: Box) -> Residual:
        """Normal rows toward the bounded closing rate [m/s]."""
        k = [ctx.index(i) for i in self.fingers]
        rate = clamp(self.gain_1_s * ctx.contacts.gap_m[k], -self.rate_max_m_s, self.rate_max_m_s)
        return Residual(ctx.rows.normal[k], rate, self.weight)
