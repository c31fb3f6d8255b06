"""The executor: a plan run closed loop on the object estimate, re-planned between segments.

Pure: :meth:`GoalExecutor.step` takes what the controller knows now (an
:class:`Observation`: its estimate, or a measured pose when one is available, the
configuration in force, a fault) and returns the twist and configuration to command with
the goal's state (:class:`ExecutorOutput`). The process around it (a lockstep test, a Zenoh
client) owns the clock and the wire.

A transition runs until its configuration is in force and settled. A centre move runs
along the configuration's pure translations until the estimate's centre is within
``CENTRE_STOP_M`` of its target (profiled like a motion). A motion turns toward the
orientation the model gives for it from where it started: the rotation rate is the planned
one far from the end and proportional to what is left near it (never past it); it ends
when the rest about its axis is below ``stop_rad``. After every segment the rest of the goal
is re-planned from the estimate, each transition predicted by its latest run in this goal
as the pose saw it (:attr:`GoalExecutor.observed`) once it has run; the goal succeeds when
the plan is empty (within its tolerance, in its final configuration). It aborts, with the
reason, on a controller fault, a configuration not in force, a segment past its time, no
progress, no plan, or too many segments: never a silent stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
import pinocchio as pin

from rollerctl.control.centre_hold import held_axes
from rollerctl.exceptions import PlanningError, UnsupportedGoal
from rollerctl.planning.decomposition import rotation_about
from rollerctl.planning.effects import CENTRE_STOP_M, SegmentEffect, centre_twist
from rollerctl.planning.goals import (
    Goal,
    OrientationGoal,
    target_position_G,
    target_rotation_G,
)
from rollerctl.planning.motions import CENTRE_SPEED_M_S
from rollerctl.planning.planner import Planner
from rollerctl.planning.segments import Centre, Motion, Plan, Segment, Transition

__all__ = ["ExecutionState", "ExecutorOutput", "ExecutorSettings", "GoalExecutor", "Observation"]


class ExecutionState(Enum):
    """Where a goal stands."""

    ACTIVE = "active"
    SUCCEEDED = "succeeded"
    ABORTED = "aborted"
    CANCELED = "canceled"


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
        remaining_m: distance from the estimated centre to the goal's [m] (0: no centre
            goal).
        time_left_s: the plan's predicted time less the running segment's elapsed time [s].
        bad_goal: the goal itself was refused (it does not apply to this object or hand).
    """

    twist_G: np.ndarray
    mode: str
    state: ExecutionState
    reason: str
    plan: Plan | None
    segment: int
    remaining_rad: float
    remaining_m: float = 0.0
    time_left_s: float = 0.0
    bad_goal: bool = False


