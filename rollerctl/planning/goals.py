"""What a user asks for: an orientation and/or a centre position of the object, or a face up.

A goal resolves, against the object's current pose and its shape, to the rotation matrix
the planner aims at (:func:`target_rotation_G`) and, if it has one, the centre position
(:func:`target_position_G`). Orientations are quaternions x-y-z-w (REP 103), in the palm
frame G or relative to the current orientation (a rotation in G applied to it); positions
are in G, or an offset in G from the current centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin

from rollerctl.contact import ObjectShape
from rollerctl.exceptions import UnsupportedGoal

__all__ = [
    "DEFAULT_POSITION_TOLERANCE_M",
    "DEFAULT_TOLERANCE_RAD",
    "FaceUpGoal",
    "Goal",
    "OrientationGoal",
    "target_position_G",
    "target_rotation_G",
]

#: Default tolerance [rad] of a goal's orientation (on the estimate).
DEFAULT_TOLERANCE_RAD = math.radians(0.5)
#: Default tolerance [m] of a goal's centre position (on the estimate).
DEFAULT_POSITION_TOLERANCE_M = 1e-3


@dataclass(frozen=True)
class OrientationGoal:
    """Bring the object to an orientation, and its centre to a position if one is given.

    Attributes:
        orientation_xyzw: unit quaternion x-y-z-w; None: keep the orientation.
        frame: ``"palm"``: the orientation and position in G; ``"relative"``: a rotation in
            G applied to the orientation the goal starts from, and an offset [m] in G from
            its centre.
        tolerance_rad: largest angle [rad] to the target at which the goal is reached.
        final_configuration: the configuration to end in (default: the one it starts in).
        position_G: the centre [m] (G), or its offset; None: the centre is not a goal.
        position_tolerance_m: largest distance [m] to the target centre when reached.
    """

    orientation_xyzw: tuple[float, float, float, float] | None
    frame: Literal["palm", "relative"] = "palm"
    tolerance_rad: float = DEFAULT_TOLERANCE_RAD
    final_configuration: str | None = None
    position_G: tuple[float, float, float] | None = None
    position_tolerance_m: float = DEFAULT_POSITION_TOLERANCE_M

    @classmethod
    def rotate(cls, axis_G: np.ndarray, angle_rad: float, **kwargs) -> OrientationGoal:
        """A relative goal: turn by ``angle_rad`` about the unit vector ``axis_G``."""
        q = pin.Quaternion(pin.exp3(np.asarray(axis_G, dtype=float) * angle_rad))
        return cls((q.x, q.y, q.z, q.w), frame="relative", **kwargs)

    @property
    def rotation(self) -> np.ndarray | None:
        """The goal's rotation matrix (in G, or the relative rotation); None: none asked."""
        if self.orientation_xyzw is None:
            return None
        x, y, z, w = self.orientation_xyzw
        return pin.Quaternion(w, x, y, z).normalized().matrix()


@dataclass(frozen=True)
class FaceUpGoal:
    """Bring face ``face`` of a polyhedral object (a die) up, along +Z of G.

    Attributes:
        face: the face's index in the shape's ``face_normals_O`` (outward normals in the
            object frame).
        up_G: the direction the face's normal is brought to, in G.
        tolerance_rad: largest angle [rad] between the normal and ``up_G`` when reached.
        final_configuration: the configuration to end in (default: the one it starts in).
    """

    face: int
    up_G: tuple[float, float, float] = (0.0, 0.0, 1.0)
    tolerance_rad: float = DEFAULT_TOLERANCE_RAD
    final_configuration: str | None = None


Goal = OrientationGoal | FaceUpGoal


def target_rotation_G(goal: Goal, rotation_G: np.ndarray, shape: ObjectShape) -> np.ndarray:
    """The object orientation in G that reaches ``goal`` from ``rotation_G``.

    A face-up goal takes the smallest rotation that brings the face's normal up (any turn
    about ``up_G`` after it reaches the goal too).

    Raises:
        UnsupportedGoal: a face-up goal for a shape without faces (a sphere).
    """
    if isinstance(goal, OrientationGoal):
        rotation = goal.rotation
        if rotation is None:
            return np.array(rotation_G)
        return rotation @ rotation_G if goal.frame == "relative" else rotation
    normals = getattr(shape, "face_normals_O", None)
    if normals is None:
        raise UnsupportedGoal(f"face {goal.face} up: a {type(shape).__name__} has no faces")
    if not 0 <= goal.face < len(normals):
        raise UnsupportedGoal(f"face {goal.face} up: the shape has faces 0 to {len(normals) - 1}")
    n_G = rotation_G @ np.asarray(normals[goal.face], dtype=float)
    up = np.asarray(goal.up_G, dtype=float)
    n_G, up = n_G / np.linalg.norm(n_G), up / np.linalg.norm(up)
    axis = np.cross(n_G, up)
    angle = math.atan2(float(np.linalg.norm(axis)), float(n_G @ up))
    if np.linalg.norm(axis) < 1e-12:  # already up, or exactly down: any horizontal axis
        axis = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    return pin.exp3(axis / np.linalg.norm(axis) * angle) @ rotation_G


def target_position_G(goal: Goal, position_G: np.ndarray) -> np.ndarray | None:
    """The centre [m] (G) that reaches ``goal`` from ``position_G``; None: not a goal."""
    if not isinstance(goal, OrientationGoal) or goal.position_G is None:
        return None
    target = np.asarray(goal.position_G, dtype=float)
    return target + position_G if goal.frame == "relative" else target
