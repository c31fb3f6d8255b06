"""The per-tick QP twist controller, as the math is written (pure, no I/O).

One QP per tick over x = (θ̇ ∈ R⁹, ν ∈ R⁶), joint rates and the object twist of its centre
in G; ``docs/controller.md`` writes its objective, constraints and limits out. Each term of
the objective is a file of :mod:`~rollerctl.control.terms`, each family of hard rows a file
of :mod:`~rollerctl.control.constraints`, each bound a file of :mod:`~rollerctl.control.limits`;
:mod:`~rollerctl.control.layout` says which of them a pair of configurations uses,
:mod:`~rollerctl.control.context` computes what a tick knows once,
:mod:`~rollerctl.control.problem` assembles the QP and :mod:`~rollerctl.control.solvers`
solves it. :class:`Controller` orchestrates a tick.
"""

from rollerctl.control.context import N_NU, N_Q, N_X, TickContext
from rollerctl.control.controller import Controller
from rollerctl.control.diagnostics import Diagnostics, active_limits
from rollerctl.control.interface import Command, ControllerState, JointState, Target
from rollerctl.control.layout import Layout, make_layout
from rollerctl.control.limits import NU_BOUND
from rollerctl.control.problem import QPProblem, assemble, build_problem
from rollerctl.control.roles import CONTROL_ROLES, Role, pivot_targets, transition_roles
from rollerctl.control.settings import DEFAULT_SETTINGS, ControllerSettings
from rollerctl.control.solvers import BACKENDS, QPSolver, Solution, make_solver, solve_reference

__all__ = [
    "BACKENDS",
    "CONTROL_ROLES",
    "DEFAULT_SETTINGS",
    "NU_BOUND",
    "N_NU",
    "N_Q",
    "N_X",
    "Command",
    "Controller",
    "ControllerSettings",
    "ControllerState",
    "Diagnostics",
    "JointState",
    "Layout",
    "QPProblem",
    "QPSolver",
    "Role",
    "Solution",
    "Target",
    "TickContext",
    "active_limits",
    "assemble",
    "build_problem",
    "make_layout",
    "make_solver",
    "pivot_targets",
    "solve_reference",
    "transition_roles",
]
