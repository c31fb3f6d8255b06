"""``rollerctl evaluate``: the lockstep matrix — what the hand does with a sphere.

Usage::

    rollerctl evaluate                                   # the default grid (18 balls)
    rollerctl evaluate --radius 0.025 --mass 0.1 --friction 0.6 --out eval_out
    rollerctl evaluate --motions VVV:RZ+ HHx:TX- --transitions 'VVV>HHx' --json

Each cell runs from a fresh settled grasp in PyBullet with the controller in lockstep
(:mod:`rollerctl.evaluation`). One progress line per cell goes to stderr; the table (or,
with ``--json``, the figures) to stdout; ``--out DIR`` also writes ``evaluate.json`` and
the heat map ``evaluate.png``. Radii in metres, masses in kilograms, as for ``rollerctl sim``.

Exit codes: 0 the matrix ran (whatever its figures), 2 invalid arguments.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from pathlib import Path

from rollerctl.evaluation import (
    BOUNDS,
    Ball,
    Cell,
    CellResult,
    Motion,
    all_transitions,
    parse_motion,
    parse_transition,
    run_matrix,
    table_ii_motions,
)
from rollerctl.exceptions import RollerctlError

__all__ = [
    "DEFAULT_FRICTIONS",
    "DEFAULT_MASSES_KG",
    "DEFAULT_RADII_M",
    "HEADER",
    "ball_tables",
    "balls_from_args",
    "build_parser",
    "cells_from_args",
    "main",
    "progress_line",
    "result_row",
    "summary_matrix",
    "write_heat_map",
]

DEFAULT_RADII_M = (0.020, 0.030, 0.045)
DEFAULT_MASSES_KG = (0.020, 0.050, 0.200)
DEFAULT_FRICTIONS = (0.5, 1.0)


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    parser = argparse.ArgumentParser(
        prog="rollerctl evaluate",
        description="Run the lockstep matrix: balls × Table II motions and transitions.",
    )
    parser.add_argument(
        "--radius", type=float, nargs="+", default=list(DEFAULT_RADII_M), metavar="M",
        help="sphere radii [m] (default 0.02 0.03 0.045)",
    )  # fmt: skip
    parser.add_argument(
        "--mass", type=float, nargs="+", default=list(DEFAULT_MASSES_KG), metavar="KG",
        help="sphere masses [kg] (default 0.02 0.05 0.2)",
    )  # fmt: skip
    parser.add_argument(
        "--friction", type=float, nargs="+", default=list(DEFAULT_FRICTIONS), metavar="MU",
        help="ball-roller friction coefficients (default 0.5 1.0)",
    )  # fmt: skip
    parser.add_argument(
        "--motions", nargs="+", default=["pure"], metavar="M",
        help="'pure' (Table II's pure motions, both signs; default), 'all' (with the "
        "coupled ones), 'none', or CONFIG:AXIS± items (VVV:RZ+)",
    )  # fmt: skip
    parser.add_argument(
        "--transitions", nargs="+", default=["all"], metavar="T",
        help="'all' (the 30 ordered pairs; default), 'none', or SOURCE>GOAL items "
        "(quote them: 'VVV>HHx')",
    )  # fmt: skip
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--out", type=Path, metavar="DIR", help="write evaluate.json/.png")
    return parser


def cells_from_args(motions: list[str], transitions: list[str]) -> list[Cell]:
    """The cells the ``--motions`` and ``--transitions`` items name.

    Raises:
        ValueError, RollerctlError: an item that names no motion or transition.
    """
    cells: list[Cell] = []
    for item in motions:
        if item in ("pure", "all"):
            cells += table_ii_motions(include_coupled=item == "all")
        elif item != "none":
            cells.append(parse_motion(item))
    for item in transitions:
        if item == "all":
            cells += all_transitions()
        elif item != "none":
            cells.append(parse_transition(item))
    return list(dict.fromkeys(cells))  # each once, in order


def balls_from_args(radii: list[float], masses: list[float], frictions: list[float]) -> list[Ball]:
    """Every combination, checked for physical values.

    Raises:
        ValueError: a non-positive or non-finite radius, mass or friction.
    """
    for label, values in (("radius", radii), ("mass", masses), ("friction", frictions)):
        bad = [v for v in values if not (math.isfinite(v) and v > 0.0)]
        if bad:
            raise ValueError(f"--{label} must be positive: {bad}")
    return [Ball(r, m, f) for r in radii for m in masses for f in frictions]


# --------------------------------------------------------------------------- text
def _num(value: float | None, fmt: str) -> str:
    return "–" if value is None else format(value, fmt)


def progress_line(done: int, total: int, r: CellResult) -> str:
    """One line per finished cell."""
    if not r.ran:
        figures = r.outcome
    else:
        figures = (
            f"{_num(r.achieved_pct, '.1f')} %, {_num(r.position_error_mm, '.2f')} mm, "
            f"{_num(r.orientation_error_deg, '.1f')}°, "
            f"{'held' if r.held else 'DROPPED' if r.dropped else 'LOST'}"
        )
        if r.kind == "transition":
            figures += f", switch {_num(r.transition_s, '.2f')} s"
    return f"[{done}/{total}] {r.ball.label} {r.cell}: {figures} ({r.wall_s:.1f} s)"


HEADER = (
    f"{'cell':<10} {'achieved':>9} {'pos mm':>7} {'rot °':>6} {'held':>5} "
    f"{'switch s':>8} {'move mm':>7}  outside the bounds"
)


def result_row(r: CellResult) -> str:
    """One row of a ball's table."""
    if not r.ran:
        return f"{r.cell:<10} {r.outcome}"
    held = "yes" if r.held else "DROP" if r.dropped else "LOST"
    achieved = "–" if r.achieved_pct is None else f"{r.achieved_pct:.1f} %"
    return (
        f"{r.cell:<10} {achieved:>9} {_num(r.position_error_mm, '.2f'):>7} "
        f"{_num(r.orientation_error_deg, '.1f'):>6} {held:>5} "
        f"{_num(r.transition_s, '.2f'):>8} {_num(r.centre_move_mm, '.1f'):>7}  "
        f"{'; '.join(r.outside())}"
    )


