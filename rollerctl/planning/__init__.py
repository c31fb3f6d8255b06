"""Orientation goals: plans of transitions and motions, and their closed-loop execution.

Pure, no I/O. :mod:`~rollerctl.planning.segments` says what a plan is made of,
:mod:`~rollerctl.planning.goals` what a user asks for, :mod:`~rollerctl.planning.transitions`
and :mod:`~rollerctl.planning.motions` which segments a plan may use (measured tables),
:mod:`~rollerctl.planning.effects` what each segment does to the object by the model,
:mod:`~rollerctl.planning.decomposition` the closed-form rotation amounts,
:mod:`~rollerctl.planning.planner` the search, :mod:`~rollerctl.planning.executor` the
closed loop around it.
"""

from rollerctl.planning.decomposition import decompose, rotation_about, wrap_rad
from rollerctl.planning.effects import (
    GraspState,
    SegmentEffect,
    TransitionModel,
    apply,
    motion_effect,
    predict_transition,
    predict_transitions,
)
from rollerctl.planning.executor import (
    ExecutionState,
    ExecutorOutput,
    ExecutorSettings,
    GoalExecutor,
    Observation,
)
from rollerctl.planning.goals import (
    FaceUpGoal,
    Goal,
    OrientationGoal,
    target_position_G,
    target_rotation_G,
)
from rollerctl.planning.motions import (
    AVOIDED_MOTIONS,
    CENTRE_SPEED_M_S,
    MOTION_AXES,
    ROTATION_RATE_RAD_S,
    WORKING_CENTRES,
)
from rollerctl.planning.planner import Planner, PlannerSettings
from rollerctl.planning.segments import AXES_G, Centre, Motion, Plan, Segment, Transition
from rollerctl.planning.transitions import ALLOWED_TRANSITIONS, AVOIDED_TRANSITIONS

__all__ = [
    "ALLOWED_TRANSITIONS",
    "AVOIDED_MOTIONS",
    "AVOIDED_TRANSITIONS",
    "AXES_G",
    "CENTRE_SPEED_M_S",
    "MOTION_AXES",
    "ROTATION_RATE_RAD_S",
    "WORKING_CENTRES",
    "Centre",
    "ExecutionState",
    "ExecutorOutput",
    "ExecutorSettings",
    "FaceUpGoal",
    "Goal",
    "GoalExecutor",
    "GraspState",
    "Motion",
    "Observation",
    "OrientationGoal",
    "Plan",
    "Planner",
    "PlannerSettings",
    "Segment",
    "SegmentEffect",
    "Transition",
    "TransitionModel",
    "apply",
    "decompose",
    "motion_effect",
    "predict_transition",
    "predict_transitions",
    "rotation_about",
    "target_position_G",
    "target_rotation_G",
    "wrap_rad",
]
