"""What each segment does to the object pose, by the model.

A motion is an exact rotation about its axis of G through the object's centre, at the
planned rate. A transition's effect is predicted with the controller's own kinematic model:
the :class:`~rollerctl.control.Controller` drives a
:class:`~rollerctl.kinematic_plant.KinematicPlant` until the goal configuration is in force;
the plant's no-slip contacts are those the controller's transition roles press (a soft
finger where two pivots turn together: their torsional friction turns the object; point
contacts elsewhere: :func:`plant_contacts`). The object's rotation and its centre's
displacement over that run, and its duration, are the prediction, never written down.

A transition runs until the controller is settled (every stage of main's staged
transitions: centring, turn, seat, settle), so the centring and settling stages'
displacements are in the prediction: VVV → VVH ends at VVH's nominal centre, 5.5 mm toward
finger 3 (R 30 mm). What a transition does depends on where it starts (VVH → VVV turns the
ball 1.0° from VVH's nominal centre, 0.05° from the X axis), so each configuration's grasp is
the one the transitions reach from the home configuration's nominal grasp (breadth first
through the allowed pairs), moved to the configuration's working centre where it has one
(:data:`~rollerctl.planning.motions.WORKING_CENTRES`, :func:`predict_centring`: the
controller commanded what the executor commands), and every allowed pair is run from its
source's grasp: :func:`predict_transitions`, cached per home, pairs and sphere radius.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rollerctl.configurations import configuration, nominal_grasp
from rollerctl.contact import Sphere
from rollerctl.control import Controller, JointState, Target
from rollerctl.control.centre_hold import held_axes
from rollerctl.control.roles import Role, transition_roles
from rollerctl.exceptions import PlanningError
from rollerctl.grasp import ContactType
from rollerctl.kinematic_plant import RIGID_SETTINGS, KinematicPlant
from rollerctl.model import HandModel
from rollerctl.planning.decomposition import rotation_about
from rollerctl.planning.motions import CENTRE_SPEED_M_S, WORKING_CENTRES
from rollerctl.planning.segments import Centre, Motion

__all__ = [
    "CENTRE_STOP_M",
    "GraspState",
    "SegmentEffect",
    "TransitionModel",
    "apply",
    "centre_effect",
    "centre_twist",
    "motion_effect",
    "predict_centring",
    "predict_transition",
    "predict_transitions",
]

#: A centre move ends with less than this left [m] (on the estimate).
CENTRE_STOP_M = 2e-4
#: Near its end a centre move's speed is this gain × the rest [1/s] ...
CENTRE_GAIN_1_S = 5.0
#: ... but not below this [m/s].
CENTRE_MIN_SPEED_M_S = 5e-4

#: Controller roles whose fingers touch the object during a transition.
_TOUCHING = frozenset({Role.DRIVE, Role.DRIVE_TORSION, Role.DRIVE_POINT, Role.SUPPORT})


@dataclass(frozen=True)
class SegmentEffect:
    """The model's effect of one segment: object rotation and centre displacement, in G.

    Attributes:
        rotation_G: ΔR, left-multiplying the object orientation (R ← ΔR R).
        translation_G: Δp of the object's centre [m].
        duration_s: predicted duration [s].
    """

    rotation_G: np.ndarray
    translation_G: np.ndarray
    duration_s: float


def apply(effect: SegmentEffect, pose_G: pin.SE3) -> pin.SE3:
    """The object pose after the segment, from ``pose_G`` before it."""
    return pin.SE3(effect.rotation_G @ pose_G.rotation, pose_G.translation + effect.translation_G)


def motion_effect(motion: Motion, rate_rad_s: float) -> SegmentEffect:
    """A motion: the exact rotation about its axis through the centre, at ``rate_rad_s``."""
    return SegmentEffect(
        rotation_about(motion.axis_G, motion.amount_rad),
        np.zeros(3),
        abs(motion.amount_rad) / rate_rad_s,
    )


def centre_effect(centre: Centre, position_G: np.ndarray) -> SegmentEffect:
    """A centre move from ``position_G`` [m]: the exact translation on its pure axes.

    Its duration: the distance at the planned speed, plus the profiled end's time constant.
    """
    axes = held_axes(centre.configuration)
    shift = np.where(axes, np.asarray(centre.position_G) - position_G, 0.0)
    distance_m = float(np.linalg.norm(shift))
    duration_s = distance_m / CENTRE_SPEED_M_S + (1.0 / CENTRE_GAIN_1_S if distance_m else 0.0)
    return SegmentEffect(np.eye(3), shift, duration_s)


@dataclass(frozen=True)
class GraspState:
    """A settled grasp in the model: configuration, joint angles, object pose in G."""

    configuration: str
    theta_rad: np.ndarray
    object_pose_G: pin.SE3

    @classmethod
    def nominal(cls, configuration: str, radius_m: float, model: HandModel) -> GraspState:
        """The configuration's nominal grasp of a sphere of ``radius_m`` [m]."""
        grasp = nominal_grasp(configuration, radius_m, model)
        return cls(configuration, grasp.q, pin.SE3(np.eye(3), grasp.object_position_G.copy()))


