"""Support slip: ``w_t‖(I − nnᵀ) v_rel‖² + w_spin (nᵀω_rel)²`` of each support contact.

A support keeps contact (its normal row is hard: :mod:`rollerctl.control.constraints.noslip`)
and rolls along; its tangential slip and spin are only penalised, so that, for example,
finger 3's proximal arc in VVV can lift its contact as the ball moves along Y.
"""

from __future__ import annotations

import numpy as np

from rollerctl.control.context import TickContext
from rollerctl.control.interface import Target
from rollerctl.control.limits.base import Box
from rollerctl.control.terms.base import Residual, Term

__all__ = ["SupportSlip"]


class SupportSlip(Term):
    """Tangential slip (three rows, projected on the tangent plane) and spin of supports."""

    name = "support_slip"

    def __init__(
        self, fingers: tuple[int, ...], slip_weight_s2_m2: float, spin_weight: float
    ) -> None:
        self.fingers = fingers
        self.weight = np.tile([slip_weight_s2_m2] * 3 + [spin_weight], len(fingers))

    def residual(self, ctx: TickContext, target: Target, box: Box) -> Residual:
        """Per support: the tangential part of its relative velocity, then its spin."""
        k = [ctx.index(i) for i in self.fingers]
        n = ctx.contacts.normal_G[k]
        tangent = np.eye(3) - n[:, :, None] * n[:, None, :]  # I − nnᵀ per contact
        slip = tangent @ ctx.rows.linear[k]  # (K, 3, 15)
        rows = np.concatenate((slip, ctx.rows.spin[k][:, None, :]), axis=1)
        return Residual(rows.reshape(-1, rows.shape[-1]), np.zeros(4 * len(k)), self.weight)
