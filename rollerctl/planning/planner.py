"""The planner: a search over configuration sequences, the rotation amounts in closed form.

A plan is a path in the graph of allowed transitions (:mod:`rollerctl.planning.transitions`)
from the configuration in force to the final one, with motions
(:mod:`rollerctl.planning.motions`) in some of the configurations it visits. For each path
and each choice of at most three motion slots along it, the transitions' predicted rotations
(:mod:`rollerctl.planning.effects`) are fixed, and the motions' amounts solve

    R_goal R_0ᵀ = F_k Rot(u_m, θ_m) ⋯ F_1 Rot(u_1, θ_1) F_0
                = Rot(e_m, θ_m) ⋯ Rot(e_1, θ_1) · F_k ⋯ F_0,   e_i = (F_k ⋯ F_i) u_i,

by :func:`~rollerctl.planning.decomposition.decompose` (from a path VVV → VVH → VVV, the
Z-X-Z Euler angles). Among the solutions whose predicted error is within a fraction of the
goal's tolerance (a transition's small side rotation makes a one-motion plan inexact, not
useless), with no motion below the smallest and no idle A → B → A detour, the planner keeps
the one of least predicted time (transitions: their model duration; motions: angle / rate).
A re-plan given the rest of the running plan keeps its route while that still reaches the
goal. Pure: no I/O, no clock but the planning time it reports.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rollerctl.contact import ObjectShape, Sphere
from rollerctl.control.centre_hold import held_axes
from rollerctl.exceptions import NoPlan, UnsupportedGoal
from rollerctl.planning.decomposition import decompose
from rollerctl.planning.effects import (
    SegmentEffect,
    apply,
    centre_effect,
    motion_effect,
    predict_transitions,
)
from rollerctl.planning.goals import Goal, target_position_G, target_rotation_G
from rollerctl.planning.motions import MOTION_AXES, ROTATION_RATE_RAD_S
from rollerctl.planning.segments import AXES_G, Centre, Motion, Plan, Segment, Transition
from rollerctl.planning.transitions import ALLOWED_TRANSITIONS, allowed_from

__all__ = ["Planner", "PlannerSettings"]


@dataclass(frozen=True)
class PlannerSettings:
    """Bounds and rates of the search.

    Attributes:
        rate_rad_s: rotation speed of a motion [rad/s].
        max_segments: longest plan (transitions and motions).
        max_motions: most motions in a plan (three: any rotation).
        min_motion_rad: no plan has a motion smaller than this [rad] (above the executor's
            stop threshold, so that a re-plan does not repeat a finished motion).
        centre_tolerance_m: a plan moves the centre to a working centre only when it is
            further than this [m] from it.
        accept_fraction: largest predicted error of an accepted plan, as a fraction of the
            goal's tolerance.
        avoid: configurations a plan must not visit (VVH for a heavy or slippery object:
            its R_X leans on torsional friction).
    """

    rate_rad_s: float = ROTATION_RATE_RAD_S
    max_segments: int = 7
    max_motions: int = 3
    min_motion_rad: float = math.radians(0.25)
    centre_tolerance_m: float = 5e-4
    accept_fraction: float = 0.6
    avoid: frozenset[str] = frozenset()


@dataclass(frozen=True)
class _Candidate:
    segments: tuple[Segment, ...]
    time_s: float
    error_rad: float


class Planner:
    """Plans for one object: its transitions' effects predicted once, at construction."""

    def __init__(
        self,
        shape: ObjectShape,
        settings: PlannerSettings | None = None,
        home: str = "VVV",
    ) -> None:
        """Build the model: each allowed transition run once on the kinematic plant.

        Args:
            shape: the grasped object (a :class:`~rollerctl.contact.Sphere`).
            settings: the search's bounds and rates.
            home: the configuration whose nominal grasp the hand starts from (the grasps of
                the others are those the transitions reach from it).

        Raises:
            UnsupportedGoal: a shape other than a sphere (its transitions are not modelled).
            PlanningError: a transition's prediction failed.
        """
        if not isinstance(shape, Sphere):
            raise UnsupportedGoal(f"plans for a {type(shape).__name__}: only spheres so far")
        self.shape = shape
        self.settings = settings or PlannerSettings()
        self.home = home
        avoid = self.settings.avoid
        pairs = tuple((a, b) for (a, b) in ALLOWED_TRANSITIONS if a not in avoid and b not in avoid)
        model = predict_transitions(home, pairs, shape.radius_m)
        self.transitions: dict[tuple[str, str], SegmentEffect] = model.transitions
        #: configuration → (its working centre [m] (G), the centre move's model effect).
        self.centres: dict[str, tuple[np.ndarray, SegmentEffect]] = model.centres

    def effect(
        self,
        segment: Segment,
        configuration: str,
        pose_G: pin.SE3,
        observed: Mapping[tuple[str, str], SegmentEffect] | None = None,
    ) -> SegmentEffect:
        """The effect of ``segment`` from ``pose_G`` with ``configuration`` in force.

        A transition's is the one ``observed`` holds for its pair, else the model's.
        """
        if isinstance(segment, Transition):
            pair = (configuration, segment.to)
            return (observed or {}).get(pair) or self.transitions[pair]
        if isinstance(segment, Centre):
            return centre_effect(segment, pose_G.translation)
        return motion_effect(segment, self.settings.rate_rad_s)

    def predict(
        self,
        pose_G: pin.SE3,
        configuration: str,
        segments: tuple[Segment, ...],
        observed: Mapping[tuple[str, str], SegmentEffect] | None = None,
    ) -> list[pin.SE3]:
        """The object pose after each segment (``pose_G``: before the first).

        ``observed``: transitions' effects to use instead of the model's (:meth:`plan`).
        """
        out = []
        for s in segments:
            pose_G = apply(self.effect(s, configuration, pose_G, observed), pose_G)
            configuration = s.to if isinstance(s, Transition) else configuration
            out.append(pose_G)
        return out

    def plan(
        self,
        pose_G: pin.SE3,
        configuration: str,
        goal: Goal,
        route: tuple[Segment, ...] | None = None,
        observed: Mapping[tuple[str, str], SegmentEffect] | None = None,
    ) -> Plan:
        """The plan of least predicted time from ``pose_G`` in ``configuration`` to ``goal``.

        Args:
            pose_G: the object pose (estimate) in G.
            configuration: the configuration in force.
            goal: what to reach; its final configuration defaults to ``configuration``.
            route: the rest of the plan being run, if any. Its configurations and motion
                axes are kept, the amounts solved again, when that reaches the goal within
                its tolerance (a motion left out when it falls below the smallest): a
                re-plan does not switch routes over the estimate's fraction of a degree
                between segments. Otherwise, and without it, the full search.
            observed: (source, goal) → a transition's effect as seen on the object pose
                (the executor's record of the goal so far): used instead of the model's.
                What a transition does depends on the grasp it starts from (at R 20 mm the
                centre drifts along X, which no configuration here holds, and VVH → VVV
                turns the ball 0.5–0.8° where the model's nominal grasp says 0.24°); the
                grasp changes little within a goal, so the last effect seen predicts the
                next one better than the nominal grasp does.

        Raises:
            NoPlan: no allowed sequence within the settings' bounds reaches the goal.
            UnsupportedGoal: the goal does not apply to this object.
        """
        t0 = time.perf_counter()
        start_R = pose_G.rotation
        target_R = target_rotation_G(goal, start_R, self.shape)
        target_p = target_position_G(goal, pose_G.translation)
        final = goal.final_configuration or configuration
        if target_p is not None:
            self._check_reachable(target_p, pose_G.translation, final, goal.position_tolerance_m)
        initial_error = float(np.linalg.norm(pin.log3(target_R @ start_R.T)))
        if (
            configuration == final
            and initial_error <= goal.tolerance_rad
            and not self._centre_off(final, pose_G, target_p, goal.position_tolerance_m)
        ):
            return Plan((), configuration, 0.0, initial_error, time.perf_counter() - t0)
        best = None
        if route is not None:
            path = (configuration, *(s.to for s in route if isinstance(s, Transition)))
            slots = _route_slots(route)
            if path[-1] == final:
                subsets = [
                    c for m in range(len(slots) + 1) for c in itertools.combinations(slots, m)
                ]
                best = _fastest(
                    self._solve_path(path, start_R, target_R, goal.tolerance_rad, observed, subsets)
                )
        if best is None:
            accept_rad = self.settings.accept_fraction * goal.tolerance_rad
            best = _fastest(
                c
                for path in self._paths(configuration, final)
                for c in self._solve_path(path, start_R, target_R, accept_rad, observed)
            )
        if best is None:
            raise NoPlan(configuration, final, initial_error)
        segments = self._with_centres(
            best.segments, pose_G, configuration, target_p, goal.position_tolerance_m, observed
        )
        end = self.predict(pose_G, configuration, segments, observed)
        end_R = end[-1].rotation if end else start_R
        time_s = sum(
            self.effect(s, c, p, observed).duration_s
            for s, c, p in zip(
                segments,
                _configurations(configuration, segments),
                [pose_G, *end],
                strict=False,
            )
        )
        return Plan(
            segments,
            configuration,
            time_s,
            float(np.linalg.norm(pin.log3(target_R @ end_R.T))),
            time.perf_counter() - t0,
        )

    def _centre_off(
        self, configuration: str, pose_G: pin.SE3, target_G: np.ndarray | None, tol_m: float
    ) -> bool:
        """Whether the centre is further than ``tol_m`` from ``target_G`` on the pure axes."""
        if target_G is None:
            return False
        error = np.where(held_axes(configuration), target_G - pose_G.translation, 0.0)
        return bool(np.linalg.norm(error) > tol_m)

    @staticmethod
    def _check_reachable(
        target_G: np.ndarray, position_G: np.ndarray, final: str, tol_m: float
    ) -> None:
        """A centre goal moves only along ``final``'s pure translations (Table II).

        Raises:
            UnsupportedGoal: the goal asks for a move along another axis.
        """
        axes = held_axes(final)
        off = np.where(axes, 0.0, target_G - position_G)
        if np.linalg.norm(off) > tol_m:
            pure = ", ".join(f"T_{'XYZ'[k]}" for k in range(3) if axes[k]) or "none"
            raise UnsupportedGoal(
                f"centre goal {np.round(1e3 * target_G, 1).tolist()} mm: {final} moves the "
                f"centre only along {pure} ({1e3 * np.linalg.norm(off):.1f} mm off them)"
            )

    def _with_centres(
        self,
        segments: tuple[Segment, ...],
        pose_G: pin.SE3,
        configuration: str,
        target_G: np.ndarray | None,
        tol_m: float,
        observed: Mapping[tuple[str, str], SegmentEffect] | None,
    ) -> tuple[Segment, ...]:
        """``segments`` with the centre moves: to each working centre, and to the goal's.

        The working centre of a configuration (``WORKING_CENTRES``) is reached before its
        motions and its departure: first if the plan starts away from it, after each
        transition into it that is not the plan's last segment. The goal's centre last.
        """
        out: list[Segment] = []
        visits = _configurations(configuration, segments)
        pose = pin.SE3(pose_G)
        for k, (segment, active) in enumerate(zip(segments, visits, strict=True)):
            arriving = k > 0 and isinstance(segments[k - 1], Transition)
            if active in self.centres and (k == 0 or arriving):
                centre = Centre(active, tuple(map(float, self.centres[active][0])))
                if k > 0 or self._centre_off(
                    active, pose, self.centres[active][0], self.settings.centre_tolerance_m
                ):
                    out.append(centre)
                    pose = apply(self.effect(centre, active, pose), pose)
            out.append(segment)
            pose = apply(self.effect(segment, active, pose, observed), pose)
        final = Plan(segments, configuration, 0.0, 0.0).final_configuration
        if self._centre_off(final, pose, target_G, tol_m):
            out.append(Centre(final, tuple(map(float, target_G))))
        return tuple(out)

    def _paths(self, start: str, final: str) -> Iterator[tuple[str, ...]]:
        """Configuration sequences from ``start`` to ``final`` short enough for a plan."""
        s = self.settings
        stack: list[tuple[str, ...]] = [(start,)]
        while stack:
            path = stack.pop()
            if path[-1] == final:
                yield path
            if len(path) - 1 >= s.max_segments:
                continue
            for nxt in allowed_from(path[-1], s.avoid):
                if (path[-1], nxt) in self.transitions:
                    stack.append((*path, nxt))

    def _solve_path(
        self,
        path: tuple[str, ...],
        start_R: np.ndarray,
        target_R: np.ndarray,
        accept_rad: float,
        observed: Mapping[tuple[str, str], SegmentEffect] | None,
        choices: list[tuple[tuple[int, str], ...]] | None = None,
    ) -> Iterator[_Candidate]:
        """The plans along ``path`` within ``accept_rad``, for each choice of motion slots.

        A slot is (visit index in ``path``, axis); ``choices`` default: every choice within
        the settings' bounds. ``observed``: as in :meth:`plan`.
        """
        s = self.settings
        n_transitions = len(path) - 1
        effects = [
            self.effect(Transition(b), a, pin.SE3.Identity(), observed)
            for a, b in itertools.pairwise(path)
        ]
        transition_time_s = sum(e.duration_s for e in effects)
        # after[i]: the product of the transitions after visit i (F_k ⋯ F_{i+1})
        after = [np.eye(3)] * len(path)
        for i in range(len(path) - 2, -1, -1):
            after[i] = after[i + 1] @ effects[i].rotation_G
        slots = [(i, axis) for i, c in enumerate(path) for axis in MOTION_AXES.get(c, {})]
        budget = min(s.max_motions, s.max_segments - n_transitions)
        a = target_R @ start_R.T @ after[0].T
        if choices is None:
            choices = [c for m in range(budget + 1) for c in itertools.combinations(slots, m)]
        for chosen in choices:
            if len(chosen) > budget or _idle_detour(path, {i for i, _ in chosen}):
                continue
            axes = [after[i] @ AXES_G[axis] for i, axis in chosen]
            for angles, residual in decompose(a, axes, accept_rad):
                if min(map(abs, angles), default=math.inf) >= s.min_motion_rad:
                    yield self._candidate(path, chosen, angles, residual, transition_time_s)

    def _candidate(
        self,
        path: tuple[str, ...],
        chosen: tuple[tuple[int, str], ...],
        angles: tuple[float, ...],
        residual_rad: float,
        transition_time_s: float,
    ) -> _Candidate:
        by_visit = dict(zip(chosen, angles, strict=True))
        segments: list[Segment] = []
        for i, c in enumerate(path):
            if i > 0:
                segments.append(Transition(c))
            segments += [Motion(c, axis, angle) for (v, axis), angle in by_visit.items() if v == i]
        motion_time_s = sum(abs(t) for t in angles) / self.settings.rate_rad_s
        return _Candidate(tuple(segments), transition_time_s + motion_time_s, residual_rad)


