"""What each segment does to the object pose, by the model.

A motion is an exact rotation about its axis of G through the object's centre, at the
planned rate. A transition's effect is predicted with the controller's own kinematic model:
the :class:`~rollerctl.control.Controller` drives a
:class:`~rollerctl.kinematic_plant.KinematicPlant` until the goal configuration is in force;
the plant's no-slip contacts are those the controller's transition roles press (a soft
finger where two pivots turn together: their torsional friction turns the object; point
contacts elsewhere: :func:`plant_contacts`). The object's rotation and its centre's
displacement over that run, and its duration, are the prediction, never written down.

What a transition does depends on where it starts: VVH → VVV turns the ball 1.2° from
VVH's nominal grasp (the ball 6 mm toward finger 3) but not from the grasp VVV → VVH
leaves (the ball where VVV held it). So each configuration's grasp is the one the
transitions reach from the home configuration's nominal grasp (breadth first through the
allowed pairs), and every allowed pair is run from its source's grasp:
:func:`predict_transitions`, cached per home, pairs and sphere radius.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rollerctl.configurations import configuration, nominal_grasp
from rollerctl.contact import Sphere
from rollerctl.control import Controller, JointState, Target
from rollerctl.control.roles import Role, transition_roles
from rollerctl.exceptions import PlanningError
from rollerctl.grasp import ContactType
from rollerctl.kinematic_plant import KinematicPlant
from rollerctl.model import HandModel
from rollerctl.planning.decomposition import rotation_about
from rollerctl.planning.segments import Motion

__all__ = [
    "GraspState",
    "SegmentEffect",
    "apply",
    "motion_effect",
    "predict_transition",
    "predict_transitions",
]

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


def predict_transition(
    state: GraspState,
    goal: str,
    radius_m: float,
    model: HandModel,
    dt_s: float = 0.01,
    timeout_s: float = 6.0,
) -> tuple[SegmentEffect, GraspState]:
    """The effect of the transition from ``state`` to ``goal``, and the grasp it leaves.

    Args:
        state: the grasp the transition starts from.
        goal: the configuration to go to.
        radius_m: sphere radius [m].
        model: the hand model.
        dt_s: the closed loop's tick [s].
        timeout_s: longest run [s] before the prediction is given up.

    Raises:
        PlanningError: the goal configuration was not in force within ``timeout_s``, or the
            controller did not solve a tick.
    """
    source = state.configuration
    shape = Sphere(radius_m)
    start_G = pin.SE3(state.object_pose_G)
    controller = Controller(model, source, object_pose_G=start_G, shape=shape)
    plant = KinematicPlant(model, shape, state.theta_rad, start_G)
    types = plant_contacts(source, goal)
    q_dot = np.zeros(9)
    target = Target(np.zeros(6), goal)
    for k in range(1, round(timeout_s / dt_s) + 1):
        command, diag = controller.step(JointState(plant.theta_rad, q_dot), target, dt_s, dt_s)
        if diag.status != "solved":
            raise PlanningError(f"{source} → {goal}: the controller's tick gave {diag.status!r}")
        q_dot = command.velocity_rad_s
        plant.step(q_dot, dt_s, types)
        if diag.active and getattr(controller, "settled", True):  # every stage done
            end_G = plant.object_pose_G
            effect = SegmentEffect(
                end_G.rotation @ start_G.rotation.T,
                end_G.translation - start_G.translation,
                k * dt_s,
            )
            return effect, GraspState(goal, plant.theta_rad.copy(), pin.SE3(end_G))
    raise PlanningError(f"{source} → {goal}: not in force after {timeout_s:g} s (model)")


@functools.lru_cache(maxsize=32)
def predict_transitions(
    home: str, pairs: tuple[tuple[str, str], ...], radius_m: float
) -> dict[tuple[str, str], SegmentEffect]:
    """The effect of each pair reachable from ``home``'s nominal grasp (cached).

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
    while queue:
        source = queue.pop(0)
        for a, b in pairs:
            if a != source:
                continue
            effects[(a, b)], reached = predict_transition(states[a], b, radius_m, model)
            if b not in states:
                states[b] = reached
                queue.append(b)
    return effects
