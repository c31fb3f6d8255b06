"""The planner and the executor, by their own model (pure: no physics).

The rotation decompositions are checked against composition; the planner's plans against
its own segment model (:meth:`Planner.predict`) and the measured tables; the transitions'
predicted rotation against the geometry (two pivots turning by 90° roll the ball by 90°
about X); the executor against a plant that does exactly what the model says, and against
faults, stalls and timeouts.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from rollerctl.configurations import MODES
from rollerctl.contact import Sphere
from rollerctl.exceptions import NoPlan, UnsupportedGoal
from rollerctl.params import NOMINAL_SPHERE
from rollerctl.planning import (
    ALLOWED_TRANSITIONS,
    AVOIDED_TRANSITIONS,
    AXES_G,
    MOTION_AXES,
    WORKING_CENTRES,
    Centre,
    ExecutionState,
    ExecutorSettings,
    FaceUpGoal,
    GoalExecutor,
    Motion,
    Observation,
    OrientationGoal,
    Planner,
    PlannerSettings,
    Transition,
    decompose,
    rotation_about,
    target_rotation_G,
)

R = NOMINAL_SPHERE.radius
START_G = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.08]))
DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner(Sphere(R))


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(pin.log3(a @ b.T)))


def _random_rotations(n: int, seed: int = 12) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [pin.Quaternion(*rng.normal(size=4)).normalized().matrix() for _ in range(n)]


def _goals() -> list[tuple[str, OrientationGoal]]:
    out = []
    for name, axis in AXES_G.items():
        for sign in (1, -1):
            out.append((f"{name}{sign * 90:+d}", OrientationGoal.rotate(axis, sign * math.pi / 2)))
    for k, rot in enumerate(_random_rotations(20)):
        q = pin.Quaternion(rot)
        out.append((f"random{k}", OrientationGoal((q.x, q.y, q.z, q.w))))
    return out


@pytest.mark.parametrize(
    "axes",
    [("RZ", "RX", "RZ"), ("RX", "RZ", "RX"), ("RX", "RY", "RZ"), ("RY", "RX", "RY")],
)
def test_three_axis_decomposition_composes_back(axes):
    """Euler and Tait-Bryan decompositions of random rotations compose back within 1e-9 rad."""
    e = [AXES_G[a] for a in axes]
    for a in _random_rotations(50):
        solutions = decompose(a, e)
        assert len(solutions) == 2  # the two branches of the middle angle
        for angles, residual in solutions:
            r = np.eye(3)
            for axis, t in zip(e, angles, strict=True):
                r = rotation_about(axis, t) @ r
            assert _angle(r, a) < 1e-9 and residual < 1e-9
            assert all(-math.pi < t <= math.pi for t in angles)


def test_decomposition_out_of_reach_returns_nothing():
    """A rotation about Y has no decomposition onto Z then X (a single Z-X pair)."""
    a = rotation_about(AXES_G["RY"], 0.7)
    assert decompose(a, [AXES_G["RZ"], AXES_G["RX"]]) == []
    assert decompose(a, [AXES_G["RX"]]) == []
    (angles, residual), *_ = decompose(a, [AXES_G["RY"]])
    assert angles[0] == pytest.approx(0.7) and residual < 1e-12


def test_tables_cover_every_pair_once():
    """Each ordered pair of configurations is allowed or avoided, with a reason, never both."""
    pairs = {(a, b) for a in MODES for b in MODES if a != b}
    assert set(ALLOWED_TRANSITIONS) | set(AVOIDED_TRANSITIONS) == pairs
    assert not set(ALLOWED_TRANSITIONS) & set(AVOIDED_TRANSITIONS)
    assert all(ALLOWED_TRANSITIONS.values()) and all(AVOIDED_TRANSITIONS.values())


def test_v_to_h_transition_turns_the_ball_by_the_pivots_angle(planner):
    """VVV → HHx in the model: the pivots turn 90°, the ball rolls +90° about X, centre kept."""
    effect = planner.transitions[("VVV", "HHx")]
    w = pin.log3(effect.rotation_G)
    assert w[0] == pytest.approx(math.pi / 2, abs=1 * DEG)
    assert np.linalg.norm(w[1:]) < 0.1 * DEG
    assert np.linalg.norm(effect.translation_G) < 1e-3
    assert 1.0 < effect.duration_s < 2.5  # π/2 at the transition rate of 1 rad/s
    # finger 3 alone turning into VVH does not turn the ball against the others' friction
    assert _angle(planner.transitions[("VVV", "VVH")].rotation_G, np.eye(3)) < 0.5 * DEG


@pytest.mark.parametrize("name, goal", _goals(), ids=[n for n, _ in _goals()])
def test_plan_composes_to_the_goal(planner, name, goal):
    """Each plan, by the planner's own model, ends within 0.5° of the goal, back in VVV."""
    t0 = time.perf_counter()
    plan = planner.plan(START_G, "VVV", goal)
    planning_s = time.perf_counter() - t0
    target = target_rotation_G(goal, START_G.rotation, planner.shape)
    end = planner.predict(START_G, "VVV", plan.segments)[-1]
    assert _angle(end.rotation, target) < 0.5 * DEG
    assert plan.predicted_error_rad == pytest.approx(_angle(end.rotation, target), abs=1e-9)
    assert plan.final_configuration == "VVV"
    assert len(plan.segments) <= planner.settings.max_segments
    configuration, visits = "VVV", [["VVV", 0]]
    for segment in plan.segments:
        if isinstance(segment, Transition):
            assert (configuration, segment.to) in ALLOWED_TRANSITIONS
            configuration = segment.to
            visits.append([configuration, 0])
        elif isinstance(segment, Centre):  # to the working centre, before the motions
            assert segment.configuration == configuration in WORKING_CENTRES
        else:
            assert segment.configuration == configuration
            assert segment.axis in MOTION_AXES[configuration]
            assert abs(segment.amount_rad) >= planner.settings.min_motion_rad
            visits[-1][1] += 1
    for before, visit, after in zip(visits, visits[1:], visits[2:], strict=False):
        assert not (before[0] == after[0] and visit[1] == 0), "an idle A → B → A detour"
    assert planning_s < 0.5, f"planning took {planning_s * 1e3:.0f} ms"  # 1–30 ms alone


