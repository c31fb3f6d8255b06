"""The lockstep matrix: what the hand does with a sphere, cell by cell (``rollerctl evaluate``).

A *ball* is a sphere's radius, mass and friction. For each ball the matrix runs, each from
a fresh settled nominal grasp in PyBullet (:class:`rollerctl.sim.lockstep.Lockstep`, ground truth
from the physics, the controller on its joint-only estimate):

- every Table II motion of every configuration (:data:`rollerctl.analysis.PAPER_TABLE_II`;
  the pure ones by default), each sign, held for :data:`MOTION_S`;
- the 30 ordered transitions: the source configuration's grasp at zero twist, the switch
  (until the controller reports the goal reached, at most :data:`TRANSITION_TIMEOUT_S`),
  then the goal configuration's :data:`TRANSITION_MOTION` for :data:`MOTION_S`.

Each cell reports the achieved fraction of the commanded axis, the estimate's error
(centre [mm] and orientation [deg]) against the ground truth, whether every used roller
still touches the ball, and for transitions the switch time and the centre's move.
:data:`BOUNDS` are the issue's tolerances; :meth:`CellResult.outside` names the ones a cell
misses. Cells are independent: :func:`run_matrix` runs them in worker processes.
"""

from __future__ import annotations

import math
import multiprocessing
import re
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field

import numpy as np

from rollerctl.analysis import AXES, PAPER_TABLE_II
from rollerctl.configurations import configuration
from rollerctl.exceptions import RollerctlError
from rollerctl.messages import MODES

__all__ = [
    "ANGULAR_RAD_S",
    "BOUNDS",
    "CONTACT_GAP_M",
    "LINEAR_M_S",
    "MOTION_S",
    "SETTLE_S",
    "TRANSITION_MOTION",
    "TRANSITION_TIMEOUT_S",
    "Ball",
    "Bounds",
    "Cell",
    "CellResult",
    "Motion",
    "Transition",
    "all_transitions",
    "parse_motion",
    "parse_transition",
    "run_cell",
    "run_matrix",
    "table_ii_motions",
]

#: Commanded magnitude of a translation [m/s] and of a rotation [rad/s].
LINEAR_M_S = 0.01
ANGULAR_RAD_S = 0.5
#: Duration of each motion [s] and of the zero-twist settle before it.
MOTION_S = 1.0
SETTLE_S = 0.2
#: Longest a switch may take before the cell reports it unfinished [s].
TRANSITION_TIMEOUT_S = 5.0
#: The motion run after a transition into each configuration.
TRANSITION_MOTION: dict[str, str] = {
    "HHx": "TZ+",
    "VVx": "RZ+",
    "PPx": "RX+",
    "VVH": "TY+",
    "VVV": "RZ+",
    "HHH": "TZ-",
}
#: A finger's roller counts as touching when PyBullet reports a contact within this gap [m].
CONTACT_GAP_M = 1e-3


@dataclass(frozen=True)
class Bounds:
    """What a cell must meet (issue 9): achieved axis, estimate error, transition."""

    achieved_pct: float = 5.0  # |achieved − 100| [%]
    position_mm: float = 1.0
    orientation_deg: float = 2.0
    transition_s: float = 3.0
    centre_move_mm: float = 3.0
    said_short_pct: float = 10.0  # a shortfall beyond this the status must name [%]


BOUNDS = Bounds()


@dataclass(frozen=True)
class Ball:
    """A sphere: radius [m], mass [kg], Coulomb friction on the rollers."""

    radius_m: float
    mass_kg: float
    friction: float

    @property
    def label(self) -> str:
        """Short name, e.g. ``R30 m50 μ0.8`` (mm, g)."""
        return f"R{self.radius_m * 1e3:g} m{self.mass_kg * 1e3:g} μ{self.friction:g}"


@dataclass(frozen=True)
class Motion:
    """One signed axis of one configuration, e.g. ``Motion("VVV", "RZ", +1)``."""

    configuration: str
    axis: str
    sign: int

    @property
    def name(self) -> str:
        """``VVV RZ+``."""
        return f"{self.configuration} {self.axis}{'+' if self.sign > 0 else '-'}"

    def twist(self) -> np.ndarray:
        """The commanded twist (6) [m/s, rad/s] in G."""
        twist = np.zeros(6)
        k = AXES.index(self.axis)
        twist[k] = self.sign * (LINEAR_M_S if k < 3 else ANGULAR_RAD_S)
        return twist


