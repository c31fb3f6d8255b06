"""``rollerctl goals``: orientation goals in the lockstep simulation, the figures of the planner.

For each sphere radius: the six goals ±90° about X, Y and Z (``--axes``) and ``--n`` seeded
random orientations, each planned from the settled VVV grasp and executed closed loop
(:class:`rollerctl.planning.GoalExecutor` on the controller's estimate, re-planned between
segments) in :class:`rollerctl.sim.lockstep.Lockstep`. Printed: success rate (succeeded and
within the bounds against ground truth), the orientation and centre errors against ground
truth (p50, p95, max), the time to the goal and the planning time, beside the published
gates of Roller Grasper V2 (about 17–24°) and V3 (< 5 mm, about 8°)::

    rollerctl goals --n 20 --radius 0.02 0.03 0.045
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import pinocchio as pin

from rollerctl.contact import Sphere
from rollerctl.params import NOMINAL_SPHERE
from rollerctl.planning import (
    AXES_G,
    ExecutionState,
    GoalExecutor,
    Observation,
    OrientationGoal,
    Planner,
)

__all__ = [
    "BOUND_M",
    "BOUND_RAD",
    "GoalRun",
    "axis_goals",
    "build_parser",
    "execute_in_lockstep",
    "main",
    "random_goals",
    "summary",
]

#: A goal succeeds when the executor says so and ground truth is within these.
BOUND_RAD = math.radians(3.0)
BOUND_M = 3e-3
DEFAULT_RADII_M = (0.020, 0.030, 0.045)


@dataclass(frozen=True)
class GoalRun:
    """One goal executed in the lockstep simulation, judged against ground truth."""

    name: str
    radius_m: float
    state: str  # the executor's final state
    reason: str
    error_deg: float  # ground truth to the goal orientation
    centre_error_mm: float  # ground truth centre, end to start
    time_s: float  # simulated time to the end of the goal
    planning_ms: float  # the longest single plan (first plan and re-plans) [ms]
    segments: int  # segments run
    plan: str  # the first plan

    @property
    def success(self) -> bool:
        """Succeeded, and within the bounds against ground truth."""
        return (
            self.state == ExecutionState.SUCCEEDED.value
            and self.error_deg <= math.degrees(BOUND_RAD)
            and self.centre_error_mm <= BOUND_M * 1e3
        )


def _truth_G(loop) -> pin.SE3:
    o = loop.scene.object_state()
    x, y, z, w = o.orientation_xyzw
    return pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), np.array(o.position_m))


def execute_in_lockstep(
    planner: Planner,
    goal: OrientationGoal,
    name: str = "",
    mass_kg: float = NOMINAL_SPHERE.mass_kg,
    friction: float = NOMINAL_SPHERE.friction,
    limit_s: float = 60.0,
) -> tuple[GoalRun, object]:
    """Execute ``goal`` from a settled VVV grasp in the lockstep simulation.

    The executor is fed the controller's estimate every tick; its twist and configuration
    are the loop's command.

    Returns:
        The run's figures and the :class:`~rollerctl.sim.lockstep.Lockstep` (its final
        state, for inspection).
    """
    from rollerctl.sim.lockstep import Lockstep  # PyBullet: the sim extra

    radius_m = planner.shape.radius_m
    loop = Lockstep("VVV", radius_m=radius_m, mass_kg=mass_kg, friction=friction)
    loop.run(np.zeros(6), 0.1)
    start = _truth_G(loop)
    t0 = loop.scene.time_s
    executor = GoalExecutor(planner, goal)
    out = None
    first_plan = ""
    planning_s = 0.0
    last_plan = None
    for _ in range(round(limit_s / loop.dt_s)):
        c = loop.controller
        settled = getattr(c, "settled", True)
        out = executor.step(
            Observation(loop.scene.time_s, c.object_pose_G, c.active, c.fault, settled)
        )
        if out.plan is not None and out.plan is not last_plan:
            last_plan = out.plan
            planning_s = max(planning_s, out.plan.planning_time_s)
            first_plan = first_plan or out.plan.describe()
        if out.state is not ExecutionState.ACTIVE:
            break
        if loop.mode != out.mode:
            loop.mode = out.mode
        loop.tick(out.twist_G)
    end = _truth_G(loop)
    target_R = executor.target_R if executor.target_R is not None else start.rotation
    state = out.state.value if out is not None else "not started"
    reason = out.reason if out is not None else ""
    if out is not None and out.state is ExecutionState.ACTIVE:
        state, reason = ExecutionState.ABORTED.value, f"still active after {limit_s:g} s"
    run = GoalRun(
        name=name,
        radius_m=radius_m,
        state=state,
        reason=reason,
        error_deg=math.degrees(float(np.linalg.norm(pin.log3(target_R @ end.rotation.T)))),
        centre_error_mm=1e3 * float(np.linalg.norm(end.translation - start.translation)),
        time_s=loop.scene.time_s - t0,
        planning_ms=1e3 * planning_s,
        segments=len(executor.done),
        plan=first_plan,
    )
    return run, loop


def axis_goals() -> list[tuple[str, OrientationGoal]]:
    """±90° about X, Y and Z of G (relative goals)."""
    return [
        (f"{axis}{sign * 90:+d}", OrientationGoal.rotate(AXES_G[axis], sign * math.pi / 2))
        for axis in AXES_G
        for sign in (1, -1)
    ]


def random_goals(n: int, seed: int) -> list[tuple[str, OrientationGoal]]:
    """``n`` uniformly random orientations in G (seeded)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        q = pin.Quaternion(*rng.normal(size=4)).normalized()
        out.append((f"random{k}", OrientationGoal((q.x, q.y, q.z, q.w))))
    return out