def test_plans_of_the_axes_are_the_expected_routes(planner):
    """Z: one VVV R_Z; X: through VVH and its R_X; Y: Z-X-Z (three motions)."""
    z = planner.plan(START_G, "VVV", OrientationGoal.rotate(AXES_G["RZ"], math.pi / 2))
    assert [s.describe() for s in z.segments] == ["VVV RZ +90.0°"]
    x = planner.plan(START_G, "VVV", OrientationGoal.rotate(AXES_G["RX"], -math.pi / 2))
    assert [s for s in x.segments if isinstance(s, Transition)] == [
        Transition("VVH"),
        Transition("VVV"),
    ]
    big = [s for s in x.segments if isinstance(s, Motion) and abs(s.amount_rad) > DEG]
    assert [(s.configuration, s.axis) for s in big] == [("VVH", "RX")]
    # the rest, if any, compensates the transitions' side rotations (about a degree)
    assert big[0].amount_rad == pytest.approx(-math.pi / 2, abs=2 * DEG)
    y = planner.plan(START_G, "VVV", OrientationGoal.rotate(AXES_G["RY"], math.pi / 2))
    assert [s.axis for s in y.segments if isinstance(s, Motion)] == ["RZ", "RX", "RZ"]
    assert y.predicted_time_s > x.predicted_time_s > z.predicted_time_s


def test_replan_keeps_the_route_and_solves_its_amounts_again(planner):
    """0.4° off about X: the running VVV R_Z is kept (within 0.5°), a fresh plan detours."""
    goal = OrientationGoal.rotate(AXES_G["RZ"], math.pi / 2)
    (motion,) = planner.plan(START_G, "VVV", goal).segments
    target = target_rotation_G(goal, START_G.rotation, planner.shape)
    absolute = OrientationGoal(tuple(pin.Quaternion(target).coeffs()))
    nudged = pin.SE3(rotation_about(AXES_G["RX"], 0.4 * DEG), START_G.translation)
    kept = planner.plan(nudged, "VVV", absolute, route=(motion,))
    assert [(type(s), s.axis) for s in kept.segments] == [(Motion, "RZ")]
    assert kept.predicted_error_rad < goal.tolerance_rad
    fresh = planner.plan(nudged, "VVV", absolute)  # accepted within 0.6 × 0.5°: through VVH
    assert Transition("VVH") in fresh.segments
    assert fresh.predicted_error_rad < planner.settings.accept_fraction * goal.tolerance_rad
    # a route that cannot reach the goal any more gives way to the full search
    turn_x = OrientationGoal.rotate(AXES_G["RX"], 1.0)
    other = planner.plan(START_G, "VVV", turn_x, route=(motion,))
    assert Transition("VVH") in other.segments
    assert "RX" in [s.axis for s in other.segments if isinstance(s, Motion)]