def plant_contacts(source: str, goal: str) -> dict[int, ContactType]:
    """The plant's no-slip contacts during ``source`` → ``goal`` (the physics, not the QP).

    The fingers the controller's transition roles press; point contacts, except that where
    two or more pivots turn together their fingers are soft: the contacts' torsional
    friction turns the ball with the pivots (measured: +89.8° about X in VVV → HHx), however
    lightly the controller's QP prices that spin. One pivot turning alone (finger 3 into
    VVH) does not turn the ball against the other two contacts' friction (measured 0.1°).
    """
    letters = configuration(source).roles, configuration(goal).roles
    roles = transition_roles(source, goal)
    pressed = [i for i, r in roles.items() if r in _TOUCHING]
    turning = [i for i in pressed if letters[0][i] is not None and letters[0][i] != letters[1][i]]
    soft = set(turning) if len(turning) >= 2 else set()
    return {i: ContactType.SOFT if i in soft else ContactType.POINT for i in pressed}


def _closed_loop(
    state: GraspState,
    goal: str,
    radius_m: float,
    model: HandModel,
    twist_of: Callable[[pin.SE3], np.ndarray | None],
    what: str,
    dt_s: float,
    timeout_s: float,
) -> tuple[SegmentEffect, GraspState]:
    """Run the controller on the kinematic plant from ``state``, toward ``goal``.

    Each tick ``twist_of(estimate)`` gives the twist to command, or None when the segment is
    done (asked only once ``goal`` is settled). The effect is the plant's (the model's
    object), from the start to that tick.
    """
    source = state.configuration
    shape = Sphere(radius_m)
    start_G = pin.SE3(state.object_pose_G)
    controller = Controller(
        model, source, object_pose_G=start_G, shape=shape, settings=RIGID_SETTINGS
    )
    plant = KinematicPlant(model, shape, state.theta_rad, start_G)
    types = plant_contacts(source, goal)
    q_dot = np.zeros(9)
    twist = np.zeros(6)
    for k in range(round(timeout_s / dt_s) + 1):
        if controller.settled and controller.active == goal:
            twist = twist_of(controller.object_pose_G)
            if twist is None:
                end_G = plant.object_pose_G
                effect = SegmentEffect(
                    end_G.rotation @ start_G.rotation.T,
                    end_G.translation - start_G.translation,
                    k * dt_s,
                )
                return effect, GraspState(goal, plant.theta_rad.copy(), pin.SE3(end_G))
        command, diag = controller.step(
            JointState(plant.theta_rad, q_dot), Target(twist, goal), dt_s, dt_s
        )
        if diag.status != "solved":
            raise PlanningError(f"{what}: the controller's tick gave {diag.status!r}")
        q_dot = command.velocity_rad_s
        plant.step(q_dot, dt_s, types)
    raise PlanningError(f"{what}: not done after {timeout_s:g} s (model)")


