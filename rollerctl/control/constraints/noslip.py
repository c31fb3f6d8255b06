"""No slip at the contacts (Eq. 3 per contact type), with a Baumgarte correction of the gap.

- a driving contact (soft finger or point contact with friction): the three linear rows,
  ``J_full θ̇ − G_fullᵀ ν = b·n``;
- a support contact: its normal row only, ``nᵀ(J_full θ̇ − G_fullᵀ ν) = b`` (contact kept,
  slip penalised by :mod:`rollerctl.control.terms.support_slip`).

``b = clamp(k · gap_eff / h, ±b_max)``: a fraction k of the gap closed over the horizon h, so
that integration drift cannot accumulate; a squeezed contact's compression down to
``compression_m`` is the grasp, not an error (``gap_eff = max(gap, 0) + min(gap + c, 0)``).
"""

from __future__ import annotations

import numpy as np

from rollerctl.control.constraints.base import Constraint, Equality
from rollerctl.control.context import LINEAR, NORMAL, ROWS_PER_CONTACT, TickContext
from rollerctl.control.limits.base import Box
from rollerctl.control.roles import DRIVING, Role
from rollerctl.linalg import clamp

__all__ = ["NoSlip", "gap_rate_m_s"]

_AXES = ("x", "y", "z")


def gap_rate_m_s(
    gap_m: np.ndarray, horizon_s: float, gain: float, rate_max_m_s: float, compression_m: float
) -> np.ndarray:
    """The normal velocity [m/s] that corrects each contact's gap over the horizon."""
    gap_eff = np.maximum(gap_m, 0.0) + np.minimum(gap_m + compression_m, 0.0)
    return clamp(gain * gap_eff / horizon_s, -rate_max_m_s, rate_max_m_s)


class NoSlip(Constraint):
    """The hard contact rows of every driving and support finger, in finger order."""

    name = "noslip"

    def __init__(
        self,
        fingers: tuple[int, ...],
        roles: dict[int, Role],
        gain: float,
        rate_max_m_s: float,
        compression_m: float,
    ) -> None:
        """The rows of ``roles``' driving and support fingers among the tick's ``fingers``."""
        rows: list[int] = []
        labels: list[str] = []
        for k, i in enumerate(fingers):
            if roles[i] is Role.SUPPORT:
                rows.append(ROWS_PER_CONTACT * k + NORMAL)
                labels.append(f"noslip/{i}/n")
            elif roles[i] in DRIVING:
                rows += [ROWS_PER_CONTACT * k + r for r in LINEAR]
                labels += [f"noslip/{i}/{a}" for a in _AXES]
        self.rows = np.array(rows, dtype=int)  # into the tick's ContactRows.flat
        self.labels = tuple(labels)
        self.gain, self.rate_max_m_s, self.compression_m = gain, rate_max_m_s, compression_m

    def equality(self, ctx: TickContext, box: Box) -> Equality:
        """Linear rows of the driving contacts, normal rows of the supports."""
        rate = gap_rate_m_s(
            ctx.contacts.gap_m, ctx.horizon_s, self.gain, self.rate_max_m_s, self.compression_m
        )
        # Per contact, the right-hand side of its five rows: rate·n on the linear rows, 0 on
        # the spin, rate on the normal row.
        rhs = np.zeros((len(rate), ROWS_PER_CONTACT))
        rhs[:, :3] = rate[:, None] * ctx.contacts.normal_G
        rhs[:, NORMAL] = rate
        return Equality(ctx.rows.flat[self.rows], rhs.reshape(-1)[self.rows], self.labels)
