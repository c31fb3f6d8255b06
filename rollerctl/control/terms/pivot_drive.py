"""Pivot drive: during a transition, ``w_p Σ (θ̇_p − r_p)²`` toward the goal's pivot angles.

The rate reference ``r_p = (target − θ_p)/h`` is bounded to the transition rate and to the
box: the pivots turn under no slip while the object follows (soft, so the no-slip rows win).
"""

from __future__ import annotations

import numpy as np

from rollerctl.control.context import TickContext
from rollerctl.control.interface import Target
from rollerctl.control.limits.base import Box
from rollerctl.control.terms.base import Residual, Term, unit_rows
from rollerctl.linalg import clamp

__all__ = ["PivotDrive"]


class PivotDrive(Term):
    """Pivots ``joints`` driven toward ``targets_rad`` at up to ``rate_max_rad_s``."""

    name = "pivot_drive"

    def __init__(
        self,
        joints: tuple[int, ...],
        targets_rad: tuple[float, ...],
        weight: float,
        rate_max_rad_s: float,
    ) -> None:
        self.joints = np.array(joints, dtype=int)
        self.targets_rad = np.array(targets_rad)
        self.rows = unit_rows(self.joints)
        self.weight = np.full(len(joints), weight)
        self.rate_max_rad_s = rate_max_rad_s

    def residual(self, ctx: TickContext, target: Target, box: Box) -> Residual:
        """θ̇_p toward the bounded rate that reaches the target over the horizon."""
        error = self.targets_rad - ctx.theta_rad[self.joints]
        rate = clamp(error / ctx.horizon_s, -self.rate_max_rad_s, self.rate_max_rad_s)
        return Residual(self.rows, box.clip(self.joints, rate), self.weight)
