"""Bounds on x = (θ̇, ν): one limit per file, intersected into the QP's box."""

from rollerctl.control.limits.base import Box, Limit
from rollerctl.control.limits.joint_box import JointBox
from rollerctl.control.limits.twist_bound import NU_BOUND, TwistBound

__all__ = ["NU_BOUND", "Box", "JointBox", "Limit", "TwistBound"]
