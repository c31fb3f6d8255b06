"""Instructions per tick, or per phase of the tick, under callgrind.

    valgrind --tool=callgrind --instr-atstart=no --collect-atstart=no \
        .venv/bin/python tools/speed/callgrind_phases.py WHAT N [--kernels]

WHAT: ``tick``; ``pink`` (the bench's pink ``solve_ik`` tick on the same states);
``overhead`` (an empty collected call: about 2,500 instructions); a phase of
``rollerctl.control.controller.PHASES``; or a function as ``module:Qualified.name``.
Collection is on only inside the tick (between the controller's two phase clock reads that
bound the phase; inside the function's calls), toggled through callgrind's client requests
(``libcgctl.so``, built from ``cgctl.c``).
``--kernels`` swaps the prototype kernels in. ``run_callgrind.sh`` prints the count per tick.
"""

from __future__ import annotations

import ctypes
import functools
import importlib
import sys
import time
from pathlib import Path

import kernel_swap
from ticks import runs

from rollerctl.commands import bench
from rollerctl.control import controller as controller_module
from rollerctl.control.controller import PHASES
from rollerctl.model import HandModel

LIB = ctypes.CDLL(str(Path(__file__).with_name("libcgctl.so")))


class PhaseClock:
    """The controller's ``time``: its phase clock reads k and k + 1 bound the collection."""

    def __init__(self, phase: int) -> None:
        """Collect phase ``phase`` (an index into PHASES)."""
        self.phase, self.reads = phase, 0

    @property
    def perf_counter(self):
        """The clock, its reads counted from this step's first."""
        self.reads = 0
        return self._read

    def _read(self) -> float:
        if self.reads == self.phase:
            LIB.cg_on()
        elif self.reads == self.phase + 1:
            LIB.cg_off()
        self.reads += 1
        return time.perf_counter()


def collected(call):
    """Run ``call`` with collection on."""
    LIB.cg_on()
    try:
        return call()
    finally:
        LIB.cg_off()


def collect_inside(spec: str) -> None:
    """Wrap the function ``module:Qualified.name`` so that its calls are collected."""
    module_name, qualname = spec.split(":")
    owner = importlib.import_module(module_name)
    *path, name = qualname.split(".")
    for part in path:
        owner = getattr(owner, part)
    raw = owner.__dict__[name] if isinstance(owner, type) else getattr(owner, name)
    kind = type(raw) if isinstance(raw, (classmethod, staticmethod, property)) else None
    function = raw.fget if kind is property else raw.__func__ if kind else raw

    @functools.wraps(function)
    def wrapped(*args, **kwargs):
        return collected(lambda: function(*args, **kwargs))

    setattr(owner, name, kind(wrapped) if kind else wrapped)


def main() -> None:
    """Warm up uninstrumented, then N ticks per configuration, collected as asked."""
    what, n = sys.argv[1], int(sys.argv[2])
    if "--kernels" in sys.argv:
        kernel_swap.install()
    loops = runs(HandModel())
    around = collected if what == "tick" else None
    if what in PHASES:
        controller_module.time = PhaseClock(PHASES.index(what))
    elif ":" in what:
        collect_inside(what)
    if what == "pink":
        pink_parts = bench._pink_setup(loops[0].loop.controller.model)
    LIB.cg_start()
    for _ in range(n):
        for run in loops:
            run.tick(around)
            if what == "pink":
                q = run.loop.controller.model.to_pinocchio(run.plant.theta_rad)
                collected(lambda q=q: bench._pink_tick(*pink_parts, q))
            if what == "overhead":  # what one toggled call costs: subtract it per call
                collected(lambda: None)


if __name__ == "__main__":
    main()