def test_goal_within_tolerance_gives_an_empty_plan(planner):
    """Already there (0.2° off, tolerance 0.5°): nothing to do; 1° off: a plan."""
    near = OrientationGoal.rotate(AXES_G["RX"], 0.2 * DEG)
    assert planner.plan(START_G, "VVV", near).segments == ()
    far = OrientationGoal.rotate(AXES_G["RX"], 1.0 * DEG)
    assert planner.plan(START_G, "VVV", far).segments


def test_without_vvh_no_plan_turns_about_x():
    """Avoiding VVH (a heavy ball) leaves no X generator: NoPlan, not a wrong plan."""
    no_vvh = Planner(Sphere(R), PlannerSettings(avoid=frozenset({"VVH"})))
    with pytest.raises(NoPlan, match="ending in VVV"):
        no_vvh.plan(START_G, "VVV", OrientationGoal.rotate(AXES_G["RX"], math.pi / 2))
    z = no_vvh.plan(START_G, "VVV", OrientationGoal.rotate(AXES_G["RZ"], 1.0))
    assert [s.axis for s in z.segments if isinstance(s, Motion)] == ["RZ"]


@dataclass(frozen=True)
class _Die:
    """A stand-in shape with faces (outward normals ±X, ±Y, ±Z of the object frame)."""

    face_normals_O: tuple[tuple[float, float, float], ...] = (
        (0, 0, 1),
        (1, 0, 0),
        (0, 1, 0),
        (0, -1, 0),
        (-1, 0, 0),
        (0, 0, -1),
    )


@pytest.mark.parametrize("face", range(6))
def test_face_up_goal_brings_the_face_normal_up(face):
    """A face-up goal resolves to an orientation with that face's normal along +Z of G."""
    start = _random_rotations(1, seed=face)[0]
    target = target_rotation_G(FaceUpGoal(face), start, _Die())
    normal_G = target @ np.array(_Die().face_normals_O[face], dtype=float)
    assert normal_G == pytest.approx([0.0, 0.0, 1.0], abs=1e-12)


def test_face_up_goal_of_a_sphere_is_refused(planner):
    """A sphere has no faces: the goal is refused with a reason; a die cannot be planned yet."""
    with pytest.raises(UnsupportedGoal, match="no faces"):
        planner.plan(START_G, "VVV", FaceUpGoal(1))
    with pytest.raises(UnsupportedGoal, match="only spheres"):
        Planner(_Die())  # type: ignore[arg-type]


class _ModelPlant:
    """A plant that does what the planner's model says: the executor's ideal world.

    Motions and centre moves integrate the commanded twist; a transition comes into force
    after its predicted duration and applies its predicted rotation and displacement then.
    """

    def __init__(self, planner: Planner, stuck: bool = False) -> None:
        self.planner = planner
        self.pose_G = pin.SE3(START_G)
        self.active = "VVV"
        self.t_s = 0.0
        self.stuck = stuck  # motions do nothing
        self._switch: tuple[str, float] | None = None

    def observe(self, fault: str | None = None) -> Observation:
        return Observation(self.t_s, pin.SE3(self.pose_G), self.active, fault)

    def apply(self, twist_G: np.ndarray, mode: str, dt_s: float) -> None:
        self.t_s += dt_s
        if mode != self.active:
            if self._switch is None or self._switch[0] != mode:
                effect = self.planner.transitions.get((self.active, mode))
                self._switch = (mode, self.t_s + (effect.duration_s if effect else math.inf))
            if self.t_s >= self._switch[1]:
                effect = self.planner.transitions[(self.active, mode)]
                self.pose_G = pin.SE3(
                    effect.rotation_G @ self.pose_G.rotation,
                    self.pose_G.translation + effect.translation_G,
                )
                self.active, self._switch = mode, None
            return
        if not self.stuck:
            self.pose_G = pin.SE3(
                pin.exp3(twist_G[3:] * dt_s) @ self.pose_G.rotation,
                self.pose_G.translation + twist_G[:3] * dt_s,
            )


def _drive(executor: GoalExecutor, plant: _ModelPlant, seconds: float, dt_s: float = 0.01):
    out = None
    for _ in range(round(seconds / dt_s)):
        out = executor.step(plant.observe())
        if out.state is not ExecutionState.ACTIVE:
            break
        plant.apply(out.twist_G, out.mode, dt_s)
    return out


