"""The structure of the QP for a pair of configurations: which terms, constraints and limits.

What a tick's problem is made of depends only on the active configuration, the goal (a
transition when they differ), the model and the settings: :func:`make_layout` builds that
once per pair from :data:`rollerctl.control.roles.CONTROL_ROLES` and Table II, and the
controller keeps the layouts it has built. Adding a term to the objective is one file in
:mod:`rollerctl.control.terms` and one line in :func:`make_layout`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollerctl.configurations import configuration
from rollerctl.control.constraints import (
    Constraint,
    Fixed,
    FixedRates,
    Hold,
    NoSlip,
    PivotSync,
    SpinFollows,
)
from rollerctl.control.context import LINEAR, ROWS_PER_CONTACT, SPIN
from rollerctl.control.limits import JointBox, Limit, TwistBound
from rollerctl.control.roles import DRIVING, PRESSING, Role, pivot_targets, transition_roles
from rollerctl.control.settings import ControllerSettings
from rollerctl.control.terms import (
    Approach,
    DriveSpin,
    PivotDrive,
    Regularisation,
    StillJoints,
    SupportSlip,
    Term,
    TwistTracking,
)
from rollerctl.model import PIVOT_IDX, PROXIMAL_IDX, ROLLER_IDX, HandModel
from rollerctl.params import FINGERS, JOINT_NAMES

__all__ = ["Layout", "make_layout"]


@dataclass(frozen=True)
class Layout:
    """Terms, constraints and limits of the QP from ``source`` toward ``goal``.

    Attributes:
        source: the active configuration.
        goal: the goal configuration (``source`` when settled).
        roles: each finger's role.
        fingers: fingers whose contact is computed (every finger not opened).
        terms: the objective's terms.
        constraints: the hard equality rows.
        limits: the box.
        pivot_errors: (joint, target) of the pivots whose error measures a transition.
        approach: the joining fingers' term (``None`` without one).
    """

    source: str
    goal: str
    roles: dict[int, Role]
    fingers: tuple[int, ...]
    terms: tuple[Term, ...]
    constraints: tuple[Constraint, ...]
    limits: tuple[Limit, ...]
    pivot_errors: tuple[tuple[int, float], ...]
    approach: Approach | None
    #: The estimate's tiers of rows of ContactRows.flat: the driving contacts' (and a soft
    #: finger's spin), the supports' linear rows, the spin of contacts that may slip.
    odometry_tiers: tuple[np.ndarray, ...]
    pressing: tuple[int, ...]  # fingers whose proximal presses into the object
    free: np.ndarray  # (9,) bool: joints without a fixed-rate row

    @property
    def in_transition(self) -> bool:
        """True while going from one configuration to another."""
        return self.source != self.goal


def make_layout(model: HandModel, source: str, goal_name: str, s: ControllerSettings) -> Layout:
    """The layout from ``source`` toward ``goal_name`` (equal: the settled configuration).

    Raises:
        UnknownConfiguration: either name is not a configuration of Table II.
    """
    goal = configuration(goal_name)
    roles = transition_roles(configuration(source).name, goal.name)
    settled = goal.name == source
    fingers = tuple(i for i in FINGERS if roles[i] is not Role.OPEN)
    pivots = pivot_targets(goal)
    moving = set(goal.moving_joints().tolist())
    w_linear = 1.0 / s.length_scale_m**2  # [cost] / [m/s]², as the twist's linear part
    spin_weight = {Role.DRIVE: s.drive_spin_weight, Role.DRIVE_TORSION: s.torsion_weight}

    fixed: list[Fixed] = []
    still: list[int] = []
    driven: list[tuple[int, float]] = []
    for k, i in enumerate(FINGERS):
        proximal, pivot, roller = int(PROXIMAL_IDX[k]), int(PIVOT_IDX[k]), int(ROLLER_IDX[k])
        if roles[i] is Role.OPEN:
            fixed += [
                Fixed(proximal, Hold.OPEN, s.open_proximal_rad),
                Fixed(roller, Hold.ZERO),
                Fixed(pivot, Hold.ZERO),  # held where it is
            ]
            continue
        if settled:
            still += [j for j in (proximal, roller) if j not in moving]
        target = pivots[i]
        if target is None:
            continue  # a P pivot: the motion (synchronised below)
        if settled:
            fixed.append(Fixed(pivot, Hold.ANGLE, target))
        else:
            driven.append((pivot, target))
    p_fingers = tuple(i for i in fingers if pivots[i] is None)

    def of_role(*kinds: Role) -> tuple[int, ...]:
        return tuple(i for i in fingers if roles[i] in kinds)

    approach = (
        Approach(
            of_role(Role.APPROACH),
            s.approach_weight * w_linear,
            s.approach_gain_1_s,
            s.approach_rate_m_s,
            tuple(driven),
            s.approach_clearance_m,
            s.approach_near_rad,
        )
        if of_role(Role.APPROACH)
        else None
    )
    terms: list[Term | None] = [
        TwistTracking(s.length_scale_m),
        Regularisation(s.regularisation),
        DriveSpin(of_role(Role.DRIVE, Role.DRIVE_TORSION), spin_weight, roles)
        if of_role(Role.DRIVE, Role.DRIVE_TORSION)
        else None,
        SupportSlip(of_role(Role.SUPPORT), s.slip_weight * w_linear, s.spin_weight)
        if of_role(Role.SUPPORT)
        else None,
        StillJoints(tuple(still), s.still_weight) if still else None,
        approach,
        PivotDrive(
            tuple(j for j, _ in driven),
            tuple(t for _, t in driven),
            s.pivot_drive_weight,
            s.transition_rate_rad_s,
        )
        if driven
        else None,
    ]
    noslip = NoSlip(fingers, roles, s.gap_gain, s.gap_rate_max_m_s, s.compression_m)
    resisting = [k for k, i in enumerate(fingers) if roles[i] in (Role.DRIVE, Role.DRIVE_TORSION)]
    constraints: list[Constraint | None] = [
        noslip,
        SpinFollows(
            noslip.rows,
            tuple(resisting),
            np.array([spin_weight[roles[fingers[k]]] for k in resisting]),
        )
        if resisting
        else None,
        FixedRates(tuple(fixed), s.open_rate_rad_s) if fixed else None,
        PivotSync(p_fingers) if settled and len(p_fingers) >= 2 else None,
    ]
    pivot_errors = tuple(
        (int(PIVOT_IDX[i - 1]), t)
        for i in FINGERS
        if roles[i] is not Role.OPEN and (t := pivots[i]) is not None
    )
    tiers: tuple[list[int], list[int], list[int]] = ([], [], [])
    for k, i in enumerate(fingers):
        base = ROWS_PER_CONTACT * k
        if roles[i] in DRIVING:
            tiers[0].extend(base + r for r in LINEAR)
        if roles[i] is Role.DRIVE:  # a soft finger transmits its spin
            tiers[0].append(base + SPIN)
        elif roles[i] is Role.SUPPORT:
            tiers[1].extend(base + r for r in LINEAR)
        elif roles[i] is Role.DRIVE_TORSION:  # its spin may slip: the last evidence
            tiers[2].append(base + SPIN)
    return Layout(
        source=source,
        goal=goal.name,
        roles=roles,
        fingers=fingers,
        terms=tuple(t for t in terms if t is not None),
        constraints=tuple(c for c in constraints if c is not None),
        limits=(JointBox(model), TwistBound()),
        pivot_errors=pivot_errors,
        approach=approach,
        odometry_tiers=tuple(np.array(t, dtype=int) for t in tiers),
        pressing=tuple(i for i in fingers if roles[i] in PRESSING),
        free=~np.isin(np.arange(len(JOINT_NAMES)), [f.joint for f in fixed]),
    )
