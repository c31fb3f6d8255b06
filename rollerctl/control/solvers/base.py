"""One interface for the QP solvers of the controller: ``solve(problem) -> Solution``."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from rollerctl.control.problem import QPProblem

__all__ = ["QPSolver", "Solution"]


@dataclass(frozen=True)
class Solution:
    """A solver's answer: x (None unless solved), status ("solved" or why not), effort."""

    x: np.ndarray | None
    status: str
    iterations: int = 0
    solve_time_us: float = 0.0  # the solver's own figure (0 where it reports none)


class QPSolver(ABC):
    """A QP solver for the controller's problems (15 variables, m equality rows, a box)."""

    #: Name in ``ControllerSettings.solver_backend`` and in the benchmark.
    name: str

    @abstractmethod
    def solve(self, problem: QPProblem) -> Solution:
        """Solve ``problem``; never raises for a problem it cannot solve (status says why)."""
