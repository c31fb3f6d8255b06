"""The benchmark's twin is the controller's own tick with only the solve replaced."""

from __future__ import annotations

import numpy as np
import pytest

from rollerctl.commands.bench import DT, representative_plant, run
from rollerctl.configurations import MODES
from rollerctl.control import Controller, JointState
from rollerctl.control.solvers import QpsolversReference
from rollerctl.model import HandModel


def test_twin_and_backends_see_the_same_states(model: HandModel) -> None:
    """Every timed loop keeps the same object estimate over the benchmark's closed loop."""
    out = run(model, ticks_per_mode=15, with_pink=False)
    assert len(out["qpsolvers_tick"]) == len(out["daqp_tick"]) == 15 * len(MODES)
    assert max(out["pose_gap_m"]) < 1e-9


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("backend", ["daqp", "proxsuite"])
def test_every_backend_commands_what_the_reference_does(
    model: HandModel, mode: str, backend: str
) -> None:
    """Each hot-path backend commands the qpsolvers rates (to the solver tolerance), warm."""
    from dataclasses import replace

    from rollerctl.control import DEFAULT_SETTINGS

    ctl = Controller(model, mode, settings=replace(DEFAULT_SETTINGS, solver_backend=backend))
    base = Controller(model, mode, solver=QpsolversReference("proxqp", 1e-9))
    plant, target, types = representative_plant(model, mode)
    q_dot = np.zeros(9)
    for _ in range(20):
        js = JointState(plant.theta_rad.copy(), q_dot)
        cmd, diag = ctl.step(js, target, DT, DT)
        cmd_ref, diag_ref = base.step(js, target, DT, DT)
        assert diag.status == diag_ref.status == "solved"
        assert np.allclose(cmd.velocity_rad_s, cmd_ref.velocity_rad_s, atol=1e-4, rtol=1e-4)
        assert np.allclose(diag.twist, diag_ref.twist, atol=1e-5)
        q_dot = cmd.velocity_rad_s
        plant.step(q_dot, DT, types)