def _percentiles(values: list[float]) -> str:
    if not values:
        return "—"
    p50, p95 = np.percentile(values, [50, 95])
    return f"{p50:.2f} / {p95:.2f} / {max(values):.2f}"


def summary(runs: list[GoalRun]) -> str:
    """The figures per radius and overall, as text."""
    lines = [
        f"{'radius':>8} {'success':>9} {'error ° p50/p95/max':>22} {'centre mm p50/p95/max':>23} "
        f"{'time s p50/max':>15} {'plan ms p50/max':>16}"
    ]
    groups = sorted({r.radius_m for r in runs})
    for radius in [*groups, None]:
        rs = [r for r in runs if radius is None or r.radius_m == radius]
        if not rs:
            continue
        ok = sum(r.success for r in rs)
        times = [r.time_s for r in rs if r.state == ExecutionState.SUCCEEDED.value]
        plans = [r.planning_ms for r in rs]
        label = "all" if radius is None else f"{radius * 1e3:g} mm"
        lines.append(
            f"{label:>8} {ok:>3}/{len(rs):<3} {100.0 * ok / len(rs):3.0f}% "
            f"{_percentiles([r.error_deg for r in rs]):>22} "
            f"{_percentiles([r.centre_error_mm for r in rs]):>23} "
            f"{(f'{np.median(times):.1f} / {max(times):.1f}' if times else '—'):>15} "
            f"{f'{np.median(plans):.1f} / {max(plans):.1f}':>16}"
        )
    lines.append(
        f"success: succeeded and ≤ {math.degrees(BOUND_RAD):g}° and ≤ {BOUND_M * 1e3:g} mm "
        "against ground truth; published gates: Roller Grasper V2 about 17–24°, "
        "V3 < 5 mm and about 8°"
    )
    failed = [r for r in runs if not r.success]
    for r in failed:
        lines.append(
            f"  failed {r.radius_m * 1e3:g} mm {r.name}: {r.state} ({r.reason}), "
            f"{r.error_deg:.1f}°, {r.centre_error_mm:.1f} mm; plan {r.plan}"
        )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    parser = argparse.ArgumentParser(
        prog="rollerctl goals",
        description="Orientation goals planned and executed in the lockstep simulation.",
    )
    parser.add_argument("--n", type=int, default=20, help="random goals per radius (20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random goals (0)")
    parser.add_argument(
        "--radius", type=float, nargs="+", default=list(DEFAULT_RADII_M), metavar="M",
        help="sphere radii [m] (default 0.02 0.03 0.045)",
    )  # fmt: skip
    parser.add_argument(
        "--mass", type=float, default=NOMINAL_SPHERE.mass_kg, metavar="KG",
        help=f"sphere mass [kg] (default {NOMINAL_SPHERE.mass_kg:g})",
    )  # fmt: skip
    parser.add_argument(
        "--friction", type=float, default=NOMINAL_SPHERE.friction, metavar="MU",
        help=f"ball-roller friction (default {NOMINAL_SPHERE.friction:g})",
    )  # fmt: skip
    parser.add_argument("--no-axes", action="store_true", help="skip the ±90° axis goals")
    parser.add_argument("--json", action="store_true", help="print every run as JSON")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the goals; exit 0 when every goal succeeds, 1 otherwise."""
    args = build_parser().parse_args(argv)
    runs: list[GoalRun] = []
    for radius_m in args.radius:
        t0 = time.perf_counter()
        planner = Planner(Sphere(radius_m))
        print(
            f"R {radius_m * 1e3:g} mm: model built in {time.perf_counter() - t0:.2f} s",
            flush=True,
        )
        goals = ([] if args.no_axes else axis_goals()) + random_goals(args.n, args.seed)
        for name, goal in goals:
            run, _ = execute_in_lockstep(planner, goal, name, args.mass, args.friction)
            runs.append(run)
            print(
                f"  {name:<9} {run.state:<9} {run.error_deg:6.2f}° {run.centre_error_mm:5.2f} mm "
                f"{run.time_s:5.1f} s  plan {run.planning_ms:5.1f} ms  {run.reason}",
                flush=True,
            )
    if args.json:
        print(json.dumps([asdict(r) for r in runs], indent=1))
    print(summary(runs))
    return 0 if all(r.success for r in runs) else 1
