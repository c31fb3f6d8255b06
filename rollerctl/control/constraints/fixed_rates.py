"""Fixed joint rates: what a configuration holds, whatever the twist.

- an unused or leaving finger: its proximal opens toward ``open_proximal_rad`` at up to
  ``open_rate_rad_s``, its roller stops, its pivot holds where it is;
- a settled configuration's H and V pivots: held at their angle, ``(target − θ)/h``.

Every rate is brought within the box (a fixed rate never pushes a joint past its limit).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from rollerctl.control.constraints.base import Constraint, Equality
from rollerctl.control.context import TickContext
from rollerctl.control.limits.base import Box
from rollerctl.control.terms.base import unit_rows
from rollerctl.linalg import clamp
from rollerctl.params import JOINT_NAMES

__all__ = ["Fixed", "FixedRates", "Hold"]


class Hold(Enum):
    """How a fixed joint's rate is chosen."""

    ZERO = "zero"  # θ̇ = 0
    ANGLE = "angle"  # θ̇ = (target − θ)/h: held at a target angle
    OPEN = "open"  # θ̇ = clamp((open − θ)/h, ±open rate): an unused proximal opening


@dataclass(frozen=True)
class Fixed:
    """One fixed joint: index in the 9-vector, how it is held, and its target [rad]."""

    joint: int
    hold: Hold
    target_rad: float = 0.0


class FixedRates(Constraint):
    """Rows ``θ̇_j = rate_j`` for the fixed joints, labelled ``fix/<joint name>``."""

    name = "fixed_rates"

    def __init__(self, fixed: tuple[Fixed, ...], open_rate_rad_s: float) -> None:
        self.fixed = fixed
        self.joints = np.array([f.joint for f in fixed], dtype=int)
        self.targets_rad = np.array([f.target_rad for f in fixed])
        self.angle = np.array([f.hold is not Hold.ZERO for f in fixed], dtype=bool)
        self.opening = np.array([f.hold is Hold.OPEN for f in fixed], dtype=bool)
        self.open_rate_rad_s = open_rate_rad_s
        self.rows = unit_rows(self.joints)
        self.labels = tuple(f"fix/{JOINT_NAMES[f.joint]}" for f in fixed)

    def equality(self, ctx: TickContext, box: Box) -> Equality:
        """The fixed rates [rad/s] this tick, within the box."""
        rate = np.where(
            self.angle, (self.targets_rad - ctx.theta_rad[self.joints]) / ctx.horizon_s, 0.0
        )
        rate[self.opening] = clamp(rate[self.opening], -self.open_rate_rad_s, self.open_rate_rad_s)
        return Equality(self.rows, box.clip(self.joints, rate), self.labels)
