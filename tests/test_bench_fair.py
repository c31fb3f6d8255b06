"""The benchmark's naive path is the controller's own tick with only the solve replaced."""

from __future__ import annotations

import numpy as np
import pytest

from rollerctl.bench import DT, representative_plant, run
from rollerctl.configurations import MODES
from rollerctl.controller import Controller, JointState, ReferenceController
from rollerctl.model import HandModel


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
    ctl = Controller(model, mode)
    base = ReferenceController(model, mode)
    plant, target, types = representative_plant(model, mode)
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