@dataclass(frozen=True)
class Transition:
    """A switch from one configuration to another, then one motion of the goal."""

    source: str
    goal: str

    @property
    def name(self) -> str:
        """``VVV>HHx``."""
        return f"{self.source}>{self.goal}"

    @property
    def motion(self) -> Motion:
        """The goal configuration's motion after the switch.

        PP×'s R_X+ turns the pivots toward H: coming from H pivots (HH×, HHH), where R_X+
        is at the pivots' end of travel, the motion is R_X− instead.
        """
        motion = parse_motion(f"{self.goal}:{TRANSITION_MOTION[self.goal]}")
        if self.goal == "PPx" and configuration(self.source).roles[1] == "H":
            return Motion(motion.configuration, motion.axis, -motion.sign)
        return motion


Cell = Motion | Transition


def parse_motion(text: str) -> Motion:
    """``VVV:RZ+`` → the motion (sign ``+`` or ``-``).

    Raises:
        ValueError: not ``CONFIG:AXIS±`` with a Table II axis of that configuration.
    """
    config_name, sep, rest = text.partition(":")
    if not sep or len(rest) < 3 or rest[-1] not in "+-":
        raise ValueError(f"motion {text!r}: expected CONFIG:AXIS+ or CONFIG:AXIS- (VVV:RZ+)")
    name = configuration(config_name).name
    axis = rest[:-1].upper()
    if axis not in PAPER_TABLE_II[name]:
        raise ValueError(
            f"motion {text!r}: {axis} is not a Table II motion of {name} "
            f"({', '.join(PAPER_TABLE_II[name])})"
        )
    return Motion(name, axis, +1 if rest[-1] == "+" else -1)


def parse_transition(text: str) -> Transition:
    """``VVV>HHx`` → the transition.

    Raises:
        ValueError: not two different configurations joined by ``>``.
    """
    source, sep, goal = text.partition(">")
    if not sep:
        raise ValueError(f"transition {text!r}: expected SOURCE>GOAL (VVV>HHx)")
    src, dst = configuration(source).name, configuration(goal).name
    if src == dst:
        raise ValueError(f"transition {text!r}: source and goal are the same")
    return Transition(src, dst)


def table_ii_motions(include_coupled: bool = False) -> list[Motion]:
    """Every Table II motion, both signs (the pure ones unless ``include_coupled``)."""
    out = []
    for name in MODES:
        for axis, kind in PAPER_TABLE_II[name].items():
            if kind == "pure" or include_coupled:
                out += [Motion(name, axis, +1), Motion(name, axis, -1)]
    return out


def all_transitions() -> list[Transition]:
    """The 30 ordered pairs of different configurations."""
    return [Transition(a, b) for a in MODES for b in MODES if a != b]


