"""A hard constraint: labelled equality rows ``A x = b`` over x = (θ̇, ν)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from rollerctl.control.context import TickContext
from rollerctl.control.limits.base import Box

__all__ = ["Constraint", "Equality"]


@dataclass(frozen=True)
class Equality:
    """Rows ``A x = b``, one label per row (``noslip/1/x``, ``fix/pivot_2``, ``sync/pivots``)."""

    A: np.ndarray  # (m, 15)
    b: np.ndarray  # (m,)
    labels: tuple[str, ...]


class Constraint(ABC):
    """One family of equality rows (a subclass per file of :mod:`rollerctl.control.constraints`)."""

    name: str

    @abstractmethod
    def equality(self, ctx: TickContext, box: Box) -> Equality:
        """The rows this tick (``box``: the rate limits; fixed rates stay within them)."""
