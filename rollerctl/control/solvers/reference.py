"""The reference path: any solver qpsolvers has, a new problem every call (tests, benchmark)."""

from __future__ import annotations

import numpy as np
import qpsolvers

from rollerctl.control.problem import QPProblem
from rollerctl.control.solvers.base import QPSolver, Solution
from rollerctl.exceptions import SolverError

__all__ = ["QpsolversReference", "solve_reference"]


def solve_reference(
    problem: QPProblem, solver: str = "proxqp", eps_abs: float = 1e-9
) -> np.ndarray:
    """Solve a problem through ``qpsolvers.solve_qp``.

    Raises:
        SolverError: the solver found no solution.
    """
    has_rows = problem.A.size > 0
    x = qpsolvers.solve_qp(
        problem.H,
        problem.g,
        A=problem.A if has_rows else None,
        b=problem.b if has_rows else None,
        lb=problem.lb,
        ub=problem.ub,
        solver=solver,
        eps_abs=eps_abs,
        eps_rel=0.0,
    )
    if x is None or not np.all(np.isfinite(x)):
        raise SolverError(f"{solver}: no solution")
    return np.asarray(x)


class QpsolversReference(QPSolver):
    """``qpsolvers.solve_qp`` with a named solver, built from the dense matrices each call."""

    name = "qpsolvers"

    def __init__(self, solver: str = "proxqp", eps_abs: float = 1e-7) -> None:
        self.solver, self.eps_abs = solver, eps_abs

    def solve(self, problem: QPProblem) -> Solution:
        """The reference solve; no iterations or solver time reported."""
        try:
            return Solution(solve_reference(problem, self.solver, self.eps_abs), "solved")
        except SolverError as exc:
            return Solution(None, f"qpsolvers: {exc}")
