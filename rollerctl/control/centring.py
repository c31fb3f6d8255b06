"""Centring before a turn: the object brought onto fingers 1 and 2's pivot axes first.

A pivot turns its roller about the pivot axis. With the object's centre on that axis (and
the contact at mid-roller) the turn only spins the roller about the contact normal, and the
object stays where it is; off the axis the contact sweeps an arc and the object must move
with it. HH× holds the ball 18.6 mm above that point (its contacts 27° above the rollers'
line, R 30 mm), and turning fingers 1 and 2 from there toward V rolled it 24 mm along Y
and out of the hand (HH× → VV×, HHH → VV×), or left the transition unfinished (HH× → VVV).
So a transition in which fingers 1 and 2 turn, while finger 3 is off the object at either
end, first moves the centre, in the source configuration, to where VV× holds it (the point
on both pivot axes at the ball's radius), then turns the pivots. (From VVH, 6 mm off the X
axis, VVH → HH× moved the centre 8 mm.)

With finger 3 on the object at both ends (HHH → VVV, HHH → VVH) the centre stays: lowering
the ball in HHH takes it off finger 3's roller. When finger 3 lets go of two V rollers
(VVH → VV×) the same stage first brings the centre onto their plane, VV×'s nominal centre:
two contacts hold a ball only with its centre above or below the line between them.

The same motion closes a transition into VVH ("settle"): VVH holds the ball off the X axis
toward finger 3 (Fig. 5), and a switch from a grasp on the axis (VVV, VV×, PP×) leaves it
near y = 0, where the contacts of fingers 1 and 2 no longer push it onto finger 3. The ball
is moved, in VVH along its pure axis, to VVH's nominal centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollerctl.configurations import configuration
from rollerctl.linalg import clamp

__all__ = [
    "CENTRE_CONFIGURATION",
    "SETTLED_CENTRES",
    "Centring",
    "centre_error_G",
    "needs_centring",
    "needs_settling",
]

#: The configuration whose nominal grasp puts the centre on fingers 1 and 2's pivot axes.
CENTRE_CONFIGURATION = "VVx"


def centre_error_G(centre_G: np.ndarray, estimate_G: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """``centre_G − estimate_G`` [m] (3, G) on the masked ``axes``, 0 on the others."""
    return np.where(axes, centre_G - estimate_G, 0.0)


def needs_centring(source: str, goal: str) -> bool:
    """Whether the transition ``source`` → ``goal`` centres the object first.

    Fingers 1 and 2 turn (their rollers change between V, H and P) and finger 3 is off the
    object at one end. From VV×, VVV or PP× the centre is already there and the stage ends
    at once; from HH×, HHH and VVH (6 mm off the X axis) it moves. Or finger 3 lets go of
    two V rollers (VVH → VV×): those two contacts hold the ball only with its centre on
    their plane, VV×'s nominal centre, and VVH holds it 5.5 mm toward finger 3 (R 30 mm):
    a 200 g ball let go there tipped 34° about the line between them and sank 2.6 mm,
    unseen (μ 1.0), or fell (R 45 mm).
    """
    src, dst = configuration(source).roles, configuration(goal).roles
    turning = all(src[i] != dst[i] for i in (1, 2))
    releasing_v = src[3] is not None and dst[3] is None and src[1] == src[2] == dst[1] == "V"
    return (turning and (src[3] is None or dst[3] is None)) or releasing_v


#: Goals whose nominal centre a transition ends at (the "settle" stage), and why.
SETTLED_CENTRES: dict[str, str] = {
    "VVH": "the ball off the X axis toward finger 3 (Fig. 5): near y = 0 the contacts of "
    "fingers 1 and 2 stop pushing it onto finger 3, and R_X by T_Z has no lever",
}


def needs_settling(source: str, goal: str) -> bool:
    """Whether the transition ``source`` → ``goal`` ends by moving to the goal's centre."""
    return source != goal and goal in SETTLED_CENTRES


@dataclass
class Centring:
    """The centring stage of one transition: move the centre to ``centre_G`` [m].

    Attributes:
        goal: the transition's goal, started once the centre is there.
        centre_G: where the centre must be before the pivots turn [m] (G).
        axes: mask (3) of the linear axes the source configuration moves.
        gain_1_s: approach gain [1/s]; speed_m_s bounds the approach.
        tolerance_m: the centre is there below this distance (on ``axes``).
        timeout_s: the turn starts after this anyway (the centre not reachable).
    """

    goal: str
    centre_G: np.ndarray
    axes: np.ndarray
    gain_1_s: float
    speed_m_s: float
    tolerance_m: float
    timeout_s: float
    elapsed_s: float = 0.0
    distance_m: float = 0.0  # the last distance to the centre [m]
    start_m: float | None = None  # the first distance [m]

    def update(self, estimate_G: np.ndarray, elapsed_s: float) -> tuple[np.ndarray, bool]:
        """(the linear velocity to command [m/s] (3, G), whether the turn may start)."""
        self.elapsed_s += elapsed_s
        error = centre_error_G(self.centre_G, estimate_G, self.axes)
        self.distance_m = distance = float(np.linalg.norm(error))
        if self.start_m is None:
            self.start_m = distance
        if distance <= self.tolerance_m or self.elapsed_s >= self.timeout_s:
            return np.zeros(3), True
        return clamp(self.gain_1_s * error, -self.speed_m_s, self.speed_m_s), False

    @property
    def fraction(self) -> float:
        """How much of the way to the centre is done (0..1)."""
        if not self.start_m:
            return 0.0
        return min(max(1.0 - self.distance_m / self.start_m, 0.0), 1.0)
