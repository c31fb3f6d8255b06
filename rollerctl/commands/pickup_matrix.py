"""``rollerctl pickup-matrix``: the draw-in pick-up across ball sizes and offsets, in lockstep.

Usage::

    rollerctl pickup-matrix                      # radii 20..45 mm x 4 offsets
    rollerctl pickup-matrix --radius 0.03 --offset 0 0 --offset 3 0 --out pickup_out
    rollerctl pickup-matrix --friction 0.4 --mass 0.1 --json

Each cell starts a fresh PyBullet scene with the hand open in HHH and the ball on a table
lower than any grasp holds it (``Lockstep(start="table")``), offset from the Z axis by
``--offset`` [mm], and runs the controller's pick-up (:meth:`GraspLifecycle.pickup`) to
holding or refusal. Per cell: held or the refusal's reason, the sim time to holding and of
the draw-in, and the held estimate's error against PyBullet's truth. One line per cell on
stderr, the table (or ``--json``) on stdout; ``--out DIR`` also writes ``pickup.json``,
``pickup_height.png`` (the ball's height, true and estimated, against time, one curve per
radius at the first offset) and ``pickup_snapshots.png`` (the hand at each lifecycle step
of the first cell of the radius nearest 30 mm).

Exit codes: 0 the matrix ran (whatever its figures), 2 invalid arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from rollerctl.arguments import Parser, finite_float, output_dir, positive_float
from rollerctl.params import NOMINAL_SPHERE

__all__ = ["PickupResult", "build_parser", "main", "run_pickup", "write_height_plot"]

DEFAULT_RADII_M = (0.020, 0.025, 0.030, 0.035, 0.040, 0.045)
DEFAULT_OFFSETS_MM = ((0.0, 0.0), (3.0, 0.0), (0.0, 3.0), (-2.0, 2.0))
HEADER = "radius_mm  offset_mm   result   to_hold_s  drawing_s  error_mm  reason"


@dataclass
class PickupResult:
    """One pick-up: how it ended, how long it took, how well the centre was found."""

    radius_m: float
    offset_mm: tuple[float, float]
    held: bool = False
    reason: str = ""
    to_hold_s: float = float("nan")  # [s] sim time from the command to holding
    drawing_s: float = float("nan")  # [s] sim time in the draw-in
    error_m: float = float("nan")  # [m] held estimate vs PyBullet's truth
    t_s: list[float] = field(default_factory=list)  # the ball's height over the run
    z_true_m: list[float] = field(default_factory=list)
    z_estimate_m: list[float] = field(default_factory=list)  # NaN where none is kept
    #: (lifecycle state, RGB image) on entering each state (with ``snapshots``).
    frames: list[tuple[str, np.ndarray]] = field(default_factory=list)


def run_pickup(
    radius_m: float,
    offset_mm: tuple[float, float],
    mass_kg: float = NOMINAL_SPHERE.mass_kg,
    friction: float = NOMINAL_SPHERE.friction,
    limit_s: float = 10.0,
    snapshots: bool = False,
) -> PickupResult:
    """One pick-up from a fresh scene (the ball ``offset_mm`` off the axis on its table).

    ``snapshots``: render the scene on entering each lifecycle state (``frames``).
    """
    from rollerctl.control.drawin import resting_centre
    from rollerctl.model import HandModel
    from rollerctl.sim.lockstep import Lockstep
    from rollerctl.sim.snapshot import render_scene

    result = PickupResult(radius_m, offset_mm)
    at = resting_centre(HandModel(), radius_m) + np.array([*offset_mm, 0.0]) * 1e-3
    loop = Lockstep(
        "HHH", radius_m=radius_m, mass_kg=mass_kg, friction=friction, start="table", object_at=at
    )
    try:
        life = loop.loop.lifecycle
        loop.tick(np.zeros(6))
        t0 = loop.scene.time_s
        loop.loop.grasp("HHH", pickup=True)
        drawing, state = 0, ""
        while loop.scene.time_s - t0 < limit_s:
            loop.tick(np.zeros(6))
            if snapshots and life.state != state:
                state = life.state
                label = {"closing": "closing fingers 1, 2" if not drawing else "closing finger 3"}
                result.frames.append((label.get(state, state), render_scene(loop.scene)))
            drawing += life.state == "drawing"
            estimate = life.drawing_pose_G if life.state != "holding" else life.found_pose_G
            result.t_s.append(loop.scene.time_s - t0)
            result.z_true_m.append(float(loop.scene.object_state().position_m[2]))
            result.z_estimate_m.append(
                float(estimate.translation[2]) if estimate is not None else float("nan")
            )
            if life.holding or life.state == "open":
                break
        result.reason = life.reason
        result.drawing_s = drawing * loop.dt_s
        if life.holding:
            result.held = True
            result.to_hold_s = loop.scene.time_s - t0
            loop.tick(np.zeros(6))  # the controller starts from the found centre
            truth = loop.scene.object_state().position_m
            result.error_m = float(
                np.linalg.norm(loop.controller.object_pose_G.translation - truth)
            )
        return result
    finally:
        loop.scene.close()


def row(r: PickupResult) -> str:
    """One table row."""
    offset = f"({r.offset_mm[0]:+.0f},{r.offset_mm[1]:+.0f})"
    reason = "" if r.held else r.reason
    return (
        f"{1e3 * r.radius_m:9.0f}  {offset:>9s}  {'held' if r.held else 'refused':>7s}  "
        f"{r.to_hold_s:9.2f}  {r.drawing_s:9.2f}  {1e3 * r.error_m:8.2f}  {reason}"
    )


def summary(results: list[PickupResult]) -> list[str]:
    """Per radius: held of run, mean time to hold, worst estimate error."""
    lines = ["radius_mm  held  mean_to_hold_s  worst_error_mm"]
    for radius in dict.fromkeys(r.radius_m for r in results):
        cells = [r for r in results if r.radius_m == radius]
        held = [r for r in cells if r.held]
        mean_s = np.mean([r.to_hold_s for r in held]) if held else float("nan")
        worst = max((r.error_m for r in held), default=float("nan"))
        lines.append(
            f"{1e3 * radius:9.0f}  {len(held)}/{len(cells)}  {mean_s:14.2f}  {1e3 * worst:14.2f}"
        )
    return lines


def write_height_plot(results: list[PickupResult], path: Path) -> Path:
    """The ball's height (true: line; estimated: dashed) against time, per radius."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = results[0].offset_mm
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for r in (r for r in results if r.offset_mm == first):
        (line,) = ax.plot(r.t_s, 1e3 * np.array(r.z_true_m), label=f"R = {1e3 * r.radius_m:.0f} mm")
        ax.plot(r.t_s, 1e3 * np.array(r.z_estimate_m), "--", color=line.get_color(), lw=1)
    ax.set_xlabel("time since the pick-up command [s]")
    ax.set_ylabel("ball centre height z_G [mm]")
    ax.set_title(
        "Draw-in pick-up: closing 1 and 2, drawing, closing 3, holding "
        "(solid: PyBullet truth, dashed: estimate)",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_snapshots(result: PickupResult, path: Path) -> Path:
    """The frames of one pick-up side by side, each under its lifecycle state."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(result.frames), figsize=(2.6 * len(result.frames), 2.4))
    for ax, (state, rgb) in zip(np.atleast_1d(axes), result.frames, strict=True):
        ax.imshow(rgb)
        ax.set_title(state, fontsize=9)
        ax.axis("off")
    fig.suptitle(f"pick-up of a {1e3 * result.radius_m:.0f} mm ball from its table", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``rollerctl pickup-matrix``."""
    parser = Parser(
        prog="rollerctl pickup-matrix",
        description="The draw-in pick-up (Fig. 8) in lockstep across ball sizes and offsets.",
    )
    parser.add_argument(
        "--radius", type=positive_float, action="append", metavar="M", help="ball radius [m]"
    )
    parser.add_argument(
        "--offset",
        type=finite_float,
        nargs=2,
        action="append",
        metavar=("X", "Y"),
        help="the ball's offset from the Z axis on its table [mm] (repeatable)",
    )
    parser.add_argument("--mass", type=positive_float, default=NOMINAL_SPHERE.mass_kg)
    parser.add_argument("--friction", type=positive_float, default=NOMINAL_SPHERE.friction)
    parser.add_argument("--json", action="store_true", help="the figures as JSON on stdout")
    parser.add_argument("--out", type=output_dir, default=None, metavar="DIR")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl pickup-matrix``."""
    args = build_parser().parse_args(argv)
    radii = args.radius or list(DEFAULT_RADII_M)
    offsets = [tuple(o) for o in args.offset] if args.offset else list(DEFAULT_OFFSETS_MM)
    if any(not 0.005 <= r <= 0.1 for r in radii):
        print("rollerctl pickup-matrix: error: --radius must be in [0.005, 0.1] m", file=sys.stderr)
        return 2
    results = []
    pictured = min(radii, key=lambda r: abs(r - 0.03))
    for radius in radii:
        for offset in offsets:
            snap = args.out is not None and radius == pictured and offset == offsets[0]
            result = run_pickup(radius, offset, args.mass, args.friction, snapshots=snap)
            print(row(result), file=sys.stderr)
            results.append(result)
    figures = [
        {
            k: v
            for k, v in asdict(r).items()
            if k not in ("t_s", "z_true_m", "z_estimate_m", "frames")
        }
        for r in results
    ]
    if args.json:
        print(json.dumps(figures, indent=1))
    else:
        print("\n".join([HEADER, *map(row, results), "", *summary(results)]))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "pickup.json").write_text(json.dumps(figures, indent=1))
        write_height_plot(results, args.out / "pickup_height.png")
        write_snapshots(next(r for r in results if r.frames), args.out / "pickup_snapshots.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
