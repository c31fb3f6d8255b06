"""The benchmark's naive path is the controller's own tick with only the solve replaced."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rollerctl.bench import DEFAULT_PLANT_TYPES, DT, MOTIONS, PLANT_TYPES, run
from rollerctl.configurations import MODES, nominal_grasp
from rollerctl.contact import Sphere
from rollerctl.controller import Controller, JointState, ReferenceController, Target
from rollerctl.model import HandModel
from rollerctl.odometry import KinematicPlant
from rollerctl.params import NOMINAL_SPHERE


@pytest.fixture(scope="module")
def model() -> HandModel:
    return HandModel()


def test_baseline_controller_sees_the_same_states(model: HandModel) -> None:
    """Both timed controllers keep the same object estimate over the benchmark's loop."""
    out = run(model, ticks_per_mode=15, with_pink=False)
    assert len(out["qpsolvers"]) == len(out["tick"]) == 15 * len(MODES)
    assert max(out["pose_gap_m"]) < 1e-12


@pytest.mark.parametrize("mode", MODES)
def test_reference_controller_commands_what_the_workspace_does(model: HandModel, mode: str) -> None:
    """The qpsolvers tick commands the hot path's rates (to the solver tolerance)."""
    g = nominal_grasp(mode, NOMINAL_SPHERE.radius, model)
    ctl = Controller(model, mode)
    base = ReferenceController(model, mode)
    plant = KinematicPlant(
        model, Sphere(NOMINAL_SPHERE.radius), g.q, pin.SE3(np.eye(3), g.object_position_G)
    )
    types = PLANT_TYPES.get(mode, DEFAULT_PLANT_TYPES)
    target = Target(MOTIONS[mode], mode)
    q_dot = np.zeros(9)
    for _ in range(20):
        js = JointState(plant.theta_rad.copy(), q_dot)
        cmd, diag = ctl.step(js, target, DT)
        cmd_ref, diag_ref = base.step(js, target, DT)
        assert diag.status == diag_ref.status == "solved"
        assert np.allclose(cmd.velocity_rad_s, cmd_ref.velocity_rad_s, atol=1e-3, rtol=1e-3)
        assert np.allclose(diag.twist, diag_ref.twist, atol=1e-4)
        q_dot = cmd.velocity_rad_s
        plant.step(q_dot, DT, types)