@dataclass(frozen=True)
class ExecutorSettings:
    """Profile, stop and abort thresholds of the executor (units in the names)."""

    approach_gain_1_s: float = 3.0  # rate = gain × rest near a motion's end
    min_rate_rad_s: float = 0.03  # ... but not below this
    stop_rad: float = math.radians(0.1)  # a motion ends with this much left about its axis
    timeout_factor: float = 2.0  # a segment may take this × its predicted time ...
    timeout_margin_s: float = 2.0  # ... plus this
    stall_s: float = 1.5  # a motion aborts when its rest has not shrunk for this long ...
    stall_rad: float = math.radians(0.5)  # ... by this much (a motion)
    stall_m: float = 5e-4  # ... by this much (a centre move)
    #: A re-plan in the final configuration within this of the goal [rad] that needs a
    #: transition succeeds instead (:meth:`GoalExecutor._at_the_floor`).
    round_trip_floor_rad: float = math.radians(1.0)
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
        self.target_p: np.ndarray | None = None
        #: The configuration to end in: the goal's, or the one in force at the first step.
        self.final_configuration: str | None = goal.final_configuration
        self.plan: Plan | None = None
        #: The segments run so far, in order, each with the estimate's pose at its end.
        self.done: list[tuple[Segment, pin.SE3]] = []
        #: (source, goal) → the latest run of that transition as the pose saw it: every
        #: re-plan predicts the pair by it instead of the model (:meth:`Planner.plan`).
        self.observed: dict[tuple[str, str], SegmentEffect] = {}
        self._mode: str | None = None
        self._segment_start_s = 0.0
        self._segment_start_G = pin.SE3.Identity()
        self._motion_target_R: np.ndarray | None = None
        self._best_rest = math.inf  # the smallest rest of the running segment [rad or m]
        self._progress_s = 0.0
        self._final: ExecutorOutput | None = None
        self._last: Observation | None = None  # the latest observation

    def step(self, obs: Observation) -> ExecutorOutput:
        """What to command after observing ``obs`` (after the end: the final output)."""
        if self._final is not None:
            return self._final
        self._last = obs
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
                return self._end(obs, ExecutionState.ABORTED, f"bad goal: {exc}", bad_goal=True)
            self.target_p = target_position_G(self.goal, obs.object_pose_G.translation)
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
        if isinstance(segment, Centre):
            return self._centre(obs, segment)
        return self._motion(obs, segment)

    def _centre(self, obs: Observation, centre: Centre) -> ExecutorOutput:
        s = self.settings
        if obs.active != centre.configuration:
            reason = f"{centre.describe()}: {obs.active} in force, not {centre.configuration}"
            return self._end(obs, ExecutionState.ABORTED, reason)
        error = np.where(
            held_axes(centre.configuration),
            np.asarray(centre.position_G) - obs.object_pose_G.translation,
            0.0,
        )
        rest_m = float(np.linalg.norm(error))
        if rest_m <= CENTRE_STOP_M:
            return self._segment_done(obs, centre)
        if rest_m < self._best_rest - s.stall_m:
            self._best_rest, self._progress_s = rest_m, obs.time_s
        elif obs.time_s - self._progress_s > s.stall_s:
            reason = (
                f"{centre.describe()}: no progress for {s.stall_s:g} s, {1e3 * rest_m:.1f} mm left"
            )
            return self._end(obs, ExecutionState.ABORTED, reason)
        return self._output(obs, centre_twist(error, CENTRE_SPEED_M_S))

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
        if abs(rest_rad) < self._best_rest - s.stall_rad:
            self._best_rest, self._progress_s = abs(rest_rad), obs.time_s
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
        if isinstance(segment, Transition) and self.plan is not None:
            start = self._segment_start_G
            self.observed[(self.plan.start_configuration, segment.to)] = SegmentEffect(
                obs.object_pose_G.rotation @ start.rotation.T,
                obs.object_pose_G.translation - start.translation,
                obs.time_s - self._segment_start_s,
            )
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
                obs.object_pose_G, obs.active, self._absolute_goal(), route, self.observed
            )
        except UnsupportedGoal as exc:
            return self._end(obs, ExecutionState.ABORTED, f"bad goal: {exc}", bad_goal=True)
        except PlanningError as exc:
            return self._end(obs, ExecutionState.ABORTED, str(exc))
        self._segment_start_s = self._progress_s = obs.time_s
        self._segment_start_G = pin.SE3(obs.object_pose_G)
        self._motion_target_R = None
        self._best_rest = math.inf
        if not self.plan.segments:
            return self._end(obs, ExecutionState.SUCCEEDED, "goal reached")
        if self._at_the_floor(obs):
            self.plan = Plan((), obs.active, 0.0, self._remaining_rad(obs))
            floor = math.degrees(self.settings.round_trip_floor_rad)
            reason = f"goal reached within {floor:g}° (the rest needs a transition round trip)"
            return self._end(obs, ExecutionState.SUCCEEDED, reason)
        return self._output(obs, np.zeros(6))

    def _at_the_floor(self, obs: Observation) -> bool:
        """Whether a re-plan would only chase the transitions' own unpredicted rotation.

        After some segments, in the final configuration, within ``round_trip_floor_rad`` of
        the goal (and its centre within tolerance), a plan with a transition in it is a round
        trip (VVV → VVH → VVV) whose side rotations, 0.05–0.4° and not repeatable at that
        level, are the size of what it corrects: at R 20 mm such corrections looped
        (0.78° → 0.58° → 0.78° …) until the segment limit, and the limit fell in the middle
        of one (62° off).
        """
        plan = self.plan
        return (
            plan is not None
            and bool(self.done)
            and obs.active == self.final_configuration
            and any(isinstance(seg, Transition) for seg in plan.segments)
            and self._remaining_rad(obs) <= self.settings.round_trip_floor_rad
            and self._remaining_m(obs) <= getattr(self.goal, "position_tolerance_m", math.inf)
        )

    def _absolute_goal(self) -> OrientationGoal:
        """The goal as resolved at the start (a relative goal does not move with the object)."""
        q = pin.Quaternion(self.target_R)
        position = None if self.target_p is None else tuple(map(float, self.target_p))
        return OrientationGoal(
            (q.x, q.y, q.z, q.w),
            tolerance_rad=self.goal.tolerance_rad,
            final_configuration=self.final_configuration,
            position_G=position,
            position_tolerance_m=getattr(self.goal, "position_tolerance_m", 0.0),
        )

    def _limit_s(self, segment: Segment) -> float:
        """The longest a segment may run [s]: its predicted duration, scaled, plus a margin."""
        s = self.settings
        configuration = self.plan.start_configuration if self.plan else ""
        predicted_s = self.planner.effect(segment, configuration, self._segment_start_G).duration_s
        return s.timeout_factor * predicted_s + s.timeout_margin_s

    def _remaining_rad(self, obs: Observation) -> float:
        if self.target_R is None:
            return math.nan
        return float(np.linalg.norm(pin.log3(self.target_R @ obs.object_pose_G.rotation.T)))

    def _remaining_m(self, obs: Observation) -> float:
        if self.target_p is None:
            return 0.0
        return float(np.linalg.norm(self.target_p - obs.object_pose_G.translation))

    def _time_left_s(self, obs: Observation) -> float:
        if self.plan is None:
            return 0.0
        return max(self.plan.predicted_time_s - (obs.time_s - self._segment_start_s), 0.0)

    def _output(self, obs: Observation, twist_G: np.ndarray) -> ExecutorOutput:
        return ExecutorOutput(
            twist_G,
            self._mode or obs.active,
            ExecutionState.ACTIVE,
            "",
            self.plan,
            len(self.done),
            self._remaining_rad(obs),
            self._remaining_m(obs),
            self._time_left_s(obs),
        )

    def _end(
        self, obs: Observation, state: ExecutionState, reason: str, bad_goal: bool = False
    ) -> ExecutorOutput:
        self._final = ExecutorOutput(
            np.zeros(6),
            self._mode or obs.active,
            state,
            reason,
            self.plan,
            len(self.done),
            self._remaining_rad(obs),
            self._remaining_m(obs),
            0.0,
            bad_goal,
        )
        return self._final

    def stop(
        self,
        state: ExecutionState = ExecutionState.CANCELED,
        reason: str = "canceled",
        bad_goal: bool = False,
    ) -> ExecutorOutput:
        """End the goal now, from outside (zero twist): canceled, pre-empted, or aborted.

        Returns the final output (the existing one if the goal had already ended).
        """
        if self._final is not None:
            return self._final
        if self._last is None:
            nowhere = Observation(0.0, pin.SE3.Identity(), self._mode or "")
            out = self._end(nowhere, state, reason, bad_goal)
            self._final = out = ExecutorOutput(
                out.twist_G, out.mode, state, reason, None, 0, math.nan, math.nan, 0.0, bad_goal
            )
            return out
        return self._end(self._last, state, reason, bad_goal)
