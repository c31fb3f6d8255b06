"""The demo's goals section: orientation goals through ``rollerctl planner``, over Zenoh.

While the hand holds the ball in VVV, the demo sends :data:`GOALS` on ``cmd/goal`` one after
the other, each a rotation in G relative to where the ball is: +90° about Z, X and Y, then
an arbitrary orientation (roll 40°, pitch −30°, yaw 70°: 92° about (0.57, −0.01, 0.82)).
The planner plans and runs each goal through ``cmd/twist`` and ``cmd/mode``; the demo only
follows ``state/goal`` and judges the result on the sim's ground truth (``sim/object``):
the angle to the goal and the centre's move.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from rollerctl.messages import GoalCancel, GoalCommand, GoalFeedback, ObjectState
from rollerctl.transport import Keys, Latest, MessagePublisher

__all__ = [
    "BOUND_DEG",
    "BOUND_MM",
    "GOALS",
    "GoalResult",
    "render_goals_table",
    "run_goals",
    "write_goals_plot",
]

#: name → the relative turn as roll, pitch, yaw [°] (about X, Y, Z of G, as ``goto --rpy``).
GOALS: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("Z +90°", (0.0, 0.0, 90.0)),
    ("X +90°", (90.0, 0.0, 0.0)),
    ("Y +90°", (0.0, 90.0, 0.0)),
    ("rpy 40/-30/70", (40.0, -30.0, 70.0)),
)
#: A goal passes when the planner says succeeded and ground truth is within these.
BOUND_DEG = 3.0
BOUND_MM = 3.0
TIMEOUT_S = 90.0  # [s] per goal (Y +90°: about 17 s at real time)
POLL_S = 0.05  # [s]
RESEND_S = 0.5  # [s] the goal is re-sent until the planner accepts it


@dataclass
class GoalResult:
    """One goal as the demo saw it: the planner's word and ground truth's."""

    name: str
    rotation_deg: float  # the relative turn asked for
    state: str  # the planner's final state ("timeout" if none came)
    reason: str
    plan: list[str]  # the first plan's segments
    segments: int  # segments run
    time_s: float  # wall time, sent to ended
    error_deg: float  # ground truth to the goal
    centre_mm: float  # ground truth centre, end to start
    estimate_deg: float  # the planner's remaining angle (on the estimate) at the end
    series: dict[str, list] = field(default_factory=dict, repr=False)

    @property
    def passed(self) -> bool:
        """Succeeded, and within the bounds against ground truth."""
        return (
            self.state == "succeeded" and self.error_deg <= BOUND_DEG and self.centre_mm <= BOUND_MM
        )


def _rotation(obj: ObjectState) -> np.ndarray:
    x, y, z, w = obj.orientation
    return pin.Quaternion(w, x, y, z).normalized().matrix()


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(float(np.linalg.norm(pin.log3(a @ b.T))))


def run_goals(session, keys: Keys, truth: Latest[ObjectState], progress) -> list[GoalResult]:
    """Send :data:`GOALS` in turn to the planner and follow each to its end.

    Args:
        session: an open Zenoh session.
        keys: the hand's keys.
        truth: the latest ``sim/object`` (ground truth).
        progress: prints one line of progress.
    """
    feedback = Latest(GoalFeedback, source=keys.state_goal)
    sub = session.declare_subscriber(keys.state_goal, feedback)
    pub = MessagePublisher(session, keys.cmd_goal)
    cancel = MessagePublisher(session, keys.cmd_goal_cancel)
    try:
        if not pub.wait_matching(5.0):
            raise SystemExit(f"demo: nothing subscribes to {keys.cmd_goal} (the planner)")
        results = []
        for k, (name, rpy_deg) in enumerate(GOALS, 1):
            relative_R = pin.rpy.rpyToMatrix(*np.radians(rpy_deg))
            progress(
                f"[goal {k}/{len(GOALS)}] {name}: {_angle_deg(relative_R, np.eye(3)):.1f}° ..."
            )
            result = _follow(pub, cancel, feedback, truth, f"demo-goal-{k}", name, relative_R)
            progress(
                f"{result.state} in {result.time_s:.1f} s, {result.segments} segments: "
                f"{result.error_deg:.2f}° and {result.centre_mm:.2f} mm off (ground truth)"
                + (f" ({result.reason})" if result.state != "succeeded" else "")
            )
            results.append(result)
        return results
    finally:
        sub.undeclare()


def _follow(
    pub: MessagePublisher,
    cancel: MessagePublisher,
    feedback: Latest[GoalFeedback],
    truth: Latest[ObjectState],
    goal_id: str,
    name: str,
    relative_R: np.ndarray,
) -> GoalResult:
    """Send one relative goal until accepted, sample it until it ends: its result."""
    q = pin.Quaternion(relative_R)
    goal = GoalCommand(id=goal_id, orientation=[q.x, q.y, q.z, q.w], frame="relative")
    first = truth.get()
    target_R = relative_R @ _rotation(first)
    series: dict[str, list] = {
        "t": [], "truth_deg": [], "estimate_deg": [], "segment": [], "running": [],
    }  # fmt: skip
    start = sent = time.monotonic()
    fb: GoalFeedback | None = None
    plan: list[str] = []
    pub.put(goal)
    while time.monotonic() - start < TIMEOUT_S:
        latest = feedback.get()
        accepted = latest is not None and latest.id == goal_id
        if accepted:
            fb = latest
            plan = plan or list(fb.plan)
        elif time.monotonic() - sent >= RESEND_S:
            goal.stamp = time.time()
            pub.put(goal)
            sent = time.monotonic()
        now = truth.get()
        series["t"].append(time.monotonic() - start)
        series["truth_deg"].append(_angle_deg(target_R, _rotation(now)))
        series["estimate_deg"].append(math.degrees(fb.remaining_rad) if fb else math.nan)
        series["segment"].append(fb.segments_done if fb else 0)
        series["running"].append(fb.running if fb else "")
        if fb is not None and fb.state in ("succeeded", "aborted", "canceled"):
            break
        time.sleep(POLL_S)
    else:
        cancel.put(GoalCancel(id=goal_id))
    last = truth.get()
    ended = fb is not None and fb.state in ("succeeded", "aborted", "canceled")
    return GoalResult(
        name=name,
        rotation_deg=_angle_deg(relative_R, np.eye(3)),
        state=fb.state if ended else "timeout",
        reason=fb.reason if ended else f"not done after {TIMEOUT_S:g} s: canceled",
        plan=plan,
        segments=fb.segments_done if fb else 0,
        time_s=time.monotonic() - start,
        error_deg=_angle_deg(target_R, _rotation(last)),
        centre_mm=1e3 * float(np.linalg.norm(np.subtract(last.position, first.position))),
        estimate_deg=math.degrees(fb.remaining_rad) if fb else math.nan,
        series=series,
    )


def render_goals_table(results: list[GoalResult]) -> str:
    """The goals' rows: the turn, the planner's end, time, errors on ground truth."""
    head = (
        f"{'goal':<12} {'turn':>7} {'state':<10} {'segments':>8} {'time':>7} "
        f"{'error':>7} {'centre':>8} {'estimate':>9}"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        lines.append(
            f"{r.name:<12} {r.rotation_deg:>6.1f}° {r.state:<10} {r.segments:>8} "
            f"{r.time_s:>5.1f} s {r.error_deg:>6.2f}° {r.centre_mm:>5.2f} mm "
            f"{r.estimate_deg:>8.2f}°"
        )
    lines.append(
        f"error and centre: ground truth (pass: succeeded, ≤ {BOUND_DEG:g}° and "
        f"≤ {BOUND_MM:g} mm); estimate: the planner's remaining angle"
    )
    return "\n".join(lines)


def _spans(series: dict[str, list]) -> list[tuple[int, int, str]]:
    """(first sample, last sample, the segment) of each segment the feedback named."""
    out: list[tuple[int, int, str]] = []
    for i, (count, running) in enumerate(zip(series["segment"], series["running"], strict=True)):
        if not running:
            continue
        if out and series["segment"][out[-1][0]] == count:
            out[-1] = (out[-1][0], i, out[-1][2])
        else:
            out.append((i, i, running))
    return out


def _short(segment: str) -> str:
    """A segment's text without its configuration and centre: "RZ +90.0°", "→ VVH", "centre"."""
    if "centre" in segment:
        return "centre"
    return segment.split(" ", 1)[1] if segment[:3].isalpha() else segment


