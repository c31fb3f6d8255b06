"""DAQP, a dual active-set solver for small dense QPs; one workspace per row count.

The box goes in as DAQP's simple bounds, the equality rows as constraints of sense
"equality". Each workspace keeps its working set from the last solve (a warm start); a
solve that fails is retried once on a freshly set-up workspace.
"""

from __future__ import annotations

import daqp
import numpy as np

from rollerctl.control.context import N_X
from rollerctl.control.problem import QPProblem
from rollerctl.control.solvers.base import QPSolver, Solution

__all__ = ["DaqpActiveSet"]

_EQUALITY = 5  # DAQP's sense flag of an equality constraint
_EXIT = {
    1: "solved",
    2: "solved",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iter_limit",
}


class DaqpActiveSet(QPSolver):
    """DAQP workspaces (``daqp.Model``), allocated per number of equality rows."""

    name = "daqp"

    def __init__(self, primal_tol: float, max_iter: int) -> None:
        self._daqp = daqp
        self.primal_tol, self.max_iter = primal_tol, max_iter
        self._models: dict[int, object] = {}

    def _setup(self, problem: QPProblem) -> object:
        m = problem.A.shape[0]
        model = self._daqp.Model()
        sense = np.zeros(N_X + m, dtype=np.intc)
        sense[N_X:] = _EQUALITY
        bu = np.concatenate((problem.ub, problem.b))
        bl = np.concatenate((problem.lb, problem.b))
        model.setup(problem.H, problem.g, problem.A, bu, bl, sense)
        model.settings = {"primal_tol": self.primal_tol, "iter_limit": 100 * self.max_iter}
        self._models[m] = model
        return model

    def solve(self, problem: QPProblem) -> Solution:
        """Update the row count's workspace with this problem and solve it."""
        m = problem.A.shape[0]
        model = self._models.get(m)
        if model is not None:
            model.update(
                H=problem.H,
                f=problem.g,
                A=problem.A,
                bupper=np.concatenate((problem.ub, problem.b)),
                blower=np.concatenate((problem.lb, problem.b)),
            )
            x, _, flag, info = model.solve()
            if flag in (1, 2):
                return Solution(
                    np.array(x), "solved", int(info["iterations"]), 1e6 * info["solve_time"]
                )
        model = self._setup(problem)
        x, _, flag, info = model.solve()
        status = _EXIT.get(int(flag), f"daqp_exit_{int(flag)}")
        if status != "solved":
            return Solution(None, status, int(info["iterations"]))
        return Solution(np.array(x), status, int(info["iterations"]), 1e6 * info["solve_time"])
