"""Pinocchio model of the hand: joint index maps, roller placements and Jacobians.

The controller works with a 9-vector of joint angles ``theta`` in :data:`JOINT_NAMES` order
(the roller angle is a plain angle here); Pinocchio stores each continuous roller joint as
(cos, sin) in its configuration ``q`` (nq = 12) and one velocity (nv = 9). The velocity
order of Pinocchio equals :data:`JOINT_NAMES`, which :class:`HandModel` checks at load.

Frame G, the palm, is Pinocchio's world frame (the hand has a fixed base).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from rollerctl.params import FINGERS, HAND, JOINT_KINDS, JOINT_NAMES, HandParams, joint_name
from rollerctl.urdf import URDF_PATH

__all__ = [
    "N_JOINTS",
    "PIVOT_IDX",
    "PROXIMAL_IDX",
    "ROLLER_IDX",
    "FingerIndices",
    "HandModel",
    "RollerKinematics",
    "index_of",
]

N_JOINTS = len(JOINT_NAMES)


@dataclass(frozen=True)
class FingerIndices:
    """Indices of one finger's joints in the 9-vectors (theta, theta_dot) and in Pinocchio's q."""

    proximal: int
    pivot: int
    roller: int
    q_proximal: int
    q_pivot: int
    q_roller_cos: int  # the roller's (cos, sin) pair starts here in Pinocchio's q


def index_of(name: str) -> int:
    """Index of a joint in the 9-vectors ``theta`` / ``theta_dot`` (JOINT_NAMES order)."""
    return JOINT_NAMES.index(name)


PROXIMAL_IDX = np.array([index_of(joint_name("proximal", i)) for i in FINGERS])
PIVOT_IDX = np.array([index_of(joint_name("pivot", i)) for i in FINGERS])
ROLLER_IDX = np.array([index_of(joint_name("roller", i)) for i in FINGERS])


@dataclass(frozen=True)
class RollerKinematics:
    """The roller frames C_1..C_3 in G at one joint configuration (rows in FINGERS order)."""

    centres_G: np.ndarray  # (3, 3) [m]
    axes_G: np.ndarray  # (3, 3) roller axes Z_C, unit
    jacobians: np.ndarray  # (3, 6, 9) LOCAL_WORLD_ALIGNED: [v_C; ω] in G per joint rate

    def rows(self, fingers: tuple[int, ...]) -> RollerKinematics:
        """The same for a subset of fingers (rows in the order given)."""
        if fingers == FINGERS:
            return self
        k = [i - 1 for i in fingers]
        return RollerKinematics(self.centres_G[k], self.axes_G[k], self.jacobians[k])


class HandModel:
    """The hand's kinematics, loaded from the URDF, plus the parameters it was built from.

    Usage: ``model.update(theta)`` once per configuration, then query placements and
    Jacobians of the roller frames (they read the data that ``update`` filled).
    """

    def __init__(self, urdf_path: Path | str = URDF_PATH, params: HandParams = HAND) -> None:
        self.params = params
        self.urdf_path = Path(urdf_path)
        self.model: pin.Model = pin.buildModelFromUrdf(str(self.urdf_path))
        self.data: pin.Data = self.model.createData()
        names = [self.model.names[j] for j in range(1, self.model.njoints)]
        if tuple(names) != JOINT_NAMES:
            raise ValueError(f"URDF joint order {names} differs from JOINT_NAMES {JOINT_NAMES}")
        self.fingers: dict[int, FingerIndices] = {}
        for i in FINGERS:
            jid = {k: self.model.getJointId(joint_name(k, i)) for k in JOINT_KINDS}
            self.fingers[i] = FingerIndices(
                proximal=self.model.joints[jid["proximal"]].idx_v,
                pivot=self.model.joints[jid["pivot"]].idx_v,
                roller=self.model.joints[jid["roller"]].idx_v,
                q_proximal=self.model.joints[jid["proximal"]].idx_q,
                q_pivot=self.model.joints[jid["pivot"]].idx_q,
                q_roller_cos=self.model.joints[jid["roller"]].idx_q,
            )
        self.roller_frame = {i: self.model.getFrameId(f"link_C{i}") for i in FINGERS}
        #: The same frame ids in FINGERS order (a per-tick loop reads them).
        self.roller_frames: tuple[int, ...] = tuple(self.roller_frame[i] for i in FINGERS)
        self.link_frame = {
            (k, i): self.model.getFrameId(f"link_{k}{i}") for i in FINGERS for k in ("A", "B")
        }
        self.lower_rad = np.array(
            [self.model.lowerPositionLimit[self._q_index(n)] for n in JOINT_NAMES]
        )
        self.upper_rad = np.array(
            [self.model.upperPositionLimit[self._q_index(n)] for n in JOINT_NAMES]
        )
        self.lower_rad[ROLLER_IDX] = -np.inf
        self.upper_rad[ROLLER_IDX] = np.inf
        self.velocity_limit_rad_s = np.array(self.model.velocityLimit)
        self.effort_limit = np.array(self.model.effortLimit)
        self._q = pin.neutral(self.model)
        self._q_list: list[float] = self._q.tolist()
        self._finger_list = list(self.fingers.values())
        self._J = np.zeros((6, self.model.nv))

    def _q_index(self, name: str) -> int:
        return self.model.joints[self.model.getJointId(name)].idx_q

    def to_pinocchio(self, theta: np.ndarray) -> np.ndarray:
        """Pinocchio configuration q (12) from the 9 joint angles [rad]."""
        # Plain floats and one array (a per-tick call: numpy scalar indexing and np.cos on
        # scalars cost about a microsecond each; math.cos/sin give the same values).
        th = np.asarray(theta, dtype=float).tolist()
        q = self._q_list.copy()
        for f in self._finger_list:
            q[f.q_proximal] = th[f.proximal]
            q[f.q_pivot] = th[f.pivot]
            angle = th[f.roller]
            q[f.q_roller_cos] = math.cos(angle)
            q[f.q_roller_cos + 1] = math.sin(angle)
        return np.array(q)

    def update(self, theta: np.ndarray) -> None:
        """Compute placements and joint Jacobians for the joint angles ``theta`` [rad]."""
        q = self.to_pinocchio(theta)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def roller_placement(self, finger: int) -> pin.SE3:
        """Placement of roller frame C_i in G (after :meth:`update`)."""
        return self.data.oMf[self.roller_frame[finger]]

    def link_placement(self, kind: str, finger: int) -> pin.SE3:
        """Placement of link frame A_i or B_i (``kind`` "A" or "B") in G."""
        return self.data.oMf[self.link_frame[(kind, finger)]]

    def roller_jacobian(self, finger: int) -> np.ndarray:
        """Jacobian (6×9) of roller frame C_i, LOCAL_WORLD_ALIGNED: [v_C; omega] in G."""
        return pin.getFrameJacobian(
            self.model, self.data, self.roller_frame[finger], pin.LOCAL_WORLD_ALIGNED
        )

    def roller_kinematics(self) -> RollerKinematics:
        """Placements and Jacobians of the three roller frames (after :meth:`update`)."""
        placements = np.array([self.data.oMf[f].homogeneous for f in self.roller_frames])
        jacobians = np.array(
            [
                pin.getFrameJacobian(self.model, self.data, f, pin.LOCAL_WORLD_ALIGNED)
                for f in self.roller_frames
            ]
        )
        return RollerKinematics(placements[:, :3, 3], placements[:, :3, 2], jacobians)

    def clip_to_limits(self, theta: np.ndarray) -> np.ndarray:
        """Joint angles clipped to the URDF position limits (rollers unbounded)."""
        return np.clip(theta, self.lower_rad, self.upper_rad)
