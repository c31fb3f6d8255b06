"""What the pure controller takes and gives: measured joints, the user's target, the command."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from rollerctl.contact import ObjectShape, Sphere
from rollerctl.params import JOINT_NAMES, NOMINAL_SPHERE

__all__ = ["Command", "ControllerState", "JointState", "Target"]


@dataclass
class JointState:
    """Measured joint angles, rates and efforts, JOINT_NAMES order (roller: a plain angle)."""

    position_rad: np.ndarray  # (9,)
    velocity_rad_s: np.ndarray  # (9,) over the last period
    #: (9,) measured efforts [N·m] (a proximal's current as torque; 0 where a device does
    #: not measure it); None: not measured at all.
    effort_nm: np.ndarray | None = None


@dataclass
class Target:
    """What the user asks: an object twist (of the centre, in G) and a configuration.

    ``weights`` (6, optional) overrides W per axis; 0 means "don't care" about that axis
    (e.g. let VVH's R_X follow from a commanded T_Z).
    """

    twist: np.ndarray  # (6,) [vx, vy, vz, wx, wy, wz]  [m/s], [rad/s]
    configuration: str = "VVV"
    weights: np.ndarray | None = None


@dataclass
class Command:
    """Joint commands in JOINT_NAMES order (what goes on ``cmd/joints``)."""

    position_rad: np.ndarray  # (9,) position targets
    velocity_rad_s: np.ndarray  # (9,) θ̇
    effort: np.ndarray  # (9,) effort limits [N·m]
    names: tuple[str, ...] = JOINT_NAMES


@dataclass
class ControllerState:
    """What a tick knows: joint angles, object pose estimate, active configuration."""

    theta_rad: np.ndarray  # (9,)
    object_pose_G: pin.SE3
    active: str  # active configuration (the transition's source while one runs)
    shape: ObjectShape = field(default_factory=lambda: Sphere(NOMINAL_SPHERE.radius))