@dataclass
class CellResult:
    """The figures of one cell. ``None`` where a figure does not apply or was not reached."""

    ball: Ball
    cell: str  # Motion.name or Transition.name
    kind: str  # "motion" or "transition"
    outcome: str = "ran"  # "ran", "no controller: …" or "error: …"
    commanded: float | None = None  # commanded value of the axis [m/s or rad/s]
    achieved_pct: float | None = None  # achieved / commanded [%] (ground truth)
    position_error_mm: float | None = None  # worst over the cell's checkpoints
    orientation_error_deg: float | None = None
    #: The estimate's stated orientation uncertainty at the end [deg] (None: not known),
    #: and whether a checkpoint's error was beyond both it and the 2° bound.
    orientation_uncertainty_deg: float | None = None
    beyond_stated: bool = False
    held: bool | None = None  # every used roller touches the ball at every checkpoint
    lost_fingers: list[int] = field(default_factory=list)
    dropped: bool = False  # fewer than two rollers touch the ball at some checkpoint
    transition_s: float | None = None  # None: no transition, or not finished
    centre_move_mm: float | None = None  # during the switch, off its planned move
    planned_move_mm: float = 0.0  # the switch's centring stages (rollerctl.control.centring)
    edge: list[str] = field(default_factory=list)  # axes stopped at the workspace edge
    statuses: list[str] = field(default_factory=list)  # controller statuses seen
    # What status/controller said was short during the motion ("T_Z (joint limit: …)").
    reported: list[str] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def ran(self) -> bool:
        """Whether the cell was run (its controller could be built)."""
        return self.outcome == "ran"

    def outside(self, bounds: Bounds = BOUNDS) -> list[str]:
        """The bounds this cell misses, as short reasons (empty: within every bound)."""
        if not self.ran:
            return [self.outcome]
        out = []
        if self.dropped:
            out.append("dropped")
        elif self.held is False:
            out.append(f"lost finger {','.join(map(str, self.lost_fingers))}")
        if self.achieved_pct is not None and abs(self.achieved_pct - 100.0) > bounds.achieved_pct:
            said = f" (said: {'; '.join(self.reported)})" if self.reported else ""
            out.append(f"achieved {self.achieved_pct:.0f} %{said}")
        if self.short_unreported(bounds):
            out.append("short, and the status did not say so")
        if self.position_error_mm is not None and self.position_error_mm > bounds.position_mm:
            out.append(f"estimate {self.position_error_mm:.1f} mm")
        if (
            self.orientation_error_deg is not None
            and self.orientation_error_deg > bounds.orientation_deg
        ):
            stated = self.orientation_uncertainty_deg
            said = f" (stated ±{stated:.1f}°)" if stated is not None else ""
            out.append(f"estimate {self.orientation_error_deg:.1f}°{said}")
        if self.beyond_stated:
            out.append("orientation off beyond its stated uncertainty")
        if self.kind == "transition":
            if self.transition_s is None:
                out.append(f"switch unfinished in {TRANSITION_TIMEOUT_S:g} s")
            elif self.transition_s > bounds.transition_s:
                out.append(f"switch {self.transition_s:.1f} s")
            if self.centre_move_mm is not None and self.centre_move_mm > bounds.centre_move_mm:
                plan = self.planned_move_mm
                planned = f" off its planned {plan:.1f}" if plan else ""
                out.append(f"centre moved {self.centre_move_mm:.1f} mm{planned}")
        if any(s != "solved" for s in self.statuses):
            out.append("status " + "/".join(s for s in self.statuses if s != "solved"))
        return out

    def short_unreported(self, bounds: Bounds = BOUNDS) -> bool:
        """Whether the motion fell short beyond ``said_short_pct`` with its axis never named.

        The status names a short axis as "T_Z at 62 % (reason)" (issue 9, item 5), or faults
        (the rollers stopped, the reason given); a cell whose ground truth fell further short
        while it did neither is a status that hid a failure.
        """
        if self.achieved_pct is None or self.achieved_pct >= 100.0 - bounds.said_short_pct:
            return False
        if any(s.startswith("fault") for s in self.statuses):
            return False  # a fault stops the rollers and says why
        if self.kind == "motion":
            axis = self.cell.split()[1][:2]  # "TZ" of "HHx TZ+"
        else:
            axis = parse_transition(self.cell).motion.axis
        name = f"{axis[0]}_{axis[1]}"  # status/controller's name of the axis: "T_Z"
        return not any(name in said for said in self.reported)

    def to_json(self) -> dict:
        """A JSON-ready dict (the ball flattened, the missed bounds added)."""
        d = asdict(self)
        d["ball"] = asdict(self.ball)
        d["outside"] = self.outside()
        return d


# --------------------------------------------------------------------------- one cell
_PERCENT = re.compile(r" at -?\d+ %")  # the figure of a limited axis ("T_Z at 62 %")


def _touching(loop) -> set[int]:
    return {c.finger for c in loop.scene.contacts() if c.distance_m < CONTACT_GAP_M}


def _statuses(*traces) -> list[str]:
    """The statuses seen, each without its figures ("fault: finger 3 lost the object")."""
    return sorted({s.split(" (")[0] for tr in traces for s in tr.status})


def _run_motion(loop, motion: Motion, result: CellResult) -> None:
    """Run ``motion`` from ``loop``'s state; fill the motion's figures of ``result``."""
    twist = motion.twist()
    k = AXES.index(motion.axis)
    trace = loop.run(twist, MOTION_S, mode=motion.configuration)
    result.commanded = float(twist[k])
    result.achieved_pct = 100.0 * float(trace.average_twist()[k]) / float(twist[k])
    result.edge = sorted({axis for axes in trace.edge for axis in axes})
    result.reported = sorted({_PERCENT.sub("", said) for said in trace.limited if said})
    _checkpoint(loop, trace, motion.configuration, result)
    result.statuses = sorted({*result.statuses, *_statuses(trace)})


