"""Joint limits over the horizon: ``max(−v, (q_min − q)/h) ≤ θ̇ ≤ min(v, (q_max − q)/h)``."""

from __future__ import annotations

from rollerctl.control.context import N_Q, TickContext
from rollerctl.control.limits.base import Box, Limit
from rollerctl.linalg import clamp
from rollerctl.model import HandModel

__all__ = ["JointBox"]


class JointBox(Limit):
    """Position limits reached no sooner than the horizon, within the velocity limits.

    Rollers are continuous (±inf position limits): their bound is the velocity limit alone.
    """

    name = "joint_box"

    def __init__(self, model: HandModel) -> None:
        self.lower_rad = model.lower_rad
        self.upper_rad = model.upper_rad
        self.velocity_rad_s = model.velocity_limit_rad_s

    def box(self, ctx: TickContext) -> Box:
        """The box on θ̇ for the measured angles and the horizon."""
        v, h, theta = self.velocity_rad_s, ctx.horizon_s, ctx.theta_rad
        out = Box.unbounded()
        # ±inf − θ stays ±inf (never NaN) and clips to ±v.
        out.lower[:N_Q] = clamp((self.lower_rad - theta) / h, -v, v)
        out.upper[:N_Q] = clamp((self.upper_rad - theta) / h, -v, v)
        return out
