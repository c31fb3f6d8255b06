"""Which transitions a plan may use, and why (data: measured in the lockstep simulation).

Measured at the nominal sphere (``rollerctl.sim.lockstep``, from each source's settled
grasp, zero twist until the goal is in force, then 0.3 s at rest; figures are ground truth:
rotation about X of G, centre displacement; the allowed pairs out of VVH also from the grasp
VVV → VVH leaves, the one plans use). The planner reads :data:`ALLOWED_TRANSITIONS`
only; :data:`AVOIDED_TRANSITIONS` records why every other ordered pair is left out, so that
a pair is never dropped silently. A pair moves from one table to the other on a new
measurement, with its reason.
"""

from __future__ import annotations

from rollerctl.configurations import MODES

__all__ = ["ALLOWED_TRANSITIONS", "AVOIDED_TRANSITIONS", "allowed_from"]

#: (source, goal) → what was measured: the pair works.
ALLOWED_TRANSITIONS: dict[tuple[str, str], str] = {
    ("VVV", "VVH"): "finger 3's pivot turns alone: 0.1° and 0.07 mm, 1.56 s",
    ("VVH", "VVV"): "finger 3's pivot turns alone: 0.06° and 0.07 mm from the grasp VVV → VVH "
    "leaves (1.1° and 1.1 mm from VVH's nominal grasp), 1.56 s",
    ("VVV", "HHx"): "pivots 1, 2 turn the ball +89.8° about X, centre kept (0.2 mm), 1.56 s",
    ("VVH", "HHx"): "pivots 1, 2 turn the ball +89.9° about X, centre 0.3 mm off from the grasp "
    "VVV → VVH leaves (+89.3° and 8 mm from VVH's nominal grasp), 1.56 s",
}

_TWO_FINGERS = "works, but holds the ball on two fingers for nothing VVV and VVH lack"

_H_TO_V = "H→V rollers with the ball on top of H rollers"
#: (source, goal) → why a plan does not use the pair.
AVOIDED_TRANSITIONS: dict[tuple[str, str], str] = {
    ("HHx", "VVx"): f"{_H_TO_V}: the ball dropped (fingers 1, 2 lost it)",
    ("HHx", "VVH"): f"{_H_TO_V}: the ball fell 99 mm, the estimate read −82° for +35°",
    ("HHx", "VVV"): f"{_H_TO_V}: −119° about X for a predicted −90°, centre 34 mm off, 4 s",
    ("HHH", "VVx"): f"{_H_TO_V}: the ball dropped (fingers 1, 2 lost it)",
    ("HHH", "VVH"): f"{_H_TO_V}: −64° about X, centre 42 mm off",
    ("HHH", "VVV"): f"{_H_TO_V}: (−23°, 88°, −31°) and 34 mm off",
    ("VVV", "HHH"): "the ball rolled 47 mm along X, the estimate 22° off",
    ("VVV", "VVx"): f"{_TWO_FINGERS} (0.0°, 0.0 mm, immediate)",
    ("VVx", "VVV"): f"{_TWO_FINGERS} (0.1°, 0.25 mm, 1.31 s)",
    ("VVH", "VVx"): f"{_TWO_FINGERS} (0.0°, 0.0 mm, immediate)",
    ("VVx", "VVH"): f"{_TWO_FINGERS} (0.1°, 0.1 mm, 1.56 s)",
    ("VVx", "HHx"): "works (+89.9°), but VVV→HHx does the same with three fingers",
    ("VVx", "HHH"): "works (+81°), but HHH is left only by the failing H→V transitions",
    ("VVH", "HHH"): "works (+88.6°), but HHH is left only by the failing H→V transitions",
    ("HHx", "HHH"): "works (0.1°), but HHH is left only by the failing H→V transitions",
    ("HHH", "HHx"): "works (0.0°), but adds nothing HHx lacks",
}
for _source in MODES:  # PPx: its transitions' rotation is the pivots' remaining turn
    for _goal in MODES:
        if _source != _goal and "PPx" in (_source, _goal):
            AVOIDED_TRANSITIONS[(_source, _goal)] = (
                "PPx's R_X is the pivots' turn, and leaving PPx turns the ball by the pivots' "
                "remaining angle (−44.9° to V, +44.9° to H from 45°): the rotation depends on "
                "the pivot angle, not on the pair, and a PPx visit between the same rollers "
                "turns the ball back"
            )

_missing = (
    {(a, b) for a in MODES for b in MODES if a != b}
    - ALLOWED_TRANSITIONS.keys()
    - AVOIDED_TRANSITIONS.keys()
)
if _missing or ALLOWED_TRANSITIONS.keys() & AVOIDED_TRANSITIONS.keys():  # pragma: no cover
    raise RuntimeError(f"every ordered pair of configurations in exactly one table: {_missing}")


def allowed_from(source: str, avoid: frozenset[str] = frozenset()) -> tuple[str, ...]:
    """The configurations a plan may go to from ``source``, except those in ``avoid``."""
    return tuple(goal for (s, goal) in ALLOWED_TRANSITIONS if s == source and goal not in avoid)
