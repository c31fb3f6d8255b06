"""``rollerctl bench [--json]``: the controller tick against qpsolvers and pink, one process.

Representative states: for every configuration, the controller drives a kinematic plant
(:class:`rollerctl.odometry.KinematicPlant`) through one of its Table II motions. In each
tick, on the same measured joint state, three paths are timed one after the other: the
controller's tick (odometry, contact fit, kinematics, contacts, QP assembly, the
warm-started proxsuite solve, the command); the same tick with only the solve replaced by
``qpsolvers.solve_qp`` (:class:`rollerctl.controller.ReferenceController`, a second
controller fed the same measurements, so that its estimate is the same); and pink's
``solve_ik`` with three frame tasks (the roller frames) on the same URDF with the proxqp
solver, the peer reference. ``solver_us`` is proxsuite's own solve time.
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time

import numpy as np
import pinocchio as pin

from rollerctl.configurations import MODES, nominal_grasp
from rollerctl.contact import Sphere
from rollerctl.controller import (
    Controller,
    JointState,
    ReferenceController,
    Target,
)
from rollerctl.exceptions import MissingOptionalDependency
from rollerctl.grasp import ContactType
from rollerctl.model import HandModel
from rollerctl.odometry import KinematicPlant
from rollerctl.params import FINGERS, NOMINAL_SPHERE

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


def run(model: HandModel, ticks_per_mode: int, with_pink: bool = True) -> dict[str, list[float]]:
    """Closed loop per configuration; each tick timed on the three paths, interleaved.

    The paths run on the same state in the same tick, so that they see the same cache
    conditions: the controller's tick (odometry, contact fit, kinematics, contacts,
    assembly, warm-started solve, command), the same tick through ``qpsolvers.solve_qp``
    (a second controller fed the same measurements), and pink's ``solve_ik`` on the same
    joint angles. ``pose_gap_m`` records the largest distance between the two controllers'
    object estimates (they must agree: the baseline times the same tick).
    """
    out: dict[str, list[float]] = {
        "tick": [],
        "solver": [],
        "qpsolvers": [],
        "pink": [],
        "pose_gap_m": [],
    }
    pink_parts = _pink_setup(model) if with_pink else None
    for mode in MODES:
        ctl = Controller(model, mode)
        base = ReferenceController(model, mode)
        plant, target, types = representative_plant(model, mode)
        q_dot = np.zeros(9)
        for k in range(ticks_per_mode + 20):
            js = JointState(plant.theta_rad.copy(), q_dot)
            t0 = time.perf_counter()
            cmd, diag = ctl.step(js, target, DT)
            t1 = time.perf_counter()
            base.step(js, target, DT)
            t2 = time.perf_counter()
            if pink_parts is not None:
                _pink_tick(*pink_parts, model.to_pinocchio(js.position_rad))
            t3 = time.perf_counter()
            if k >= 20:  # skip the first ticks (allocation, first init)
                out["tick"].append((t1 - t0) * 1e6)
                out["solver"].append(diag.solve_time_us)
                out["qpsolvers"].append((t2 - t1) * 1e6)
                gap = ctl.object_pose_G.translation - base.object_pose_G.translation
                out["pose_gap_m"].append(float(np.abs(gap).max()))
                if pink_parts is not None:
                    out["pink"].append((t3 - t2) * 1e6)
            q_dot = cmd.velocity_rad_s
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
    result = {
        "tick_us": _percentiles(t["tick"]),
        "baseline_qpsolvers_tick_us": _percentiles(t["qpsolvers"]),
        "pink_us": _percentiles(t["pink"]) if t["pink"] else None,
        "solver_us": {"p50": float(np.percentile(t["solver"], 50))},
        "ticks": len(t["tick"]),
    }
    return result


def render(result: dict) -> str:
    """Plain-text table with the target ratios."""
    t = result["tick_us"]
    b = result["baseline_qpsolvers_tick_us"]
    p = result["pink_us"]
    s = result["solver_us"]["p50"]
    lines = [
        f"rollerctl bench: {result['ticks']} ticks over {', '.join(MODES)}",
        f"{'path':<34} {'p50 [µs]':>10} {'p99 [µs]':>10}",
        f"{'tick (proxsuite, warm-started)':<34} {t['p50']:>10.1f} {t['p99']:>10.1f}",
        f"{'tick via qpsolvers.solve_qp':<34} {b['p50']:>10.1f} {b['p99']:>10.1f}",
    ]
    if p:
        lines.append(f"{'pink solve_ik (3 frame tasks)':<34} {p['p50']:>10.1f} {p['p99']:>10.1f}")
    lines.append(f"{'bare solver (proxsuite solve_time)':<34} {s:>10.1f}")
    lines.append("")
    lines.append(f"qpsolvers / tick  = {b['p50'] / t['p50']:.2f}  (target >= 4)")
    if p:
        lines.append(f"pink / tick       = {p['p50'] / t['p50']:.2f}  (target >= 2)")
    lines.append(f"tick / solver     = {t['p50'] / max(s, 1e-9):.2f}  (target <= 4)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``rollerctl bench [--json] [--ticks N] [--no-pink]``."""
    parser = argparse.ArgumentParser(prog="rollerctl bench", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    parser.add_argument("--ticks", type=int, default=2400, help="ticks (>= 2000 for the note)")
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