def predict_transition(
    state: GraspState,
    goal: str,
    radius_m: float,
    model: HandModel,
    dt_s: float = 0.01,
    timeout_s: float = 6.0,
) -> tuple[SegmentEffect, GraspState]:
    """The effect of the transition from ``state`` to ``goal``, and the grasp it leaves.

    Zero twist until the controller says the goal is settled (every stage of the
    transition done: centring, turn, seat, settle).

    Args:
        state: the grasp the transition starts from.
        goal: the configuration to go to.
        radius_m: sphere radius [m].
        model: the hand model.
        dt_s: the closed loop's tick [s].
        timeout_s: longest run [s] before the prediction is given up.

    Raises:
        PlanningError: the goal configuration was not settled within ``timeout_s``, or the
            controller did not solve a tick.
    """
    what = f"{state.configuration} → {goal}"
    return _closed_loop(state, goal, radius_m, model, lambda _: None, what, dt_s, timeout_s)


def predict_centring(
    state: GraspState,
    position_G: np.ndarray,
    radius_m: float,
    model: HandModel,
    dt_s: float = 0.01,
    timeout_s: float = 6.0,
) -> tuple[SegmentEffect, GraspState]:
    """The effect of a :class:`~rollerctl.planning.segments.Centre` move from ``state``.

    The controller is commanded what the executor commands
    (:func:`centre_twist`) until its estimate is within :data:`CENTRE_STOP_M` of
    ``position_G`` on the configuration's pure axes.
    """
    axes = held_axes(state.configuration)

    def twist_of(estimate_G: pin.SE3) -> np.ndarray | None:
        error = np.where(axes, position_G - estimate_G.translation, 0.0)
        if np.linalg.norm(error) <= CENTRE_STOP_M:
            return None
        return centre_twist(error, CENTRE_SPEED_M_S)

    what = f"{state.configuration} centre"
    return _closed_loop(
        state, state.configuration, radius_m, model, twist_of, what, dt_s, timeout_s
    )


def centre_twist(error_G: np.ndarray, speed_m_s: float) -> np.ndarray:
    """The twist [m/s, rad/s] (6, G) that moves the centre by ``error_G`` [m]: profiled.

    The planned speed far from the end, :data:`CENTRE_GAIN_1_S` × the rest near it (never
    below :data:`CENTRE_MIN_SPEED_M_S`), never past it.
    """
    distance_m = float(np.linalg.norm(error_G))
    twist = np.zeros(6)
    if distance_m > 0.0:
        speed = min(speed_m_s, max(CENTRE_MIN_SPEED_M_S, CENTRE_GAIN_1_S * distance_m))
        twist[:3] = speed * error_G / distance_m
    return twist


@dataclass(frozen=True)
class TransitionModel:
    """What the model predicts for the allowed transitions, from the home grasp on.

    Attributes:
        transitions: (source, goal) → the transition's effect from the grasp it starts in.
        centres: configuration → (the working centre [m] (G), the effect of the
            :class:`~rollerctl.planning.segments.Centre` move to it from where the
            transition into the configuration leaves the centre) (``WORKING_CENTRES``).
    """

    transitions: dict[tuple[str, str], SegmentEffect]
    centres: dict[str, tuple[np.ndarray, SegmentEffect]]


@functools.lru_cache(maxsize=32)
def predict_transitions(
    home: str, pairs: tuple[tuple[str, str], ...], radius_m: float
) -> TransitionModel:
    """The effect of each pair reachable from ``home``'s nominal grasp (cached).

    Breadth first: each configuration's grasp is the one the first transition into it
    leaves, moved to its working centre where it has one; every pair is run from its
    source's grasp.

    Args:
        home: the configuration whose nominal grasp the hand starts from.
        pairs: the allowed (source, goal) pairs; those not reachable from ``home`` are left
            out of the result.
        radius_m: sphere radius [m].
    """
    model = HandModel()
    states = {home: GraspState.nominal(home, radius_m, model)}
    queue = [home]
    effects: dict[tuple[str, str], SegmentEffect] = {}
    centres: dict[str, tuple[np.ndarray, SegmentEffect]] = {}
    while queue:
        source = queue.pop(0)
        for a, b in pairs:
            if a != source:
                continue
            effects[(a, b)], reached = predict_transition(states[a], b, radius_m, model)
            if b in states:
                continue
            if b in WORKING_CENTRES:
                centre_G = nominal_grasp(WORKING_CENTRES[b][0], radius_m, model).object_position_G
                effect, reached = predict_centring(reached, centre_G, radius_m, model)
                centres[b] = (centre_G.copy(), effect)
            states[b] = reached
            queue.append(b)
    return TransitionModel(effects, centres)