def ball_tables(results: list[CellResult]) -> str:
    """One table per ball, a row per cell."""
    lines = [
        f"bounds: achieved ±{BOUNDS.achieved_pct:g} %, estimate ≤ {BOUNDS.position_mm:g} mm "
        f"and ≤ {BOUNDS.orientation_deg:g}°, held; switch ≤ {BOUNDS.transition_s:g} s, "
        f"centre move ≤ {BOUNDS.centre_move_mm:g} mm (off the planned centring before a "
        "turn from H, if any)"
    ]
    for ball in dict.fromkeys(r.ball for r in results):
        rows = [r for r in results if r.ball == ball]
        bad = sum(1 for r in rows if r.outside())
        lines += ["", f"{ball.label}: {len(rows) - bad} of {len(rows)} cells within bounds"]
        lines += [HEADER, *map(result_row, rows)]
    return "\n".join(lines)


def summary_matrix(results: list[CellResult]) -> str:
    """Achieved % per cell (rows) and ball (columns); ``*`` marks a cell outside a bound."""
    balls = list(dict.fromkeys(r.ball for r in results))
    cells = list(dict.fromkeys(r.cell for r in results))
    by_key = {(r.ball, r.cell): r for r in results}
    width = max(9, *(len(b.label) for b in balls))
    lines = [f"{'':<10} " + " ".join(f"{b.label:>{width}}" for b in balls)]
    for cell in cells:
        texts = []
        for b in balls:
            r = by_key.get((b, cell))
            if r is None:
                text = ""
            elif not r.ran:
                text = "n/c" if r.outcome.startswith("no controller") else "error"
            elif not r.held:
                text = "drop" if r.dropped else "lost"
            else:
                text = _num(r.achieved_pct, ".0f") + ("*" if r.outside() else "")
            texts.append(f"{text:>{width}}")
        lines.append(f"{cell:<10} " + " ".join(texts))
    return "\n".join(lines)


# --------------------------------------------------------------------------- figure
def _mark(r: CellResult) -> str | None:
    """The word a heat-map cell shows instead of its value, or None."""
    if not r.ran:
        return "n/c" if r.outcome.startswith("no controller") else "err"
    if not r.held:
        return "drop" if r.dropped else "lost"
    if r.kind == "transition" and r.transition_s is None:
        return "unfin."
    return None


