"""A limit: bounds on the entries of x = (θ̇, ν), intersected by the builder into one box."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from rollerctl.control.context import N_X, TickContext
from rollerctl.linalg import clamp

__all__ = ["Box", "Limit"]

_NO_LOWER = np.full(N_X, -np.inf)
_NO_UPPER = np.full(N_X, np.inf)


@dataclass(frozen=True)
class Box:
    """``lower ≤ x ≤ upper`` (15 each; ±inf where a limit says nothing)."""

    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def unbounded(cls) -> Box:
        """No bound on any entry (arrays of the caller's to fill)."""
        return cls(_NO_LOWER.copy(), _NO_UPPER.copy())

    def intersect(self, other: Box) -> Box:
        """Both boxes at once."""
        return Box(np.maximum(self.lower, other.lower), np.minimum(self.upper, other.upper))

    def clip(self, index: int | np.ndarray, value: float | np.ndarray) -> float | np.ndarray:
        """``value`` of the entries ``index`` brought within the box."""
        return clamp(value, self.lower[index], self.upper[index])


class Limit(ABC):
    """One limit (a subclass per file of :mod:`rollerctl.control.limits`)."""

    name: str

    @abstractmethod
    def box(self, ctx: TickContext) -> Box:
        """The limit's bounds this tick."""