def write_goals_plot(results: list[GoalResult], out: Path) -> Path:
    """Angle to the goal over time per goal (ground truth, the planner's estimate)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(4 * len(results), 3.0), squeeze=False)
    for ax, r in zip(axes[0], results, strict=True):
        t = r.series["t"]
        ax.plot(t, r.series["truth_deg"], label="ground truth")
        ax.plot(t, r.series["estimate_deg"], ls="--", label="planner (estimate)")
        for start, end, running in _spans(r.series):
            ax.axvline(t[start], color="0.8", lw=0.8, zorder=0)
            ax.text(
                0.5 * (t[start] + t[end]), 150.0, _short(running), rotation=90,
                ha="center", va="top", fontsize=6, color="0.4",
            )  # fmt: skip
        ax.set_yscale("log")
        ax.set_ylim(0.05, 200.0)
        ax.axhline(BOUND_DEG, color="r", lw=0.8, ls=":", label=f"{BOUND_DEG:g}°")
        ax.set_title(f"{r.name}: {r.state}, {r.error_deg:.2f}° in {r.time_s:.0f} s", fontsize=9)
        ax.set_xlabel("t [s] (grey: a segment starts)", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0, 0].set_ylabel("angle to the goal [°]", fontsize=8)
    axes[0, 0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path = out / "goals.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
