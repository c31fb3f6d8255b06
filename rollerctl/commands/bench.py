"""``rollerctl bench [--json]``: the controller tick per solver backend, against qpsolvers and pink.

Representative states: for every configuration, the controller drives a kinematic plant
(:class:`rollerctl.kinematic_plant.KinematicPlant`) through one of its Table II motions.
Every tick, on the same measured joint state (a ``state/joints`` message), one
:class:`rollerctl.services.control_loop.ControlLoop` per backend runs the whole tick the controller
service runs (state validation, estimate, context, assembly, solve, command, message): the
default backend, the other backend, and the reference twin whose only difference is the solve
(``qpsolvers.solve_qp``, a new problem each tick); then pink's ``solve_ik`` with three frame
tasks on the same URDF. The loops run on a fake clock, one period per tick.
"""

from __future__ import annotations

import gc
import json
import sys
import time
from dataclasses import replace

import numpy as np
import pinocchio as pin

from rollerctl.arguments import Parser, positive_int
from rollerctl.configurations import MODES, nominal_grasp
from rollerctl.contact import Sphere
from rollerctl.control import DEFAULT_SETTINGS, Controller, Target
from rollerctl.control.controller import PHASES
from rollerctl.control.solvers import QpsolversReference
from rollerctl.exceptions import MissingOptionalDependency
from rollerctl.grasp import ContactType
from rollerctl.kinematic_plant import KinematicPlant
from rollerctl.messages import JointState
from rollerctl.model import HandModel
from rollerctl.params import FINGERS, JOINT_NAMES, NOMINAL_SPHERE
from rollerctl.services.control_loop import ControlLoop

__all__ = [
    "BACKENDS",
    "DEFAULT_PLANT_TYPES",
    "DT",
    "MOTIONS",
    "PLANT_TYPES",
    "benchmark",
    "main",
    "render",
    "representative_plant",
    "run",
]

DT = 0.001
#: One representative motion per configuration (ν of the centre in G).
MOTIONS: dict[str, np.ndarray] = {
    "HHx": np.array([0.002, 0.0, 0.0, 0.0, 0.0, 0.0]),
    "VVx": np.array([0.0, 0.005, 0.0, 0.0, 0.0, 0.5]),
    "PPx": np.array([0.0, 0.0, 0.0, 0.5, 0.0, 0.0]),
    "VVH": np.array([0.0, 0.005, 0.0, 0.0, 0.0, 0.0]),
    "VVV": np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
    "HHH": np.array([0.0, 0.0, -0.002, 0.0, 0.0, 0.0]),
}
PLANT_TYPES = {
    "VVH": {1: ContactType.POINT, 2: ContactType.POINT, 3: ContactType.POINT},
}
DEFAULT_PLANT_TYPES = {1: ContactType.SOFT, 2: ContactType.SOFT}
BACKENDS = ("daqp", "proxsuite")


def representative_plant(model: HandModel, mode: str) -> tuple[KinematicPlant, Target, dict]:
    """A configuration's benchmark state: plant at the nominal grasp, motion, plant contacts."""
    g = nominal_grasp(mode, NOMINAL_SPHERE.radius, model)
    plant = KinematicPlant(
        model, Sphere(NOMINAL_SPHERE.radius), g.q, pin.SE3(np.eye(3), g.object_position_G)
    )
    return plant, Target(MOTIONS[mode], mode), PLANT_TYPES.get(mode, DEFAULT_PLANT_TYPES)


def _percentiles(samples_us: list[float]) -> dict[str, float]:
    a = np.asarray(samples_us)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99))}


def _pink_setup(model: HandModel):
    try:
        import pink
        from pink.tasks import FrameTask
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingOptionalDependency(
            "pink_us needs pin-pink: pip install pin-pink (benchmark-only extra)"
        ) from exc
    pmodel = model.model
    tasks = [FrameTask(f"link_C{i}", position_cost=1.0, orientation_cost=0.1) for i in FINGERS]
    config = pink.Configuration(pmodel, pmodel.createData(), pin.neutral(pmodel))
    return pink, config, tasks


def _pink_tick(pink, config, tasks, q: np.ndarray) -> None:
    """What a pink-based controller does per tick: kinematics, targets, solve_ik, integrate."""
    config.update(q)
    for task in tasks:
        target = config.get_transform_frame_to_world(task.frame).copy()
        target.translation[2] += 0.001
        task.set_target(target)
    velocity = pink.solve_ik(config, tasks, DT, solver="proxqp")
    config.integrate_inplace(velocity, DT)


class _FakeClock:
    """Monotonic time that advances one period per tick."""

    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def _loops(model: HandModel, mode: str, clock: _FakeClock) -> dict[str, ControlLoop]:
    """One loop per backend plus the qpsolvers twin, each with its own controller."""
    out = {}
    for name in BACKENDS:
        ctl = Controller(model, mode, settings=replace(DEFAULT_SETTINGS, solver_backend=name))
        out[name] = ControlLoop(ctl, DT, clock=clock)
    twin = Controller(model, mode, solver=QpsolversReference("proxqp", DEFAULT_SETTINGS.eps_abs))
    out["qpsolvers"] = ControlLoop(twin, DT, clock=clock)
    for loop in out.values():
        loop.set_mode(mode)
    return out


