"""One tick's QP, assembled from the layout's terms, constraints and limits.

    min ½xᵀHx + gᵀx   s.t.   A x = b,   lb ≤ x ≤ ub,      x = (θ̇, ν)

:func:`assemble` is the only assembly: H and g stack every term's least-squares rows, A and
b every constraint's rows (labelled), the box intersects every limit. :func:`build_problem`
is the same from a plain state (for tests and tools that have no tick context at hand).
Solving is elsewhere (:mod:`rollerctl.control.solvers`): tests inspect the matrices.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from rollerctl.contact import Contact
from rollerctl.control.context import N_Q, N_X, TickContext
from rollerctl.control.interface import ControllerState, Target
from rollerctl.control.layout import Layout, make_layout
from rollerctl.control.limits import Box
from rollerctl.control.roles import Role
from rollerctl.control.settings import DEFAULT_SETTINGS, ControllerSettings
from rollerctl.model import PROXIMAL_IDX, HandModel
from rollerctl.params import FINGERS

__all__ = ["QPProblem", "assemble", "build_problem"]


@dataclass(frozen=True)
class QPProblem:
    """One tick's QP and what it was built from (the layout and the tick context)."""

    H: np.ndarray  # (15, 15)
    g: np.ndarray  # (15,)
    A: np.ndarray  # (m, 15)
    b: np.ndarray  # (m,)
    lb: np.ndarray  # (15,)
    ub: np.ndarray  # (15,)
    eq_labels: tuple[str, ...]  # one per row of A
    layout: Layout
    context: TickContext

    @property
    def roles(self) -> dict[int, Role]:
        """Each finger's role this tick."""
        return self.layout.roles

    @property
    def goal(self) -> str:
        """The goal configuration."""
        return self.layout.goal

    @property
    def contacts(self) -> dict[int, Contact]:
        """The contacts computed this tick, by finger."""
        return self.context.contacts.as_dict()

    @property
    def free(self) -> np.ndarray:
        """(9,) bool: joints without a fixed-rate row (the layout's)."""
        return self.layout.free

    def odometry_rows(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """No-slip rows ``J θ̇ = Gᵀ ν`` for the estimate, tier by tier: [(J, Gᵀ), ...].

        The driving contacts' linear rows (and a soft finger's spin row); the supports'
        linear rows (they observe what the first tier cannot); the spin rows of contacts
        whose spin may slip (:func:`rollerctl.odometry.twist_from_joint_rates`).
        """
        flat = self.context.rows.flat
        rows = [flat[tier] for tier in self.layout.odometry_tiers]
        return [(r[:, :N_Q], -r[:, N_Q:]) for r in rows]

    @property
    def pivot_error_rad(self) -> float:
        """Largest |target − θ| over the pivots with a target (a transition's distance)."""
        return self.context.pivot_error_rad(self.layout.pivot_errors)

    @property
    def approach_gap_m(self) -> float:
        """Largest gap [m] of the joining fingers (0 without any)."""
        approach = self.layout.approach
        return float(approach.gaps_m(self.context).max()) if approach is not None else 0.0

    @functools.cached_property
    def proximal_closing(self) -> np.ndarray:
        """(3,) per finger: +1 if raising its proximal closes on the object, −1 if not, 0: clear."""
        fingers = np.array(self.context.fingers, dtype=int)
        out = np.zeros(len(FINGERS))
        if len(fingers):
            entry = self.context.rows.normal[np.arange(len(fingers)), PROXIMAL_IDX[fingers - 1]]
            out[fingers - 1] = np.where(entry >= 0.0, 1.0, -1.0)
        return out


def assemble(ctx: TickContext, layout: Layout, target: Target) -> QPProblem:
    """The QP of one tick: every limit, term and constraint of ``layout`` on ``ctx``.

    Raises:
        ContactError: a contact's geometry is degenerate.
    """
    box = Box.unbounded()
    for limit in layout.limits:
        box = box.intersect(limit.box(ctx))
    residuals = [term.residual(ctx, target, box) for term in layout.terms]
    J = np.concatenate([r.jacobian for r in residuals])
    w = np.concatenate([r.weight for r in residuals])
    e = np.concatenate([r.target for r in residuals])
    equalities = [c.equality(ctx, box) for c in layout.constraints]
    return QPProblem(
        H=J.T @ (w[:, None] * J),
        g=-(J.T @ (w * e)),
        A=np.concatenate([q.A for q in equalities]) if equalities else np.zeros((0, N_X)),
        b=np.concatenate([q.b for q in equalities]) if equalities else np.zeros(0),
        lb=box.lower,
        ub=box.upper,
        eq_labels=tuple(label for q in equalities for label in q.labels),
        layout=layout,
        context=ctx,
    )


def build_problem(
    model: HandModel,
    state: ControllerState,
    target: Target,
    horizon_s: float,
    settings: ControllerSettings = DEFAULT_SETTINGS,
) -> QPProblem:
    """The QP at a plain state: kinematics at ``state.theta_rad``, then :func:`assemble`.

    Args:
        model: the hand model (updated at ``state.theta_rad``).
        state: joint angles, object estimate, active configuration.
        target: desired twist and configuration (a different configuration than
            ``state.active`` means a transition toward it).
        horizon_s: the time the command covers [s].
        settings: weights and gains.

    Raises:
        UnknownConfiguration: the target names no configuration.
        ContactError: a contact's geometry is degenerate.
    """
    layout = make_layout(model, state.active, target.configuration, settings)
    model.update(state.theta_rad)
    ctx = TickContext.build(
        model,
        model.roller_kinematics(),
        np.asarray(state.theta_rad, dtype=float),
        state.object_pose_G,
        state.shape,
        layout.fingers,
        horizon_s,
    )
    return assemble(ctx, layout, target)