@pytest.mark.parametrize("name, goal", _goals()[:6] + _goals()[6:9])
def test_executor_reaches_the_goal_in_the_model(planner, name, goal):
    """Against a plant that is the model, every goal succeeds within 0.5°, never overshooting."""
    plant = _ModelPlant(planner)
    executor = GoalExecutor(planner, goal)
    out = _drive(executor, plant, 60.0)
    assert out.state is ExecutionState.SUCCEEDED, out.reason
    target = target_rotation_G(goal, START_G.rotation, planner.shape)
    assert _angle(plant.pose_G.rotation, target) < 0.5 * DEG
    assert plant.active == "VVV"
    # in the model the first plan is the whole story: no segment beyond it, and only the
    # slow end of each motion (below 0.5 rad/s within 10° of its end) beyond its time
    plan = planner.plan(START_G, "VVV", goal)
    done = [s for s, _ in executor.done]
    transitions = [s for s in plan.segments if isinstance(s, Transition)]
    assert [s for s in done if isinstance(s, Transition)] == transitions
    planned = [s for s in plan.segments if isinstance(s, Motion)]
    for ran in (s for s in done if isinstance(s, Motion)):  # each a planned one, or dropped
        match = [p for p in planned if (p.configuration, p.axis) == (ran.configuration, ran.axis)]
        assert any(p.amount_rad == pytest.approx(ran.amount_rad, abs=0.5 * DEG) for p in match)
    assert plant.t_s < plan.predicted_time_s + 2.0 * len(plan.segments)


def test_executor_aborts_on_a_fault(planner):
    """A controller fault aborts the goal with the fault as its reason, and zero twist."""
    plant = _ModelPlant(planner)
    executor = GoalExecutor(planner, OrientationGoal.rotate(AXES_G["RZ"], 1.0))
    assert executor.step(plant.observe()).state is ExecutionState.ACTIVE
    out = executor.step(plant.observe(fault="finger 1 lost the object"))
    assert out.state is ExecutionState.ABORTED and "finger 1 lost the object" in out.reason
    assert not out.twist_G.any()
    assert executor.step(plant.observe()).state is ExecutionState.ABORTED  # stays ended


def test_executor_aborts_when_a_motion_makes_no_progress(planner):
    """Rollers that turn nothing: the motion aborts with 'no progress', not a silent stop."""
    plant = _ModelPlant(planner, stuck=True)
    out = _drive(GoalExecutor(planner, OrientationGoal.rotate(AXES_G["RZ"], 1.0)), plant, 20.0)
    assert out.state is ExecutionState.ABORTED and "no progress" in out.reason
    assert plant.t_s < 3.0


def test_executor_aborts_when_a_transition_never_ends(planner):
    """A configuration that never comes into force: the transition times out."""
    plant = _ModelPlant(planner)
    plant.planner = Planner.__new__(Planner)  # a plant that knows no transition
    plant.planner.transitions = {}
    executor = GoalExecutor(planner, OrientationGoal.rotate(AXES_G["RX"], 1.0))
    out = _drive(executor, plant, 30.0)
    assert out.state is ExecutionState.ABORTED and "timeout" in out.reason
    assert "→ VVH" in out.reason


def test_executor_aborts_after_too_many_segments(planner):
    """A goal that needs more segments than allowed aborts with the count, not forever."""
    plant = _ModelPlant(planner)
    goal = OrientationGoal.rotate(AXES_G["RY"], math.pi / 2)  # five segments
    executor = GoalExecutor(planner, goal, ExecutorSettings(max_segments=2))
    out = _drive(executor, plant, 60.0)
    assert out.state is ExecutionState.ABORTED and "after 2 segments" in out.reason
    assert len(executor.done) == 2


def test_plans_through_vvh_move_to_its_working_centre(planner):
    """After → VVH the plan moves the centre onto the X axis before R_X (WORKING_CENTRES)."""
    x = planner.plan(START_G, "VVV", OrientationGoal.rotate(AXES_G["RX"], math.pi / 2))
    kinds = [type(s) for s in x.segments]
    assert kinds[:3] == [Transition, Centre, Motion], x.describe()
    centre = x.segments[1]
    assert centre.configuration == "VVH"
    poses = planner.predict(START_G, "VVV", x.segments)
    # the transition leaves the centre 5.5 mm toward finger 3, the move brings it back
    assert poses[0].translation[1] - START_G.translation[1] > 4e-3
    assert abs(poses[1].translation[1] - centre.position_G[1]) < 1e-9