def _checkpoint(loop, trace, config_name: str, result: CellResult) -> None:
    """Worst-of update of the estimate errors and the held fingers at the end of ``trace``."""
    pos_mm = 1e3 * trace.estimate_position_error_m()
    rot_deg = math.degrees(trace.estimate_orientation_error_rad())
    result.position_error_mm = max(result.position_error_mm or 0.0, pos_mm)
    result.orientation_error_deg = max(result.orientation_error_deg or 0.0, rot_deg)
    stated = trace.orientation_uncertainty_rad[-1]
    result.orientation_uncertainty_deg = None if stated is None else math.degrees(stated)
    limit = max(BOUNDS.orientation_deg, result.orientation_uncertainty_deg or math.inf)
    result.beyond_stated = result.beyond_stated or rot_deg > limit
    touching = _touching(loop)
    lost = set(configuration(config_name).used) - touching
    result.lost_fingers = sorted({*result.lost_fingers, *lost})
    result.held = not result.lost_fingers
    result.dropped = result.dropped or len(touching) < 2


def _run_transition(loop, transition: Transition, result: CellResult) -> None:
    """Switch to the goal at zero twist (10 ms chunks until settled), then its motion."""
    start = np.array(loop.scene.object_state().position_m)
    controller = loop.controller
    estimate = controller.object_pose_G.translation.copy()
    planned = controller.planned_centre_G(transition.goal)  # by the switch's stages
    result.planned_move_mm = 1e3 * float(np.linalg.norm(planned - estimate))
    planned += start - estimate  # in the ground truth's terms
    t0 = loop.scene.time_s
    chunk_s = 5 * loop.dt_s
    traces = []
    while loop.scene.time_s - t0 < TRANSITION_TIMEOUT_S:
        trace = loop.run(np.zeros(6), chunk_s, mode=transition.goal)
        traces.append(trace)
        if any(trace.settled):
            k = trace.settled.index(True)
            result.transition_s = trace.t_s[k] - t0
            break
    result.centre_move_mm = 1e3 * float(np.linalg.norm(traces[-1].position_G[-1] - planned))
    result.statuses = _statuses(*traces)
    _checkpoint(loop, traces[-1], transition.goal, result)
    if result.transition_s is not None:
        _run_motion(loop, transition.motion, result)


def run_cell(ball: Ball, cell: Cell) -> CellResult:
    """Run one cell from a fresh settled grasp; a controller that cannot be built is reported."""
    from rollerctl.sim.lockstep import Lockstep  # PyBullet only where a cell runs

    t = time.perf_counter()
    kind = "motion" if isinstance(cell, Motion) else "transition"
    result = CellResult(ball, cell.name, kind)
    start = cell.configuration if isinstance(cell, Motion) else cell.source
    try:
        loop = Lockstep(start, ball.radius_m, ball.mass_kg, friction=ball.friction)
    except RollerctlError as error:
        result.outcome = f"no controller: {error}"
        result.wall_s = time.perf_counter() - t
        return result
    try:
        loop.run(np.zeros(6), SETTLE_S)
        if isinstance(cell, Motion):
            _run_motion(loop, cell, result)
        else:
            _run_transition(loop, cell, result)
    except RollerctlError as error:
        result.outcome = f"error: {type(error).__name__}: {error}"
    finally:
        loop.scene.close()
    result.wall_s = time.perf_counter() - t
    return result


# --------------------------------------------------------------------------- the matrix
def run_matrix(
    balls: Iterable[Ball],
    cells: Iterable[Cell],
    jobs: int = 1,
    on_result: Callable[[int, int, CellResult], None] | None = None,
) -> list[CellResult]:
    """Every cell for every ball, in ``jobs`` worker processes; results in task order.

    Args:
        balls: the spheres.
        cells: motions and transitions.
        jobs: worker processes (1: in this process).
        on_result: called as ``(done, total, result)`` when each cell finishes.
    """
    tasks = [(b, c) for b in balls for c in cells]
    results: list[CellResult | None] = [None] * len(tasks)

    def finished(done_results: Iterator[tuple[int, CellResult]]) -> None:
        for done, (index, result) in enumerate(done_results, 1):
            results[index] = result
            if on_result is not None:
                on_result(done, len(tasks), result)

    if jobs <= 1:
        finished(map(_indexed_task, enumerate(tasks)))
    else:
        # spawn: a fresh interpreter per worker, no PyBullet or solver state forked.
        with multiprocessing.get_context("spawn").Pool(jobs) as pool:
            finished(pool.imap_unordered(_indexed_task, list(enumerate(tasks))))
    return [r for r in results if r is not None]


def _indexed_task(indexed: tuple[int, tuple[Ball, Cell]]) -> tuple[int, CellResult]:
    index, (ball, cell) = indexed
    return index, run_cell(ball, cell)
