"""Which motions a plan may use, and at what rate (data: measured in the lockstep simulation).

A motion turns the object about one axis of G through its centre, in a configuration where
Table II lists that rotation. The planner reads :data:`MOTION_AXES`; :data:`AVOIDED_MOTIONS`
records why the other rotations of Table II are left out.
"""

from __future__ import annotations

__all__ = ["AVOIDED_MOTIONS", "MOTION_AXES", "ROTATION_RATE_RAD_S"]

#: Speed of every planned rotation [rad/s] (the executor slows down near the end).
ROTATION_RATE_RAD_S = 0.5

#: configuration → axis → what was measured (0.5 rad/s, nominal sphere, ground truth).
MOTION_AXES: dict[str, dict[str, str]] = {
    "VVV": {"RZ": "pure in Table II; ±90° to 0.1°, centre within 0.1 mm"},
    "VVH": {"RX": "coupled with T_Z in Table II; ±90° to 0.5°, centre within 0.2 mm"},
}

#: (configuration, axis) → why a plan does not use it.
AVOIDED_MOTIONS: dict[tuple[str, str], str] = {
    ("HHx", "RY"): "after VVV→HHx, +90° at 0.5 rad/s lost the grasp (finger 1) at 86°/28°/−28°",
    ("VVx", "RZ"): "VVV's R_Z with two fingers instead of three",
    ("VVx", "RY"): "coupled with T_X (the ball rolls along the rollers)",
    ("PPx", "RX"): "the pivots' turn, undone by the transition out of PPx (transitions.py)",
}
