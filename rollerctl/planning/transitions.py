"""Which transitions a plan may use, and why (data: measured in the lockstep simulation).

Measured on the staged transitions (centre, turn, seat, settle) at the nominal sphere
(``rollerctl.sim.lockstep``, R 30 mm, from each source's settled nominal grasp, zero twist
until the controller is settled in the goal, then 0.3 s at rest; figures are ground truth:
rotation of the ball, centre displacement, time to settled, and how far the controller's
estimate is from the truth after it). The planner reads :data:`ALLOWED_TRANSITIONS` only;
:data:`AVOIDED_TRANSITIONS` records why every other ordered pair is left out, so that a pair
is never dropped silently. A pair moves from one table to the other on a new measurement,
with its reason.

Where two pivots turn together (V ↔ H, out of PPx) the ball follows them (89.8° for 90°),
and the estimate reads about 5 % less (4.4–5.0° per 90°, 2.2° per 45°): so every route
through H rollers ends that far off on the estimate's word, which the executor then takes
for the truth.
"""

from __future__ import annotations

from rollerctl.configurations import MODES

__all__ = ["ALLOWED_TRANSITIONS", "AVOIDED_TRANSITIONS", "allowed_from"]

_EST = "the estimate reads {}° less than the ball turned"

#: (source, goal) → what was measured: the pair works.
ALLOWED_TRANSITIONS: dict[tuple[str, str], str] = {
    ("VVV", "VVH"): "finger 3's pivot turns alone, then the settle stage moves the centre to "
    "VVH's nominal one (+5.7 mm along Y): 0.1°, 2.09 s, estimate within 0.05°",
    ("VVH", "VVV"): "from VVH's working centre on the X axis (the grasp plans leave it in): "
    "0.07°, 0.12 mm, 1.56 s (from VVH's nominal centre: 1.3° and 1.1 mm)",
    ("VVV", "HHx"): "pivots 1, 2 turn the ball +89.8° about X, centre 0.1 mm, 1.56 s; "
    + _EST.format(4.6)
    + " (a dead end: a goal may end in HHx)",
    ("VVH", "HHx"): "the centre back onto the pivot axes (5.8 mm), then +89.8° about X, "
    "2.07 s; " + _EST.format(4.6),
}

_TWO_FINGERS = "works, but holds the ball on two fingers for nothing VVV and VVH lack"

_H_TO_V = (
    "works (the centring stage first lowers the ball onto "
    "fingers 1 and 2's pivot axes), but " + _EST.format("{}") + ": a route V → H → V would "
    "end twice that far off"
)
#: (source, goal) → why a plan does not use the pair.
AVOIDED_TRANSITIONS: dict[tuple[str, str], str] = {
    ("HHx", "VVx"): _H_TO_V.format(4.6) + " (−89.9°, centre 18.7 mm lower, 2.75 s)",
    ("HHx", "VVH"): _H_TO_V.format(4.4) + " (−89.9°, centre 19.6 mm off, 3.35 s)",
    ("HHx", "VVV"): _H_TO_V.format(4.4) + " (−89.8°, centre 18.7 mm lower, 2.82 s)",
    ("HHH", "VVx"): _H_TO_V.format(5.0) + " (−90.2°, centre 25 mm off, 2.86 s)",
    ("HHH", "VVH"): "finger 3 on the ball at both ends, no centring: 4.4° and 4.6 mm off",
    ("HHH", "VVV"): "finger 3 on the ball at both ends, no centring: 3.6° and 6.4 mm off",
    ("VVV", "HHH"): "works (1.0°, 0.4 mm), but HHH is left only by transitions that move the "
    "ball 3.6–4.4° and 5–6 mm or leave the estimate 5° off",
    ("VVV", "VVx"): f"{_TWO_FINGERS} (0.0°, 0.0 mm, immediate)",
    ("VVx", "VVV"): f"{_TWO_FINGERS} (0.0°, 0.1 mm, 1.36 s)",
    ("VVH", "VVx"): f"{_TWO_FINGERS} (0.0°, 0.0 mm, immediate)",
    ("VVx", "VVH"): f"{_TWO_FINGERS} (0.1°, the settle's 5.6 mm, 2.13 s)",
    ("VVx", "HHx"): "works (+89.9°), but VVV → HHx does the same with three fingers",
    ("VVx", "HHH"): "+81.2° for the pivots' 90°, " + _EST.format(3.8),
    ("VVH", "HHH"): "works (1.2°, 2.0 mm), but HHH is left only by the transitions above",
    ("HHx", "HHH"): "works (0.1°), but HHH is left only by the transitions above",
    ("HHH", "HHx"): "works (0.0°), but adds nothing HHx lacks",
}
for _source in MODES:  # PPx: its transitions' rotation is the pivots' remaining turn
    for _goal in MODES:
        if _source != _goal and "PPx" in (_source, _goal):
            AVOIDED_TRANSITIONS[(_source, _goal)] = (
                "PPx's R_X is the pivots' turn, and leaving PPx turns the ball by the pivots' "
                "remaining angle (−45.0° to V, +44.9° to H from 45°, the estimate 2.2° short): "
                "the rotation depends on the pivot angle, not on the pair, and a PPx visit "
                "between the same rollers turns the ball back"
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
