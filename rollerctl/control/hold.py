"""Holding the object where it is: the grip its position needs, and the workspace edge.

The grip table (:mod:`rollerctl.control.grip`) holds each configuration's *nominal* grasp.
Off it the same efforts may not hold the object. In VV× moved along Y the weight's line no
longer passes through the line between the two contacts, and its moment about that line
is carried only by the contacts' torsional friction (at most ``torsion_m`` × the normal
force each): with the table's 0.1 N·m a 50 g ball at R 30 mm swung down about that line
after 11.6 mm of T_Y (lockstep; 18 mm with 0.2 N·m, 26 mm with 0.4 N·m), and the joints,
which do not move when it swings, saw it only once it had fallen 31 mm.

So, in a settled configuration, the grip is solved again where the object is
(:func:`rollerctl.grasp_force.hold_grip`: friction pyramids and torsional friction, the
grip margin on the weight) whenever the estimated centre has moved ``hold_update_m`` from
the last solve, and also ``hold_lookahead_m`` ahead along each commanded translation; the
command's efforts are the larger of those and the table's. Where no grip up to
``max_grip_effort`` holds the object ahead (or a contact there would leave its roller's
side), that translation is the *workspace edge*: the commanded twist loses its component
toward it, and the status says "T_Y at the workspace edge". The edge comes from the contact
geometry, the friction and the actuators, for this object: it is not a box.
"""

from __future__ import annotations

import numpy as np

from rollerctl.configurations import TWIST_AXES
from rollerctl.contact import ObjectShape, pose_from_position, roller_contacts
from rollerctl.control.interface import Target
from rollerctl.control.settings import ControllerSettings
from rollerctl.exceptions import SolverError
from rollerctl.grasp_force import hold_grip
from rollerctl.model import PROXIMAL_IDX, HandModel, RollerKinematics

__all__ = ["Hold"]

_MOVING_M_S = 1e-6  # a commanded translation faster than this [m/s] is checked ahead
_SIGNS = (1.0, -1.0)


