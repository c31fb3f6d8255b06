"""Which motions a plan may use, and at what rate (data: measured in the lockstep simulation).

A motion turns the object about one axis of G through its centre, in a configuration where
Table II lists that rotation. The planner reads :data:`MOTION_AXES`; :data:`AVOIDED_MOTIONS`
records why the other rotations of Table II are left out. :data:`WORKING_CENTRES` says where
a configuration's motions and departures run with the centre, when that is not where the
transition into it leaves it: a plan moves the centre there first (a
:class:`~rollerctl.planning.segments.Centre` segment along the configuration's pure
translations).
"""

from __future__ import annotations

__all__ = [
    "AVOIDED_MOTIONS",
    "CENTRE_SPEED_M_S",
    "MOTION_AXES",
    "ROTATION_RATE_RAD_S",
    "WORKING_CENTRES",
]

#: Speed of every planned rotation [rad/s] (the executor slows down near the end).
ROTATION_RATE_RAD_S = 0.5
#: Speed of every planned centre move [m/s] (the executor slows down near the end).
CENTRE_SPEED_M_S = 0.01

#: configuration → axis → what was measured (0.5 rad/s, nominal sphere, ground truth).
MOTION_AXES: dict[str, dict[str, str]] = {
    "VVV": {"RZ": "pure in Table II; as a ±90° goal 0.45–0.51° on the truth, centre 0.2 mm"},
    "VVH": {
        "RX": "coupled with T_Z in Table II; with the centre on the X axis (WORKING_CENTRES) "
        "±90° to 0.25° (R 30 mm), centre within 0.13 mm"
    },
}

#: configuration → (the configuration whose nominal centre it works at, why; measured in
#: lockstep, R 30 mm, ground truth).
WORKING_CENTRES: dict[str, tuple[str, str]] = {
    "VVH": (
        "VVV",
        "the transition into VVH settles the centre at VVH's nominal one, 5.5 mm toward finger "
        "3 (the Fig. 5 lever); from there R_X +90° also lifts the ball 6.2 mm (T_Z coupled), "
        "and VVH → VVV turns it 1.0° (2.3° after the R_X). On the X axis (VVV's nominal "
        "centre, T_Y in VVH) R_X +90° moves the centre 0.13 mm and VVH → VVV turns the ball "
        "0.05–0.4°",
    ),
}

#: (configuration, axis) → why a plan does not use it.
AVOIDED_MOTIONS: dict[tuple[str, str], str] = {
    ("HHx", "RY"): "after VVV→HHx, +90° at 0.5 rad/s turned the ball 88.6° and moved the "
    "centre 1.8 mm along X; HHx is reached with the estimate 4.6° off and left by no allowed "
    "transition (transitions.py)",
    ("VVx", "RZ"): "VVV's R_Z with two fingers instead of three",
    ("VVx", "RY"): "coupled with T_X (the ball rolls along the rollers)",
    ("PPx", "RX"): "the pivots' turn, undone by the transition out of PPx (transitions.py)",
}
