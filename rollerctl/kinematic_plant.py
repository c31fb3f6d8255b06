"""A kinematic stand-in for the hand and its object (no physics), for tests and benchmarks."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pinocchio as pin

from rollerctl.contact import Contact, ObjectShape, contacts
from rollerctl.control.settings import DEFAULT_SETTINGS
from rollerctl.grasp import ContactType, build_grasp
from rollerctl.model import HandModel
from rollerctl.odometry import integrate_pose, twist_from_joint_rates
from rollerctl.params import FINGERS

__all__ = ["RIGID_SETTINGS", "KinematicPlant"]

#: The controller's settings for this plant: its contacts are rigid (no compression for
#: the contact fit to expect).
RIGID_SETTINGS = replace(DEFAULT_SETTINGS, contact_stiffness_n_m=math.inf)


class KinematicPlant:
    """A kinematic stand-in for the hand and object (no physics), for tests and benchmarks.

    Joint angles integrate the commanded rates; the object moves by the least-squares twist
    of the no-slip rows of the given contacts, built by :mod:`rollerctl.grasp` (a code path
    independent of the controller's own row assembly).
    """

    def __init__(
        self,
        model: HandModel,
        shape: ObjectShape,
        theta_rad: np.ndarray,
        object_pose_G: pin.SE3,
    ) -> None:
        self.model = model
        self.shape = shape
        self.theta_rad = np.array(theta_rad, dtype=float)
        self.object_pose_G = pin.SE3(object_pose_G)

    def contacts(self, fingers: tuple[int, ...] = FINGERS) -> dict[int, Contact]:
        """Contacts of the given fingers at the current state."""
        return contacts(self.model, self.theta_rad, self.shape, self.object_pose_G, fingers)

    def step(
        self,
        theta_dot: np.ndarray,
        dt: float,
        types: dict[int, ContactType],
    ) -> np.ndarray:
        """Advance by ``dt`` under joint rates ``theta_dot``; returns the object twist."""
        cs = self.contacts(tuple(types))
        gm = build_grasp(self.model, cs, types, self.object_pose_G.translation)
        nu = twist_from_joint_rates([(gm.J_h, gm.G_T)], theta_dot)
        self.theta_rad = self.theta_rad + np.asarray(theta_dot) * dt
        self.object_pose_G = integrate_pose(self.object_pose_G, nu, dt)
        return nu
