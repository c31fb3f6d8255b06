"""Approach: a joining finger closes its gap, ``w_a (n_kᵀ v_rel − rate(gap))²``, softly.

The closing rate is ``k_a · (gap − c)`` bounded to ``±v_a``: fast from afar, slowing as the
roller meets the object. Soft, so that the transition never fights the grasp for it. While
the turning pivots are more than ``near_rad`` from their targets, the finger stops ``c``
short of the object (``clearance_m``; 0 after): a joining roller that touches the object
before the turn ends holds it, and the pivots turn on against it (VV× → HHH: finger 3 met
the ball 10° early, which stopped turning while the estimate read it turning on).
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
        pivots: tuple[tuple[int, float], ...] = (),
        clearance_m: float = 0.0,
        near_rad: float = 0.0,
    ) -> None:
        self.fingers = fingers
        self.weight = np.full(len(fingers), weight_s2_m2)
        self.gain_1_s = gain_1_s
        self.rate_max_m_s = rate_max_m_s
        self.pivots = pivots  # (joint index, target [rad]) of the pivots the turn drives
        self.clearance_m = clearance_m
        self.near_rad = near_rad

    def clearance(self, ctx: TickContext) -> float:
        """How far short of the object [m] the joining fingers stop this tick."""
        return self.clearance_m if ctx.pivot_error_rad(self.pivots) > self.near_rad else 0.0

    def gaps_m(self, ctx: TickContext) -> np.ndarray:
        """The joining fingers' gaps [m] this tick."""
        return ctx.contacts.gap_m[[ctx.index(i) for i in self.fingers]]

    def residual(self, ctx: TickContext, target: Target, box: Box) -> Residual:
        """Normal rows toward the bounded closing rate [m/s]."""
        k = [ctx.index(i) for i in self.fingers]
        gap = ctx.contacts.gap_m[k] - self.clearance(ctx)
        rate = clamp(self.gain_1_s * gap, -self.rate_max_m_s, self.rate_max_m_s)
        return Residual(ctx.rows.normal[k], rate, self.weight)