def test_centre_goal_moves_along_the_pure_axes_and_refuses_the_others(planner):
    """A centre goal 2 mm along Y in VVV is one centre move; 2 mm along X is refused."""
    along_y = OrientationGoal(None, frame="relative", position_G=(0.0, 2e-3, 0.0))
    plan = planner.plan(START_G, "VVV", along_y)
    assert [type(s) for s in plan.segments] == [Centre]
    assert plan.segments[0].position_G[1] == pytest.approx(START_G.translation[1] + 2e-3)
    plant = _ModelPlant(planner)
    out = _drive(GoalExecutor(planner, along_y), plant, 10.0)
    assert out.state is ExecutionState.SUCCEEDED, out.reason
    assert plant.pose_G.translation[1] - START_G.translation[1] == pytest.approx(2e-3, abs=5e-4)
    assert out.remaining_m < along_y.position_tolerance_m
    along_x = OrientationGoal(None, frame="relative", position_G=(2e-3, 0.0, 0.0))
    with pytest.raises(UnsupportedGoal, match="only along T_Y"):
        planner.plan(START_G, "VVV", along_x)
    bad = _drive(GoalExecutor(planner, along_x), _ModelPlant(planner), 1.0)
    assert bad.state is ExecutionState.ABORTED and bad.bad_goal


def test_stopped_goal_ends_with_zero_twist_and_its_reason(planner):
    """A goal stopped from outside (a cancel) ends at once, canceled, with zero twist."""
    plant = _ModelPlant(planner)
    executor = GoalExecutor(planner, OrientationGoal.rotate(AXES_G["RZ"], 1.0))
    for _ in range(20):
        out = executor.step(plant.observe())
        plant.apply(out.twist_G, out.mode, 0.01)
    assert out.twist_G.any()
    stopped = executor.stop(ExecutionState.CANCELED, "canceled")
    assert stopped.state is ExecutionState.CANCELED and not stopped.twist_G.any()
    assert executor.step(plant.observe()) is stopped


class _TiltingPlant(_ModelPlant):
    """The model plant, but every transition into VVV also tilts the ball 0.7° about Y."""

    def apply(self, twist_G: np.ndarray, mode: str, dt_s: float) -> None:
        before = self.active
        super().apply(twist_G, mode, dt_s)
        if before != self.active == "VVV":
            self.pose_G = pin.SE3(
                rotation_about(AXES_G["RY"], 0.7 * DEG) @ self.pose_G.rotation,
                self.pose_G.translation,
            )


def test_a_residual_that_needs_a_round_trip_ends_the_goal_at_the_floor(planner):
    """0.7° left after → VVV (tolerance 0.5°): succeeded within 1°, no R_Z-R_X-R_Z chase."""
    goal = OrientationGoal.rotate(AXES_G["RX"], math.pi / 2)
    executor = GoalExecutor(planner, goal)
    out = _drive(executor, _TiltingPlant(planner), 60.0)
    assert out.state is ExecutionState.SUCCEEDED and "within 1°" in out.reason
    assert goal.tolerance_rad < out.remaining_rad <= 1.0 * DEG
    assert out.plan.segments == ()
    chasing = GoalExecutor(planner, goal, ExecutorSettings(round_trip_floor_rad=0.0))
    chased = _drive(chasing, _TiltingPlant(planner), 60.0)
    assert len(chasing.done) > len(executor.done)  # without the floor: a correction visit
    assert chased.state is not ExecutionState.SUCCEEDED or "within" not in chased.reason


class _Forgetful(dict):
    """An executor's record of transitions that keeps nothing (the model's effects only)."""

    def __setitem__(self, key, value) -> None:
        pass


def test_corrections_predict_a_transition_by_what_it_did_before(planner):
    """A correction's round trip is planned with the transitions it saw: it converges.

    0.7° about Y at every → VVV, unmodelled, and no floor: the first correction is planned
    with the → VVV seen before, and the goal is reached within its 0.5°. On the model's
    effects alone, every correction's → VVV adds the 0.7° again: the goal is not reached
    within the same segments.
    """
    goal = OrientationGoal.rotate(AXES_G["RX"], math.pi / 2)
    settings = ExecutorSettings(round_trip_floor_rad=0.0, max_segments=16)
    executor = GoalExecutor(planner, goal, settings)
    out = _drive(executor, _TiltingPlant(planner), 120.0)
    assert out.state is ExecutionState.SUCCEEDED and out.reason == "goal reached", out.reason
    assert out.remaining_rad <= goal.tolerance_rad
    seen = executor.observed[("VVH", "VVV")].rotation_G
    assert _angle(seen, planner.transitions[("VVH", "VVV")].rotation_G) == pytest.approx(
        0.7 * DEG, abs=0.05 * DEG
    )
    forgetful = GoalExecutor(planner, goal, settings)
    forgetful.observed = _Forgetful()
    chased = _drive(forgetful, _TiltingPlant(planner), 120.0)
    assert chased.state is ExecutionState.ABORTED and "after 16 segments" in chased.reason