def run(model: HandModel, ticks_per_mode: int, with_pink: bool = True) -> dict[str, list]:
    """Closed loop per configuration; each tick timed on every path, interleaved.

    The paths run on the same state in the same tick, so that they see the same cache
    conditions. ``pose_gap_m`` records the largest distance between the default backend's
    and the qpsolvers twin's object estimates (they must agree: the twin times the same tick).
    """
    default = DEFAULT_SETTINGS.solver_backend
    out: dict[str, list] = {f"{b}_tick": [] for b in (*BACKENDS, "qpsolvers")}
    out |= {f"{b}_solver": [] for b in BACKENDS}
    out |= {"pink": [], "pose_gap_m": []} | {f"phase_{p}": [] for p in PHASES}
    pink_parts = _pink_setup(model) if with_pink else None
    for mode in MODES:
        clock = _FakeClock()
        loops = _loops(model, mode, clock)
        plant, target, types = representative_plant(model, mode)
        q_dot = np.zeros(9)
        for k in range(ticks_per_mode + 20):
            clock.now_s += DT
            state = JointState(
                name=list(JOINT_NAMES),
                position=plant.theta_rad.tolist(),
                velocity=q_dot.tolist(),
                effort=[0.0] * 9,
                stamp=clock.now_s,
            )
            timed = {}
            for name, loop in loops.items():
                t0 = time.perf_counter()
                result = loop.tick(state, clock.now_s, target.twist, clock.now_s)
                timed[name] = ((time.perf_counter() - t0) * 1e6, result)
            t0 = time.perf_counter()
            if pink_parts is not None:
                _pink_tick(*pink_parts, model.to_pinocchio(plant.theta_rad))
            pink_us = (time.perf_counter() - t0) * 1e6
            if k >= 20:  # skip the first ticks (allocation, first init)
                for name, (us, result) in timed.items():
                    out[f"{name}_tick"].append(us)
                    if name in BACKENDS:
                        out[f"{name}_solver"].append(result.diagnostics.solve_time_us)
                for p in PHASES:
                    out[f"phase_{p}"].append(loops[default].controller.phase_us[p])
                a = loops[default].controller.object_pose_G.translation
                b = loops["qpsolvers"].controller.object_pose_G.translation
                out["pose_gap_m"].append(float(np.abs(a - b).max()))
                if pink_parts is not None:
                    out["pink"].append(pink_us)
            q_dot = np.array(timed[default][1].command.velocity)
            plant.step(q_dot, DT, types)
    return out


def benchmark(ticks: int = 2400, with_pink: bool = True) -> dict:
    """Run every part of the benchmark; returns the JSON-ready result."""
    model = HandModel()
    per_mode = max(1, -(-ticks // len(MODES)))
    gc_was = gc.isenabled()
    gc.disable()
    try:
        t = run(model, per_mode, with_pink)
    finally:
        if gc_was:
            gc.enable()
    default = DEFAULT_SETTINGS.solver_backend
    per_backend = {
        b: {"tick_us": _percentiles(t[f"{b}_tick"]), "solver_us": _percentiles(t[f"{b}_solver"])}
        for b in BACKENDS
    }
    return {
        "solver_backend": default,
        "tick_us": per_backend[default]["tick_us"],
        "solver_us": per_backend[default]["solver_us"],
        "per_backend": per_backend,
        "baseline_qpsolvers_tick_us": _percentiles(t["qpsolvers_tick"]),
        "pink_us": _percentiles(t["pink"]) if t["pink"] else None,
        "phases_us": {p: _percentiles(t[f"phase_{p}"]) for p in PHASES},
        "pose_gap_m": max(t["pose_gap_m"]),
        "ticks": len(t[f"{default}_tick"]),
    }


def render(result: dict) -> str:
    """Plain-text tables: every path, where the default tick's time goes, the ratios."""
    t = result["tick_us"]
    b = result["baseline_qpsolvers_tick_us"]
    p = result["pink_us"]
    lines = [
        f"rollerctl bench: {result['ticks']} ticks over {', '.join(MODES)} "
        f"(default backend: {result['solver_backend']})",
        f"{'path':<38} {'p50 [µs]':>10} {'p99 [µs]':>10}",
    ]
    for name, fig in result["per_backend"].items():
        tick, solver = fig["tick_us"], fig["solver_us"]
        lines.append(f"{'tick, ' + name:<38} {tick['p50']:>10.1f} {tick['p99']:>10.1f}")
        lines.append(f"{'  of which the solver':<38} {solver['p50']:>10.1f} {solver['p99']:>10.1f}")
    lines.append(f"{'tick via qpsolvers.solve_qp':<38} {b['p50']:>10.1f} {b['p99']:>10.1f}")
    if p:
        lines.append(f"{'pink solve_ik (3 frame tasks)':<38} {p['p50']:>10.1f} {p['p99']:>10.1f}")
    lines += ["", f"where the {result['solver_backend']} tick goes (p50 [µs]):"]
    phases = result["phases_us"]
    inside = sum(v["p50"] for v in phases.values())
    for name, fig in phases.items():
        lines.append(f"  {name:<12} {fig['p50']:>8.1f}")
    lines.append(
        f"  {'loop, msgs':<12} {t['p50'] - inside:>8.1f}  (the rest: validation, messages)"
    )
    lines += [
        "",
        f"qpsolvers / tick  = {b['p50'] / t['p50']:.2f}  (target >= 3)",
    ]
    if p:
        lines.append(f"pink / tick       = {p['p50'] / t['p50']:.2f}  (target >= 2)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``rollerctl bench [--json] [--ticks N] [--no-pink]``."""
    parser = Parser(prog="rollerctl bench", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    parser.add_argument(
        "--ticks",
        type=positive_int,
        default=2400,
        help="ticks (>= 2000 for the note)",
    )
    parser.add_argument("--no-pink", action="store_true", help="skip the pink reference")
    args = parser.parse_args(argv)
    try:
        result = benchmark(args.ticks, with_pink=not args.no_pink)
    except MissingOptionalDependency as exc:
        print(f"rollerctl bench: {exc}", file=sys.stderr)
        return 1
    if args.json:
        json.dump(result, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(render(result))
    return 0
