"""The twist the QP tracks: the command bounded by what the configuration can do, and slewed.

- **Speed bound.** Per configuration, each axis of ν is bounded by the speed that the joints'
  velocity limits allow along it at the configuration's nominal grasp of this object: the
  QP's joint rates for a small twist along that axis, scaled until the first joint reaches
  its limit, times ``twist_bound_fraction`` (headroom for the grip's corrections). An axis
  the configuration does not produce (the QP delivers less than half of the small twist)
  has no bound here: the QP delivers what it can and the status says it is limited. A
  commanded twist beyond the bound is clipped; the loop counts and reports it.
- **Acceleration.** The twist the QP tracks speeds up toward the bounded command by at most
  ``max_linear_accel_m_s2`` and ``max_angular_accel_rad_s2`` times the elapsed time, and
  slows down by at most the (ten times larger) decel limits: a step from rest to 0.49 m/s
  along HH×'s T_X threw the ball out of the hand within 0.1 s; ramped at 2 m/s², the same
  command holds it. A stop from a slow motion takes one tick, as it did unshaped (a stop
  ramped over a few ticks passed slowly through the yielding policy's proportional band
  and left the ball 0.27 mm off where HH× T_X stopped it).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from rollerctl.configurations import TWIST_AXES, Grasp, coupling_weights
from rollerctl.contact import ObjectShape
from rollerctl.control.context import N_NU, N_Q
from rollerctl.control.interface import ControllerState, Target
from rollerctl.control.problem import build_problem
from rollerctl.control.settings import ControllerSettings
from rollerctl.control.solvers import make_solver
from rollerctl.linalg import clamp
from rollerctl.model import HandModel

__all__ = ["PROBE", "TwistShaper", "speed_bound"]

#: Size [m/s, rad/s] of the twist that probes each axis (small: no joint near its limit).
PROBE = 1e-3


def speed_bound(
    model: HandModel,
    shape: ObjectShape,
    settings: ControllerSettings,
    grasp: Grasp | None,
    horizon_s: float = 0.002,
) -> np.ndarray:
    """The largest command (6) [m/s, rad/s] along each axis of ν in ``grasp``'s configuration.

    The joint rates an axis needs are the QP's for a small twist along it less its rates at
    rest (an unused finger's opening, a gap's correction). ``inf`` where the configuration
    does not produce the axis, or (``grasp`` None) has no grasp of this object.
    """
    bound = np.full(N_NU, np.inf)
    if grasp is None:
        return bound
    name = grasp.configuration
    solver = make_solver(settings)
    state = ControllerState(grasp.q, pin.SE3(np.eye(3), grasp.object_position_G), name, shape)

    def solve(twist: np.ndarray) -> np.ndarray | None:
        target = Target(twist, name, coupling_weights(name, twist))
        return solver.solve(build_problem(model, state, target, horizon_s, settings)).x

    rest = solve(np.zeros(N_NU))
    if rest is None:
        return bound
    for axis in range(N_NU):
        twist = np.zeros(N_NU)
        twist[axis] = PROBE
        x = solve(twist)
        if x is None or x[N_Q + axis] < 0.5 * PROBE:
            continue
        rates = np.abs(x[:N_Q] - rest[:N_Q])
        moving = rates > 1e-9 * PROBE
        if moving.any():
            scale = float(np.min(model.velocity_limit_rad_s[moving] / rates[moving]))
            bound[axis] = settings.twist_bound_fraction * scale * PROBE
    return bound


class TwistShaper:
    """Clips the commanded twist to the goal configuration's bound and limits its rate.

    ``bound_of(name)`` gives a configuration's bound (:func:`speed_bound`); each is asked
    for once, when the configuration is first the goal (or by :meth:`prepare`).
    """

    def __init__(self, bound_of: Callable[[str], np.ndarray], settings: ControllerSettings) -> None:
        self._bound_of = bound_of
        self.bounds: dict[str, np.ndarray] = {}
        self.accel = np.array(
            [settings.max_linear_accel_m_s2] * 3 + [settings.max_angular_accel_rad_s2] * 3
        )
        self.decel = np.array(
            [settings.max_linear_decel_m_s2] * 3 + [settings.max_angular_decel_rad_s2] * 3
        )
        self.twist = np.zeros(N_NU)  # what the QP was last asked for
        #: The axes the last :meth:`shape` clipped, as "T_X 0.490 → 0.385 m/s" ("": none).
        self.clipped = ""

    def prepare(self, name: str) -> np.ndarray:
        """Configuration ``name``'s bound (6), computed on first use."""
        bound = self.bounds.get(name)
        if bound is None:
            bound = self.bounds[name] = np.asarray(self._bound_of(name), dtype=float)
        return bound

    def reset(self) -> None:
        """From rest (after a hold, a fault or a restart)."""
        self.twist = np.zeros(N_NU)
        self.clipped = ""

    def shape(self, twist_G: np.ndarray, configuration: str, elapsed_s: float) -> np.ndarray:
        """The twist the QP tracks this tick for the commanded ``twist_G`` (6, in G)."""
        bound = self.prepare(configuration)
        bounded = clamp(twist_G, -bound, bound)
        over = np.flatnonzero(bounded != twist_G)
        self.clipped = ", ".join(
            f"{TWIST_AXES[k][0]}_{TWIST_AXES[k][1]} {twist_G[k]:.3f} → {bounded[k]:.3f} "
            f"{'m/s' if k < 3 else 'rad/s'}"
            for k in over
        )
        change = bounded - self.twist
        slowing = change * self.twist < 0.0  # toward zero (or through it)
        step = np.where(slowing, self.decel, self.accel) * elapsed_s
        self.twist = self.twist + clamp(change, -step, step)
        return self.twist
