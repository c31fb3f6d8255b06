"""Thread time per tick and per phase, NumPy path against the kernels, alternating in one process.

    .venv/bin/python tools/speed/kernel_ratio.py [ROUNDS]

Each round runs 100 ticks per configuration on each path. The controller's phase clock is
``time.thread_time`` here, so that its phases are this thread's CPU time too.
"""

from __future__ import annotations

import sys
import time
import types

import kernel_swap
import numpy as np
from ticks import runs

from rollerctl.control import controller as controller_module
from rollerctl.control.controller import PHASES
from rollerctl.model import HandModel

TICKS = 100


def measure(loops) -> tuple[float, np.ndarray]:
    """Mean thread time per tick [µs] and per phase [µs] over TICKS ticks of every loop."""
    spent, phases = 0, np.zeros(len(PHASES))
    for _ in range(TICKS):
        for run in loops:
            spent += run.tick()
            phases += [run.loop.controller.phase_us[p] for p in PHASES]
    n = TICKS * len(loops)
    return spent / n / 1e3, phases / n


def main() -> None:
    """Alternate the paths; print the medians and the ratios of each round."""
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    controller_module.time = types.SimpleNamespace(perf_counter=time.thread_time)
    kernel_swap.install()  # compile the kernels (numba), then warm both paths
    loops = runs(HandModel())
    kernel_swap.uninstall()
    got: dict[str, list] = {"numpy": [], "kernels": []}
    for _ in range(rounds):
        for name in got:
            (kernel_swap.install if name == "kernels" else kernel_swap.uninstall)()
            got[name].append(measure(loops))
    for name, rows in got.items():
        tick = np.median([t for t, _ in rows])
        phases = np.median([p for _, p in rows], axis=0)
        parts = ", ".join(f"{p} {v:.0f}" for p, v in zip(PHASES, phases, strict=True))
        print(f"{name:8s} tick {tick:.0f} µs: {parts}, loop {tick - phases.sum():.0f}")
    ratio = np.array([k[0] / n[0] for k, n in zip(got["kernels"], got["numpy"], strict=True)])
    per_phase = np.median(
        [k[1] / n[1] for k, n in zip(got["kernels"], got["numpy"], strict=True)], axis=0
    )
    print(f"kernels / numpy: tick {np.median(ratio):.3f} ({ratio.min():.3f}–{ratio.max():.3f})")
    print("  per phase:", ", ".join(f"{p} {r:.2f}" for p, r in zip(PHASES, per_phase, strict=True)))


if __name__ == "__main__":
    main()
