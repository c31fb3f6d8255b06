"""The executor: a plan run closed loop on the object estimate, re-planned between segments.

Pure: :meth:`GoalExecutor.step` takes what the controller knows now (an
:class:`Observation`: its estimate, or a measured pose when one is available, the
configuration in force, a fault) and returns the twist and configuration to command with
the goal's state (:class:`ExecutorOutput`). The process around it (a lockstep test, a Zenoh
client) owns the clock and the wire.

A transition runs until its configuration is in force. A motion turns toward the
orientation the model gives for it from where it started: the rotation rate is the planned
one far from the end and proportional to what is left near it (never past it); it ends
when the rest about its axis is below ``stop_rad``. After every segment the rest of the goal
is re-planned from the estimate; the goal succeeds when the plan is empty (within its
tolerance, in its final configuration). It aborts, with the reason, on a controller fault,
a configuration not in force, a segment past its time, no progress, no plan, or too many
segments: never a silent stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
import pinocchio as pin

from rollerctl.exceptions import PlanningError
from rollerctl.planning.decomposition import rotation_about
from rollerctl.planning.goals import Goal, OrientationGoal, target_rotation_G
from rollerctl.planning.planner import Planner
from rollerctl.planning.segments import Motion, Plan, Segment, Transition

__all__ = ["ExecutionState", "ExecutorOutput", "ExecutorSettings", "GoalExecutor", "Observation"]


class ExecutionState(Enum):
    """Where a goal stands."""

    ACTIVE = "active"
    SUCCEEDED = "succeeded"
    ABORTED = "aborted"


@dataclass(frozen=True)
class Observation:
    """What the executor is fed each tick.

    Attributes:
        time_s: the clock [s].
        object_pose_G: the object pose: the controller's estimate, or a measurement.
        active: the configuration in force (a transition's source while it runs).
        fault: the controller's fault, if any (a lost object).
        settled: the controller's transition has no stage left (centring, seating).
    """

    time_s: float
    object_pose_G: pin.SE3
    active: str
    fault: str | None = None
    settled: bool = True


@dataclass(frozen=True)
class ExecutorOutput:
    """What to command now, and the goal's state.

    Attributes:
        twist_G: the object twist to command [m/s, rad/s], of its centre in G.
        mode: the configuration to command.
        state: active, succeeded or aborted.
        reason: why it ended (empty while active).
        plan: the plan being run (the latest re-plan).
        segment: how many segments have run (the running one is the first of ``plan``).
        remaining_rad: angle from the estimate to the goal [rad].
    """

    twist_G: np.ndarray
    mode: str
    state: ExecutionState
    reason: str
    plan: Plan | None
    segment: int
    remaining_rad: float


@dataclass(frozen=True)
class ExecutorSettings:
    """Profile, stop and abort thresholds of the executor (units in the names)."""

    approach_gain_1_s: float = 3.0  # rate = gain × rest near a motion's end
    min_rate_rad_s: float = 0.03  # ... but not below this
    stop_rad: float = math.radians(0.1)  # a motion ends with this much left about its axis
    timeout_factor: float = 2.0  # a segment may take this × its predicted time ...
    timeout_margin_s: float = 2.0  # ... plus this
    stall_s: float = 1.5  # a motion aborts when its rest has not shrunk for this long ...
    stall_rad: float = math.radians(0.5)  # ... by this much
    #: A goal aborts after this many segments (a plan has at most 7: the rest is room for
    #: corrections of what the estimate sees after it).
    max_segments: int = 24


class GoalExecutor:
    """One goal, from its first step to success or abort.

    The running segment is always the first of the latest plan: every segment that ends
    is followed by a re-plan of the rest from the estimate.
    """

    def __init__(
        self, planner: Planner, goal: Goal, settings: ExecutorSettings | None = None
    ) -> None:
        self.planner = planner
        self.goal = goal
        self.settings = settings or ExecutorSettings()
        self.target_R: np.ndarray | None = None
        #: The configuration to end in: the goal's, or the one in force at the first step.
        self.final_configuration: str | None = goal.final_configuration
        self.plan: Plan | None = None
        #: The segments run so far, in order, each with the estimate's pose at its end.
        self.done: list[tuple[Segment, pin.SE3]] = []
        self._mode: str | None = None
        self._segment_start_s = 0.0
        self._motion_target_R: np.ndarray | None = None
        self._best_rest_rad = math.inf
        self._progress_s = 0.0
        self._final: ExecutorOutput | None = None

    def step(self, obs: Observation) -> ExecutorOutput:
        """What to command after observing ``obs`` (after the end: the final output)."""
        if self._final is not None:
            return self._final
        if self._mode is None:
            self._mode = obs.active
            self.final_configuration = self.final_configuration or obs.active
        if obs.fault is not None:
            return self._end(obs, ExecutionState.ABORTED, f"controller fault: {obs.fault}")
        if self.plan is None:
            try:
                self.target_R = target_rotation_G(
                    self.goal, obs.object_pose_G.rotation, self.planner.shape
                )
            except PlanningError as exc:
                return self._end(obs, ExecutionState.ABORTED, str(exc))
            return self._replan(obs)
        segment = self.plan.segments[0]
        limit_s = self._limit_s(segment)
        if obs.time_s - self._segment_start_s > limit_s:
            reason = f"{segment.describe()}: timeout after {limit_s:.1f} s"
            return self._end(obs, ExecutionState.ABORTED, reason)
        if isinstance(segment, Transition):
            self._mode = segment.to
            if obs.active == segment.to and obs.settled:
                return self._segment_done(obs, segment)
            return self._output(obs, np.zeros(6))
        return self._motion(obs, segment)

    def _motion(self, obs: Observation, motion: Motion) -> ExecutorOutput:
        s = self.settings
        if obs.active != motion.configuration:
            reason = f"{motion.describe()}: {obs.active} in force, not {motion.configuration}"
            return self._end(obs, ExecutionState.ABORTED, reason)
        if self._motion_target_R is None:
            self._motion_target_R = (
                rotation_about(motion.axis_G, motion.amount_rad) @ obs.object_pose_G.rotation
            )
        rest = pin.log3(self._motion_target_R @ obs.object_pose_G.rotation.T)
        rest_rad = float(rest @ motion.axis_G)
        if abs(rest_rad) <= s.stop_rad or rest_rad * motion.amount_rad < 0.0:
            return self._segment_done(obs, motion)
        if abs(rest_rad) < self._best_rest_rad - s.stall_rad:
            self._best_rest_rad, self._progress_s = abs(rest_rad), obs.time_s
        elif obs.time_s - self._progress_s > s.stall_s:
            reason = (
                f"{motion.describe()}: no progress for {s.stall_s:g} s, "
                f"{math.degrees(rest_rad):.1f}° left"
            )
            return self._end(obs, ExecutionState.ABORTED, reason)
        rate = min(
            self.planner.settings.rate_rad_s,
            max(s.min_rate_rad_s, s.approach_gain_1_s * abs(rest_rad)),
        )
        twist = np.zeros(6)
        twist[3:] = math.copysign(rate, rest_rad) * motion.axis_G
        return self._output(obs, twist)

    def _segment_done(self, obs: Observation, segment: Segment) -> ExecutorOutput:
        self.done.append((segment, pin.SE3(obs.object_pose_G)))
        out = self._replan(obs, self.plan.segments[1:] if self.plan else None)
        if out.state is ExecutionState.ACTIVE and len(self.done) >= self.settings.max_segments:
            reason = f"not reached after {len(self.done)} segments"
            return self._end(obs, ExecutionState.ABORTED, reason)
        return out

    def _replan(self, obs: Observation, route: tuple[Segment, ...] | None = None) -> ExecutorOutput:
        """Plan the rest from ``obs`` (along ``route`` if it still reaches the goal).

        Succeeds on an empty plan, aborts on none.
        """
        try:
            self.plan = self.planner.plan(
                obs.object_pose_G, obs.active, self._absolute_goal(), route
            )
        except PlanningError as exc:
            return self._end(obs, ExecutionState.ABORTED, str(exc))
        self._segment_start_s = self._progress_s = obs.time_s
        self._motion_target_R = None
        self._best_rest_rad = math.inf
        if not self.plan.segments:
            return self._end(obs, ExecutionState.SUCCEEDED, "goal reached")
        return self._output(obs, np.zeros(6))

    def _absolute_goal(self) -> OrientationGoal:
        """The goal as resolved at the start (a relative goal does not move with the object)."""
        q = pin.Quaternion(self.target_R)
        return OrientationGoal(
            (q.x, q.y, q.z, q.w),
            tolerance_rad=self.goal.tolerance_rad,
            final_configuration=self.final_configuration,
        )

    def _limit_s(self, segment: Segment) -> float:
        """The longest a segment may run [s]: its predicted duration, scaled, plus a margin."""
        s = self.settings
        configuration = self.plan.start_configuration if self.plan else ""
        predicted_s = self.planner.effect(segment, configuration).duration_s
        return s.timeout_factor * predicted_s + s.timeout_margin_s

    def _remaining_rad(self, obs: Observation) -> float:
        if self.target_R is None:
            return math.nan
        return float(np.linalg.norm(pin.log3(self.target_R @ obs.object_pose_G.rotation.T)))

    def _output(self, obs: Observation, twist_G: np.ndarray) -> ExecutorOutput:
        return ExecutorOutput(
            twist_G,
            self._mode or obs.active,
            ExecutionState.ACTIVE,
            "",
            self.plan,
            len(self.done),
            self._remaining_rad(obs),
        )

    def _end(self, obs: Observation, state: ExecutionState, reason: str) -> ExecutorOutput:
        self._final = ExecutorOutput(
            np.zeros(6),
            self._mode or obs.active,
            state,
            reason,
            self.plan,
            len(self.done),
            self._remaining_rad(obs),
        )
        return self._final
