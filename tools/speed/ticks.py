"""The bench's closed loops, one ``ControlLoop`` (default backend) per configuration.

Shared by the instruction counts (``callgrind_phases.py``) and the same-process ratios
(``kernel_ratio.py``): the loops of ``rollerctl bench`` on a kinematic plant, a fake clock.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from rollerctl.services.control_loop import ControlLoop

from rollerctl.commands.bench import DT, _FakeClock, representative_plant
from rollerctl.configurations import MODES
from rollerctl.control import Controller
from rollerctl.messages import JointState
from rollerctl.model import HandModel
from rollerctl.params import JOINT_NAMES


class Run:
    """One configuration's loop, plant and motion, ticked one period at a time."""

    def __init__(self, model: HandModel, mode: str) -> None:
        """A loop in ``mode`` at the configuration's nominal grasp."""
        self.clock = _FakeClock()
        self.loop = ControlLoop(Controller(model, mode), DT, clock=self.clock)
        self.loop.set_mode(mode)
        self.plant, self.target, self.types = representative_plant(model, mode)
        self.q_dot = np.zeros(9)

    def tick(self, around: Callable[[Callable[[], object]], object] | None = None) -> int:
        """One tick (``around`` wraps the loop's tick); returns its thread time [ns]."""
        self.clock.now_s += DT
        state = JointState(
            name=list(JOINT_NAMES),
            position=self.plant.theta_rad.tolist(),
            velocity=self.q_dot.tolist(),
            effort=[0.0] * 9,
            stamp=self.clock.now_s,
        )

        def call() -> object:
            now = self.clock.now_s
            return self.loop.tick(state, now, self.target.twist, now)

        t0 = time.thread_time_ns()
        out = call() if around is None else around(call)
        spent = time.thread_time_ns() - t0
        self.q_dot = np.array(out.command.velocity)
        self.plant.step(self.q_dot, DT, self.types)
        return spent


def runs(model: HandModel, warm: int = 20) -> list[Run]:
    """Every configuration's run, warmed up by ``warm`` ticks."""
    out = [Run(model, mode) for mode in MODES]
    for run in out:
        for _ in range(warm):
            run.tick()
    return out