class Hold:
    """The grip where the object is, and the translations stopped at the workspace edge.

    Args:
        model: the hand model (updated at this tick's angles when called).
        shape: the object.
        mass_kg: its mass [kg]; friction: its Coulomb coefficient on the rollers;
        torsion_m: its torsional friction [m] (moment per newton of normal force).
        margin: the factor on the weight the grip resists (the grip table's).
        settings: ``hold_update_m``, ``hold_lookahead_m``, ``max_grip_effort``.
    """

    def __init__(
        self,
        model: HandModel,
        shape: ObjectShape,
        mass_kg: float,
        friction: float,
        torsion_m: float,
        margin: float,
        settings: ControllerSettings,
    ) -> None:
        self.model = model
        self.shape = shape
        self.mass_kg = mass_kg
        self.friction = friction
        self.torsion_m = torsion_m
        self.margin = margin
        self.update_m = settings.hold_update_m
        self.lookahead_m = settings.hold_lookahead_m
        self.lookahead_s = settings.hold_lookahead_s
        self.decel = settings.max_linear_decel_m_s2
        self.ceiling = settings.max_grip_effort
        self.rate = settings.grip_rate_n_m_s
        #: Efforts (9) [N·m] where the object is and ahead of it; None: the table's alone.
        self.effort: np.ndarray | None = None
        #: The efforts commanded: following :attr:`effort` at ``grip_rate_n_m_s`` at most.
        self.applied: np.ndarray | None = None
        #: Per linear axis (X, Y, Z) and direction (+, −): the workspace edge is there.
        self.blocked = np.zeros((3, 2), dtype=bool)
        self._checked = np.zeros((3, 2), dtype=bool)  # looked ahead since the last solve
        self._centre_G: np.ndarray | None = None  # where the last solve was [m]
        self._fingers: tuple[int, ...] = ()
        self._least = np.zeros(0)  # the table's effort of each finger pressing [N·m]

    def reset(self, carry: np.ndarray | None = None) -> None:
        """Forget the solves (a transition, a fault, a new grasp).

        Args:
            carry: the efforts (9) [N·m] commanded now, which the grip keeps (at least the
                table's) and resumes from, slewing to the next solves; None: the table's
                grip alone. A transition carries its grip into the goal: VV× → HH× at
                20 mm/200 g/μ 0.5 dropped the ball when its 0.45 N·m fell to HH×'s table
                (0.12) and the hold began to slew up from there.
        """
        self.effort = None
        self.applied = None if carry is None else np.array(carry, dtype=float)
        self.blocked[:] = False
        self._checked[:] = False
        self._centre_G = None
        self._fingers = ()

    def update(
        self,
        rollers: RollerKinematics,
        centre_G: np.ndarray,
        fingers: tuple[int, ...],
        twist_G: np.ndarray,
        table: np.ndarray,
        elapsed_s: float,
    ) -> None:
        """Solve the grip again if the centre [m] (G) moved, and look ahead of ``twist_G``.

        Args:
            rollers: this tick's roller kinematics (the model updated at θ).
            centre_G: the estimated centre [m].
            fingers: the fingers pressing on the object.
            twist_G: the commanded twist [m/s, rad/s] (its translation is looked ahead of).
            table: the grip table's efforts (9) [N·m]: each finger pushes with at least that.
            elapsed_s: time since the last tick [s] (the grip's slew).
        """
        if self._moved(centre_G, fingers):  # one solve per tick: here, or one look-ahead
            self._centre_G, self._fingers = centre_G.copy(), fingers
            self.blocked[:] = False
            self._checked[:] = False
            self._least = table[PROXIMAL_IDX[[i - 1 for i in fingers]]]
            self.effort = self._grip_at(rollers, centre_G)
        else:
            self._look_ahead(rollers, centre_G, twist_G)
        if self.effort is None:  # no hold the model explains here: the grip stays as it is
            return
        start = table if self.applied is None else self.applied
        step = self.rate * elapsed_s
        self.applied = np.clip(self.effort, start - step, start + step)

    def _moved(self, centre_G: np.ndarray, fingers: tuple[int, ...]) -> bool:
        """Whether the last solve is stale: the centre moved, or other fingers press."""
        return (
            self._centre_G is None
            or fingers != self._fingers
            or np.linalg.norm(centre_G - self._centre_G) >= self.update_m
        )

    def _look_ahead(
        self, rollers: RollerKinematics, centre_G: np.ndarray, twist_G: np.ndarray
    ) -> None:
        """Check the first commanded translation not yet checked since the last solve."""
        for k in range(3):
            v = twist_G[k]
            if abs(v) <= _MOVING_M_S:
                continue
            s = 0 if v > 0.0 else 1
            if self._checked[k, s]:
                continue
            self._checked[k, s] = True
            ahead_G = centre_G.copy()
            ahead_G[k] += _SIGNS[s] * self.lookahead(abs(v))
            effort = self._grip_at(rollers, ahead_G)
            if effort is None:
                # An edge only from a hold the model explains: where no grip of the model
                # holds the object where it is (held all the same), ahead says nothing.
                self.blocked[k, s] = self.effort is not None
            elif self.effort is not None:
                self.effort = np.maximum(self.effort, effort)
            return

    def lookahead(self, speed_m_s: float) -> float:
        """How far ahead [m] a translation at ``speed_m_s`` is checked: where it could stop."""
        braking = speed_m_s**2 / (2.0 * self.decel)
        return max(self.lookahead_m, speed_m_s * self.lookahead_s + braking)

    def stopped(self, twist_G: np.ndarray) -> np.ndarray:
        """Mask (3) of ``twist_G``'s translations toward the workspace edge."""
        v = np.asarray(twist_G[:3], dtype=float)
        return ((v > _MOVING_M_S) & self.blocked[:, 0]) | ((v < -_MOVING_M_S) & self.blocked[:, 1])

    def limit(self, target: Target) -> Target:
        """``target`` without its translation toward the workspace edge."""
        stopped = self.stopped(target.twist)
        if not stopped.any():
            return target
        twist = np.array(target.twist, dtype=float)
        twist[:3][stopped] = 0.0
        return Target(twist, target.configuration, target.weights)

    def at_edge(self, twist_G: np.ndarray) -> tuple[str, ...]:
        """The axes of ``twist_G`` ("T_Y") that the workspace edge stops."""
        return tuple(
            f"{TWIST_AXES[k][0]}_{TWIST_AXES[k][1]}" for k in np.flatnonzero(self.stopped(twist_G))
        )

    def efforts(self, table: np.ndarray) -> np.ndarray:
        """The command's effort limits (9): the table's, raised to the grip where it is."""
        if self.applied is None:
            return table
        return np.maximum(table, self.applied)

    def _grip_at(self, rollers: RollerKinematics, centre_G: np.ndarray) -> np.ndarray | None:
        """Efforts (9) that hold the object centred at ``centre_G``, None where none does.

        None: no force distribution with every finger's effort between the table's and the
        ceiling, or a contact off its roller's side. The contacts are those of the rollers
        where they are, with the object moved.
        """
        if not self._fingers:
            return None
        found = roller_contacts(
            self.shape,
            pose_from_position(centre_G),
            rollers.rows(self._fingers),
            self.model.params,
            self._fingers,
        )
        if not found.on_side.all():
            return None
        try:
            grip = hold_grip(
                self.model,
                found.as_dict(),
                centre_G,
                self.mass_kg,
                self.friction,
                self.torsion_m,
                self._least,
                self.ceiling,
                self.margin,
            )
        except SolverError:
            return None
        return grip.effort