def write_heat_map(results: list[CellResult], path: Path) -> Path:
    """Three heat maps (achieved %, centre error, orientation error), cells × balls."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    balls = list(dict.fromkeys(r.ball for r in results))
    cells = list(dict.fromkeys(r.cell for r in results))
    by_key = {(r.ball, r.cell): r for r in results}
    panels = (
        ("achieved %\nof the commanded axis", "achieved_pct", "RdBu", 50.0, 150.0, ".0f"),
        ("estimate error,\ncentre [mm]", "position_error_mm", "magma_r", 0.0, 5.0, ".1f"),
        ("estimate error,\norientation [°]", "orientation_error_deg", "magma_r", 0.0, 10.0, ".0f"),
    )
    fig, axes = plt.subplots(
        1,
        3,
        figsize=(2.0 + 3 * (0.8 + 0.42 * len(balls)), 2.0 + 0.2 * len(cells)),
        squeeze=False,
        sharey=True,
    )
    for ax, (title, key, cmap, lo, hi, fmt) in zip(axes[0], panels, strict=True):
        grid = np.full((len(cells), len(balls)), np.nan)
        for (i, cell), (j, ball) in itertools.product(enumerate(cells), enumerate(balls)):
            r = by_key.get((ball, cell))
            value = None if r is None or _mark(r) else getattr(r, key)
            if value is not None:
                grid[i, j] = value
        colour_map = plt.get_cmap(cmap).with_extremes(bad="0.8")
        image = ax.imshow(grid, cmap=colour_map, vmin=lo, vmax=hi, aspect="auto")
        for (i, cell), (j, ball) in itertools.product(enumerate(cells), enumerate(balls)):
            r = by_key.get((ball, cell))
            if r is None:
                continue
            text = _mark(r) or ("" if math.isnan(grid[i, j]) else format(grid[i, j], fmt))
            dark = not math.isnan(grid[i, j]) and sum(image.to_rgba(grid[i, j])[:3]) < 1.2
            colour = "white" if dark else "black"
            ax.text(j, i, text, ha="center", va="center", fontsize=5, color=colour)
        ax.set_title(title, fontsize=8)
        ax.set_xticks(range(len(balls)), [b.label for b in balls], rotation=90, fontsize=6)
        ax.set_yticks(range(len(cells)), cells, fontsize=6)
        fig.colorbar(image, ax=ax, shrink=0.3, pad=0.02).ax.tick_params(labelsize=6)
    fig.suptitle(
        "rollerctl evaluate (colour scales clipped). n/c: no controller for that ball; lost: a "
        "used roller off the ball; drop: under two rollers on it; unfin.: switch unfinished",
        fontsize=7,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- main
def _error(text: str) -> None:
    print(f"rollerctl evaluate: error: {text}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl evaluate``."""
    args = build_parser().parse_args(argv)
    try:
        balls = balls_from_args(args.radius, args.mass, args.friction)
        cells = cells_from_args(args.motions, args.transitions)
    except (ValueError, RollerctlError) as error:
        _error(str(error))
        return 2
    if not cells:
        _error("no cells: --motions none and --transitions none")
        return 2
    if args.jobs < 1:
        _error("--jobs must be at least 1")
        return 2
    n_motions = sum(isinstance(c, Motion) for c in cells)
    print(
        f"rollerctl evaluate: {len(balls)} balls × ({n_motions} motions + "
        f"{len(cells) - n_motions} transitions) = {len(balls) * len(cells)} cells, "
        f"{args.jobs} job(s)",
        file=sys.stderr,
    )
    t0 = time.perf_counter()
    results = run_matrix(
        balls,
        cells,
        args.jobs,
        lambda done, total, r: print(progress_line(done, total, r), file=sys.stderr, flush=True),
    )
    wall_s = time.perf_counter() - t0
    figures = {
        "bounds": BOUNDS.__dict__,
        "wall_s": wall_s,
        "jobs": args.jobs,
        "cells": [r.to_json() for r in results],
    }
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "evaluate.json").write_text(json.dumps(figures, indent=1))
        write_heat_map(results, args.out / "evaluate.png")
    if args.json:
        json.dump(figures, sys.stdout)
        print()
    else:
        print(ball_tables(results))
        if len(balls) > 1:
            print(
                "\nachieved % (* outside a bound; lost: a used roller off the ball; "
                "drop: under two rollers on it; n/c: no controller)"
            )
            print(summary_matrix(results))
        bad = sum(1 for r in results if r.outside())
        print(f"\n{len(results) - bad} of {len(results)} cells within bounds ({wall_s:.0f} s)")
    if args.out is not None:
        print(f"wrote evaluate.json and evaluate.png in {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
