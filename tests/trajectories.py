"""Recorded closed loops (kinematic plant and lockstep PyBullet), the controller's regression guard.

``python tests/trajectories.py`` re-records ``tests/data/trajectories.npz``; do so only for
a change that is meant to change what the controller does, and say so in the commit.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from rollerctl.configurations import MODES, coupling_weights, nominal_grasp
from rollerctl.contact import Sphere
from rollerctl.control import DEFAULT_SETTINGS, Controller, JointState, Target
from rollerctl.grasp import ContactType
from rollerctl.kinematic_plant import RIGID_SETTINGS, KinematicPlant
from rollerctl.model import HandModel

DATA = Path(__file__).parent / "data" / "trajectories.npz"
#: The recorded figures were made with this backend; the same one replays them.
SETTINGS = replace(DEFAULT_SETTINGS, solver_backend="proxsuite")
#: ... on the kinematic plant, whose contacts are rigid.
KINEMATIC_SETTINGS = replace(RIGID_SETTINGS, solver_backend="proxsuite")
EVERY = 10  # one recorded row per EVERY ticks
MOTIONS = {
    "HHx": np.array([0.002, 0.0, 0.003, 0.0, 0.0, 0.0]),
    "VVx": np.array([0.0, 0.005, 0.0, 0.0, 0.0, 0.5]),
    "PPx": np.array([0.0, 0.0, 0.0, 0.5, 0.0, 0.0]),
    "VVH": np.array([0.0, 0.005, 0.004, 0.0, 0.0, 0.0]),
    "VVV": np.array([0.0, 0.004, 0.0, 0.0, 0.0, 1.0]),
    "HHH": np.array([0.0, 0.0, -0.002, 0.0, 0.0, 0.0]),
}
SEQUENCE = ("HHx", "VVV", "VVx", "PPx", "HHx", "HHH", "VVV", "VVH")
PLANT_TYPES = {"VVH": {1: ContactType.POINT, 2: ContactType.POINT, 3: ContactType.POINT}}
SOFT = {1: ContactType.SOFT, 2: ContactType.SOFT}
DT = 0.002
R = 0.03


def _row(cmd, diag, ctl, extra) -> np.ndarray:
    pose = ctl.object_pose_G
    return np.concatenate(
        (cmd.position_rad, cmd.velocity_rad_s, cmd.effort, diag.twist, pose.translation, extra)
    )


def kinematic(model: HandModel, mode: str) -> np.ndarray:
    """300 ticks of a Table II motion and back, the controller on a kinematic plant."""
    g = nominal_grasp(mode, R, model)
    ctl = Controller(model, mode, settings=KINEMATIC_SETTINGS)
    plant = KinematicPlant(model, Sphere(R), g.q, pin.SE3(np.eye(3), g.object_position_G))
    q_dot = np.zeros(9)
    rows = []
    for k in range(300):
        nu = MOTIONS[mode] * (1 if k < 150 else -1)
        target = Target(nu, mode, coupling_weights(mode, nu))
        cmd, diag = ctl.step(JointState(plant.theta_rad.copy(), q_dot), target, DT, DT)
        q_dot = cmd.velocity_rad_s
        plant.step(q_dot, DT, PLANT_TYPES.get(mode, SOFT))
        rows.append(_row(cmd, diag, ctl, ctl.object_pose_G.rotation.ravel()))
    return np.array(rows)


def transitions(model: HandModel) -> np.ndarray:
    """Eight transitions in a row from VVV, 400 ticks each, on a kinematic plant."""
    g = nominal_grasp("VVV", R, model)
    ctl = Controller(model, "VVV", settings=KINEMATIC_SETTINGS)
    plant = KinematicPlant(model, Sphere(R), g.q, pin.SE3(np.eye(3), g.object_position_G))
    q_dot = np.zeros(9)
    rows = []
    for goal in SEQUENCE:
        for _ in range(400):
            types = dict.fromkeys(ctl.contact_fingers(), ContactType.SOFT)
            js = JointState(plant.theta_rad.copy(), q_dot)
            cmd, diag = ctl.step(js, Target(np.zeros(6), goal), DT, DT)
            q_dot = cmd.velocity_rad_s
            plant.step(q_dot, DT, types)
            rows.append(_row(cmd, diag, ctl, [diag.progress]))
    return np.array(rows)


def lockstep(mode: str, twist: np.ndarray) -> np.ndarray:
    """0.4 s of a motion in PyBullet, lockstep: ground truth, estimate, the QP's twist."""
    from rollerctl.sim.lockstep import Lockstep

    loop = Lockstep(mode)
    ctl = loop.controller
    loop.loop.controller = Controller(ctl.model, mode, shape=ctl.shape, settings=SETTINGS)
    tr = loop.run(twist, 0.4)
    return np.hstack((np.array(tr.position_G), np.array(tr.estimate_G), np.array(tr.twist_qp)))


LOCKSTEP = {
    "VVV": np.array([0, 0, 0, 0, 0, 0.5]),
    "HHx": np.array([0.01, 0, 0, 0, 0, 0]),
    "PPx": np.array([0, 0, 0, 0.5, 0, 0]),
}


def record(model: HandModel) -> dict[str, np.ndarray]:
    """Every recorded run, one row per EVERY ticks."""
    out = {f"kin_{m}": kinematic(model, m) for m in MODES}
    out["transitions"] = transitions(model)
    out |= {f"lock_{m}": lockstep(m, t) for m, t in LOCKSTEP.items()}
    return {k: v[::EVERY] for k, v in out.items()}


if __name__ == "__main__":
    np.savez_compressed(DATA, **record(HandModel()))
    print(f"wrote {DATA}")
