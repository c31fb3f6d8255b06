"""What a tick reports besides its command."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rollerctl.control.context import N_Q
from rollerctl.control.grasp_health import GraspHealth
from rollerctl.control.problem import QPProblem
from rollerctl.params import JOINT_NAMES

__all__ = ["Diagnostics", "active_limits"]


def active_limits(x: np.ndarray, problem: QPProblem, tol: float = 1e-7) -> list[str]:
    """Names of the free joints whose rate sits on a bound of the box (position or velocity)."""
    q, lo, hi = x[:N_Q], problem.lb[:N_Q], problem.ub[:N_Q]
    on_bound = problem.free & (np.minimum(q - lo, hi - q) < tol)
    return [JOINT_NAMES[j] for j in np.flatnonzero(on_bound)]


@dataclass
class Diagnostics:
    """A tick's report: achieved twist, remainder, solver, transition, estimate.

    ``x`` and ``problem`` are the solution and its QP (``None`` for a safe command);
    ``active_limits`` and ``noslip_residual`` are derived from them when read.
    """

    twist: np.ndarray  # (6,) achieved ν
    remainder: np.ndarray  # (6,) ν_d − ν
    status: str  # "solved" or the reason of a safe command
    iterations: int
    solve_time_us: float
    configuration: str  # active configuration
    goal: str
    progress: float  # transition progress 0..1 (1 when settled)
    active: bool  # goal configuration reached
    object_pose_G: pin.SE3
    x: np.ndarray | None = None
    problem: QPProblem | None = None
    grasp: GraspHealth | None = None  # per-finger contact state (None before the first tick)
    warning: str = ""  # what did not go as planned in the last transition (empty: nothing)
    edge: tuple[str, ...] = ()  # commanded translations stopped at the workspace edge ("T_Y")

    @property
    def active_limits(self) -> list[str]:
        """Free joints whose rate sits on a bound of the box."""
        if self.x is None or self.problem is None:
            return []
        return active_limits(self.x, self.problem)

    @property
    def noslip_residual(self) -> float:
        """The largest |A x − b| over the hard rows."""
        if self.x is None or self.problem is None or not len(self.problem.b):
            return 0.0
        return float(np.abs(self.problem.A @ self.x - self.problem.b).max())
