"""QP solver backends behind one interface (:class:`QPSolver`), chosen by name."""

from __future__ import annotations

from rollerctl.control.settings import ControllerSettings
from rollerctl.control.solvers.base import QPSolver, Solution
from rollerctl.control.solvers.daqp_active_set import DaqpActiveSet
from rollerctl.control.solvers.proxsuite_dense import ProxsuiteDense
from rollerctl.control.solvers.reference import QpsolversReference, solve_reference

__all__ = [
    "BACKENDS",
    "DaqpActiveSet",
    "ProxsuiteDense",
    "QPSolver",
    "QpsolversReference",
    "Solution",
    "make_solver",
    "solve_reference",
]

BACKENDS = ("daqp", "proxsuite", "qpsolvers")


def make_solver(settings: ControllerSettings) -> QPSolver:
    """The backend ``settings.solver_backend`` names, at the settings' tolerances.

    Raises:
        ValueError: an unknown backend name.
    """
    name = settings.solver_backend
    if name == "daqp":
        return DaqpActiveSet(settings.eps_abs, settings.max_iter)
    if name == "proxsuite":
        return ProxsuiteDense(settings.eps_abs, settings.max_iter)
    if name == "qpsolvers":
        return QpsolversReference("proxqp", settings.eps_abs)
    raise ValueError(f"unknown solver backend {name!r} (one of {', '.join(BACKENDS)})")