def _idle_detour(path: tuple[str, ...], moving: set[int]) -> bool:
    """Whether ``path`` goes A → B → A with no motion in B.

    Such a detour only adds the model's small side rotations of its two transitions: a plan
    that leans on them to close the last fraction of a degree chases model error, not the
    goal, and a re-plan from the estimate would ask for it again and again.
    """
    return any(path[i - 1] == path[i + 1] and i not in moving for i in range(1, len(path) - 1))


def _fastest(candidates: Iterable[_Candidate]) -> _Candidate | None:
    """The candidate of least time (of least error among equal times)."""
    return min(candidates, key=lambda c: (round(c.time_s, 9), c.error_rad), default=None)


def _route_slots(route: tuple[Segment, ...]) -> tuple[tuple[int, str], ...]:
    """The motion slots (visit index, axis) of a sequence of segments."""
    visit, out = 0, []
    for segment in route:
        if isinstance(segment, Transition):
            visit += 1
        elif isinstance(segment, Motion):
            out.append((visit, segment.axis))
    return tuple(out)


def _configurations(start: str, segments: tuple[Segment, ...]) -> list[str]:
    """The configuration in force when each of ``segments`` starts."""
    out, active = [], start
    for segment in segments:
        out.append(active)
        if isinstance(segment, Transition):
            active = segment.to
    return out
