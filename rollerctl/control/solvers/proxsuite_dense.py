"""proxsuite's dense ProxQP, one workspace per number of equality rows, warm-started."""

from __future__ import annotations

import numpy as np
from proxsuite import proxqp

from rollerctl.control.context import N_X
from rollerctl.control.problem import QPProblem
from rollerctl.control.solvers.base import QPSolver, Solution

__all__ = ["ProxsuiteDense"]


class ProxsuiteDense(QPSolver):
    """Dense ProxQP: each row count's workspace is allocated on first use and warm-started.

    A workspace sized to the layout's rows factorises a smaller KKT system than one padded
    with zero rows. A warm start that fails is retried once from a cold start.
    """

    name = "proxsuite"

    def __init__(self, eps_abs: float, max_iter: int) -> None:
        self._proxqp = proxqp
        self.eps_abs, self.max_iter = eps_abs, max_iter
        self._workspaces: dict[int, tuple[object, list[bool]]] = {}  # rows -> (QP, [warm])
        self._no_inequalities = (np.zeros((0, N_X)), np.zeros(0))

    def _workspace(self, rows: int) -> tuple[object, list[bool]]:
        ws = self._workspaces.get(rows)
        if ws is None:
            qp = self._proxqp.dense.QP(N_X, rows, 0, True)
            qp.settings.eps_abs = self.eps_abs
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = self.max_iter
            qp.settings.verbose = False
            qp.settings.compute_timings = True
            ws = self._workspaces[rows] = (qp, [False])
        return ws

    def solve(self, problem: QPProblem) -> Solution:
        """Warm-started update + solve; a cold init + solve on first use or failure."""
        qp, warm = self._workspace(problem.A.shape[0])
        p = problem
        solved = self._proxqp.QPSolverOutput.PROXQP_SOLVED
        if warm[0]:
            qp.update(
                H=p.H, g=p.g, A=p.A, b=p.b, l_box=p.lb, u_box=p.ub, update_preconditioner=False
            )
            qp.solve()
            info = qp.results.info
            if info.status == solved:
                return Solution(np.array(qp.results.x), "solved", info.iter, info.solve_time)
        guess = self._proxqp.InitialGuess
        qp.settings.initial_guess = guess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        c, lu = self._no_inequalities
        qp.init(H=p.H, g=p.g, A=p.A, b=p.b, C=c, l=lu, u=lu, l_box=p.lb, u_box=p.ub)
        qp.solve()
        # Only after a solve: warm-starting before any result segfaults (proxsuite 0.8).
        qp.settings.initial_guess = guess.WARM_START_WITH_PREVIOUS_RESULT
        warm[0] = True
        info = qp.results.info
        if info.status != solved:
            return Solution(None, str(info.status).rsplit(".", 1)[-1].lower(), int(info.iter))
        return Solution(np.array(qp.results.x), "solved", int(info.iter), float(info.solve_time))
