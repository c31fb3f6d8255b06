"""What each finger does for the controller, per configuration and during a transition (data).

The contact model of a configuration is a table, :data:`CONTROL_ROLES`, not branches in the
QP: the terms and constraints of :mod:`rollerctl.control.layout` read it. The model
analysis (``rollerctl analyze dof``) classifies Table II with the same roles.
"""

from __future__ import annotations

from enum import Enum

from rollerctl.configurations import MODES, Configuration, configuration
from rollerctl.params import FINGERS

__all__ = [
    "CONTROL_ROLES",
    "DRIVING",
    "PRESSING",
    "Role",
    "pivot_targets",
    "transition_roles",
]


class Role(Enum):
    """What a finger does for the controller in a tick."""

    DRIVE = "drive"  # soft finger: linear no-slip rows hard, spin transmitted (heavily penalised)
    DRIVE_TORSION = "drive_torsion"  # linear rows hard, spin slip resisted by torsional friction
    DRIVE_POINT = "drive_point"  # point contact with friction: linear rows hard, spin free
    SUPPORT = "support"  # normal row hard (contact kept), tangential slip and spin penalised
    APPROACH = "approach"  # joining in a transition: gap closed by a soft term
    OPEN = "open"  # unused or leaving: proximal opened, roller stopped, pivot held


_D, _T, _P = Role.DRIVE, Role.DRIVE_TORSION, Role.DRIVE_POINT
_S, _O = Role.SUPPORT, Role.OPEN
#: Contact roles for control, per configuration (docs/controller.md). Fingers 1 and 2
#: drive. Where the rollers move the object (H and V rollers), a spin of the object about a
#: contact normal is slip that torsional friction resists but cannot forbid: off the
#: nominal size the rollers tilt and R_Z, T_Z need some of it. Where the pivots move it
#: (PPx), the spin is the transmission itself: soft fingers. Finger 3, when used with 1 and
#: 2, is a support whose slip is penalised: it keeps contact and rolls along, and lets VVV
#: produce T_Y (its proximal arc lifts its contact by (b + r)/a per unit retreat). VVH's
#: fingers are point contacts: Fig. 5's T_Z rolls the ball about X on them, a spin about
#: their (nearly X) normals.
CONTROL_ROLES: dict[str, dict[int, Role]] = {
    "HHx": {1: _T, 2: _T, 3: _O},
    "VVx": {1: _T, 2: _T, 3: _O},
    "PPx": {1: _D, 2: _D, 3: _O},
    "VVH": {1: _P, 2: _P, 3: _P},
    "VVV": {1: _T, 2: _T, 3: _S},
    "HHH": {1: _T, 2: _T, 3: _S},
}
if set(CONTROL_ROLES) != set(MODES):  # pragma: no cover - a data error
    raise RuntimeError("CONTROL_ROLES must cover every configuration of Table II")

#: Roles whose linear no-slip rows are hard: they move the object.
DRIVING = frozenset({Role.DRIVE, Role.DRIVE_TORSION, Role.DRIVE_POINT})
#: Roles whose proximal presses into the object (a preload on its target); these fingers
#: are on the object, and the contact fit uses them.
PRESSING = DRIVING | {Role.SUPPORT}


def transition_roles(source: str, goal: str) -> dict[int, Role]:
    """Roles while going from ``source`` to ``goal`` (equal names: the settled roles).

    A finger used by both keeps the goal's role, except that fingers whose pivots turn
    together (two or more rollers changing between V, H and P) have their spin lightly
    priced while they do (``DRIVE_TORSION``): a pivot turn spins its roller about the
    contact normal, and the object cannot follow several such spins at once. Priced as a
    soft finger's (``DRIVE``), the spins made the QP move the proximals against them and
    the object with them: 48 mm in VVV → HHH, the estimate 44° off; with torsional slip,
    0.4 mm and 0.2°. One pivot turning alone (finger 3 into VVH) keeps the goal's role. A
    finger used only by the goal approaches, and one the goal does not use opens.
    """
    src, dst = CONTROL_ROLES[source], CONTROL_ROLES[goal]
    if source == goal:
        return dict(dst)
    letters = configuration(source).roles, configuration(goal).roles
    turning = {
        i
        for i in FINGERS
        if src[i] is not Role.OPEN and dst[i] is not Role.OPEN and letters[0][i] != letters[1][i]
    }
    out: dict[int, Role] = {}
    for i in FINGERS:
        used_src, used_dst = src[i] is not Role.OPEN, dst[i] is not Role.OPEN
        if used_src and used_dst:
            out[i] = Role.DRIVE_TORSION if i in turning and len(turning) >= 2 else dst[i]
        elif used_dst:
            out[i] = Role.APPROACH
        else:
            out[i] = Role.OPEN
    return out


def pivot_targets(config: Configuration) -> dict[int, float | None]:
    """Pivot angle [rad] each finger is held at; ``None`` for P fingers (their pivot moves)."""
    nominal = config.pivot_targets_rad()
    return {i: None if config.roles[i] == "P" else nominal[i] for i in FINGERS}
