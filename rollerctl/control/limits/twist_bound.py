"""A box on the object twist ν: far beyond anything the hand can do, it keeps the QP bounded."""

from __future__ import annotations

from rollerctl.control.context import N_Q, TickContext
from rollerctl.control.limits.base import Box, Limit

__all__ = ["NU_BOUND", "TwistBound"]

NU_BOUND = 10.0  # [m/s], [rad/s]


class TwistBound(Limit):
    """``−NU_BOUND ≤ ν ≤ NU_BOUND``."""

    name = "twist_bound"

    def __init__(self) -> None:
        self._box = Box.unbounded()
        self._box.lower[N_Q:] = -NU_BOUND
        self._box.upper[N_Q:] = NU_BOUND

    def box(self, ctx: TickContext) -> Box:
        """The bound on ν's six entries (the same every tick)."""
        return self._box
