"""A term of the objective: weighted least-squares rows over x = (θ̇, ν).

Each term returns a :class:`Residual`, the rows J (k × 15), their targets e (k) and weights
w (k) of ``½ Σ_k w_k (J_k x − e_k)²``; the builder stacks them into ``½xᵀHx + gᵀx`` with
``H = Jᵀ diag(w) J`` and ``g = −Jᵀ diag(w) e`` (:func:`rollerctl.control.problem.build_problem`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from rollerctl.control.context import N_X, TickContext
from rollerctl.control.interface import Target
from rollerctl.control.limits.base import Box

__all__ = ["Residual", "Term", "unit_rows"]


@dataclass(frozen=True)
class Residual:
    """Rows of a least-squares term: ``½ Σ_k weight_k (jacobian_k · x − target_k)²``."""

    jacobian: np.ndarray  # (k, 15)
    target: np.ndarray  # (k,)
    weight: np.ndarray  # (k,)


class Term(ABC):
    """One term of the objective (a subclass per file of :mod:`rollerctl.control.terms`)."""

    #: Name in docs/controller.md's objective and in the problem's term list.
    name: str

    @abstractmethod
    def residual(self, ctx: TickContext, target: Target, box: Box) -> Residual:
        """The term's rows this tick (``box``: the rate limits of x)."""


def unit_rows(indices: np.ndarray) -> np.ndarray:
    """Rows (len(indices) × 15) picking the entries ``indices`` of x."""
    rows = np.zeros((len(indices), N_X))
    rows[np.arange(len(indices)), indices] = 1.0
    return rows
