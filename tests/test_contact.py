"""Sphere ↔ finite roller contact geometry, the proximal contact solver and nominal grasps."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from rollerctl.configurations import MODES, NOMINAL_RULES, configuration, nominal_grasp
from rollerctl.contact import (
    Sphere,
    contacts,
    infinite_roller_gap,
    pose_from_position,
    solve_proximal,
)
from rollerctl.exceptions import NoContactSolution
from rollerctl.model import HandModel
from rollerctl.params import HAND, NOMINAL_SPHERE

R_BALL = NOMINAL_SPHERE.radius
R_ROLLER = HAND.roller_radius
LENGTH = HAND.roller_length


def random_pose(rng: np.random.Generator) -> pin.SE3:
    return pin.SE3(pin.exp3(rng.normal(size=3)), rng.uniform(-0.1, 0.1, size=3))


def perpendicular_unit(rng: np.random.Generator, axis: np.ndarray) -> np.ndarray:
    v = np.cross(axis, rng.normal(size=3))
    return v / np.linalg.norm(v)


def brute_force_distance(centre: np.ndarray, roller: pin.SE3) -> float:
    """Smallest distance from ``centre`` to points sampled densely on the roller's surface."""
    phi = np.linspace(0.0, 2 * math.pi, 721)[:-1]
    ring = np.stack((np.cos(phi), np.sin(phi), np.zeros_like(phi)), axis=1)  # (n, 3)
    axial = np.linspace(-LENGTH / 2, LENGTH / 2, 201)
    side = (R_ROLLER * ring[None, :, :] + axial[:, None, None] * np.array([0, 0, 1.0])).reshape(
        -1, 3
    )
    radii = np.linspace(0.0, R_ROLLER, 126)
    disc = (radii[:, None, None] * ring[None, :, :]).reshape(-1, 3)
    cap_offset = np.array([0.0, 0.0, LENGTH / 2])
    caps = np.vstack((disc + cap_offset, disc - cap_offset))
    local = np.vstack((side, caps))
    world = local @ roller.rotation.T + roller.translation
    return float(np.min(np.linalg.norm(world - centre, axis=1)))


def test_side_contact_is_eq_1() -> None:
    """On the roller's side the signed distance is Eq. 1's ‖Z × (C − D)‖ − (r + R) (1e-12)."""
    rng = np.random.default_rng(3)
    shape = Sphere(R_BALL)
    for _ in range(200):
        roller = random_pose(rng)
        axis = roller.rotation[:, 2]
        axial = rng.uniform(-LENGTH / 2, LENGTH / 2)
        rho = rng.uniform(0.5, 2.0) * (R_ROLLER + R_BALL)
        centre = roller.translation + axial * axis + rho * perpendicular_unit(rng, axis)
        c = shape.contact_with_roller(pose_from_position(centre), roller, R_ROLLER, LENGTH, 1)
        eq1 = infinite_roller_gap(roller.translation, axis, centre, R_ROLLER, R_BALL)
        assert c.on_side
        assert c.gap_m == pytest.approx(eq1, abs=1e-12)
        assert c.gap_m == pytest.approx(rho - R_ROLLER - R_BALL, abs=1e-12)
        assert c.axial_m == pytest.approx(axial, abs=1e-12)
        assert abs(c.normal_G @ axis) < 1e-12


@pytest.mark.parametrize("radial_fraction", [0.4, 1.6])
def test_beyond_the_end_reports_cap_or_rim_distance(radial_fraction: float) -> None:
    """Beyond an end: on_side False and the true cap/rim distance (vs dense surface sampling)."""
    rng = np.random.default_rng(4)
    shape = Sphere(R_BALL)
    for _ in range(6):
        roller = random_pose(rng)
        axis = roller.rotation[:, 2]
        end = rng.choice([-1.0, 1.0])
        axial = end * (LENGTH / 2 + rng.uniform(0.002, 0.05))
        rho = radial_fraction * R_ROLLER * rng.uniform(0.8, 1.0)
        centre = roller.translation + axial * axis + rho * perpendicular_unit(rng, axis)
        c = shape.contact_with_roller(pose_from_position(centre), roller, R_ROLLER, LENGTH, 2)
        brute = brute_force_distance(centre, roller) - R_BALL
        assert not c.on_side
        assert c.gap_m <= brute + 1e-12  # exact minimum: never above a sampled distance
        assert brute - c.gap_m < 1e-5  # sampling step 0.1 mm
        # Eq. 1 (infinite roller) would understate the distance beyond the end.
        assert infinite_roller_gap(roller.translation, axis, centre, R_ROLLER, R_BALL) < c.gap_m


def test_normals_are_unit_and_point_from_roller_to_object() -> None:
    """Normals are unit vectors from the roller point toward the object, and the points agree."""
    rng = np.random.default_rng(5)
    shape = Sphere(R_BALL)
    n_side = n_end = 0
    for _ in range(300):
        roller = random_pose(rng)
        axis = roller.rotation[:, 2]
        axial = rng.uniform(-1.5, 1.5) * LENGTH
        rho = rng.uniform(1.01, 5.0) * R_ROLLER  # centre outside the roller
        centre = roller.translation + axial * axis + rho * perpendicular_unit(rng, axis)
        c = shape.contact_with_roller(pose_from_position(centre), roller, R_ROLLER, LENGTH, 3)
        n_side += c.on_side
        n_end += not c.on_side
        assert np.linalg.norm(c.normal_G) == pytest.approx(1.0, abs=1e-12)
        to_centre = centre - c.point_G
        assert c.normal_G @ to_centre > 0.0
        assert np.linalg.norm(np.cross(c.normal_G, to_centre)) < 1e-12
        assert np.allclose(c.point_G + c.gap_m * c.normal_G, c.object_point_G, atol=1e-12)
        assert np.linalg.norm(c.object_point_G - centre) == pytest.approx(R_BALL, abs=1e-12)
        # The roller point lies on the roller surface (side or end cap).
        local = roller.actInv(c.point_G)
        on_cylinder = abs(math.hypot(local[0], local[1]) - R_ROLLER) < 1e-12
        on_cap = abs(abs(local[2]) - LENGTH / 2) < 1e-12
        assert on_cylinder or on_cap
    assert n_side > 20 and n_end > 20


def _h_theta(model: HandModel, proximal_rad: float) -> np.ndarray:
    theta = np.zeros(9)
    f = model.fingers[1]
    theta[f.pivot] = math.pi / 2
    theta[f.proximal] = proximal_rad
    theta[f.roller] = 0.7
    return theta


def test_solve_proximal_touches_with_pivot_fixed(model: HandModel) -> None:
    """solve_proximal returns a proximal angle with gap < 1e-12 and leaves the rest untouched."""
    rng = np.random.default_rng(6)
    shape = Sphere(R_BALL)
    f = model.fingers[1]
    for _ in range(20):
        theta = np.zeros(9)
        theta[f.pivot] = rng.uniform(0.0, math.pi / 2)
        theta[f.roller] = rng.uniform(-3, 3)
        target = rng.uniform(math.radians(-20), math.radians(50))
        theta[f.proximal] = target
        model.update(theta)
        roller = model.roller_placement(1).copy()
        axis = roller.rotation[:, 2]
        # Sphere touching the roller side at mid-length, on the side away from the palm.
        u = perpendicular_unit(rng, axis)
        centre = roller.translation + (R_ROLLER + R_BALL) * u
        pose = pose_from_position(centre)
        before = theta.copy()
        angle = solve_proximal(model, theta, 1, shape, pose, guess_rad=target)
        assert np.array_equal(theta, before)  # the caller's angles are not modified
        solved = theta.copy()
        solved[f.proximal] = angle
        c = contacts(model, solved, shape, pose, fingers=(1,))[1]
        assert abs(c.gap_m) < 1e-12
        assert angle == pytest.approx(target, abs=1e-9)


def test_solve_proximal_picks_the_root_nearest_the_guess(model: HandModel) -> None:
    """With two roots, each guess gets its nearest root (both at the law-of-cosines angles)."""
    shape = Sphere(R_BALL)
    mid = math.radians(15.0)
    model.update(_h_theta(model, mid))
    a1 = model.link_placement("A", 1).translation.copy()
    c_mid = model.roller_placement(1).translation.copy()
    arm = float(np.linalg.norm(c_mid - a1))
    rho = arm + 0.02
    centre = a1 + (c_mid - a1) * rho / arm  # 20 mm beyond the roller's circle: two roots
    dist = R_ROLLER + R_BALL
    delta = math.acos((arm**2 + rho**2 - dist**2) / (2 * arm * rho))
    pose = pose_from_position(centre)
    low = solve_proximal(model, _h_theta(model, 0.0), 1, shape, pose, guess_rad=math.radians(-25))
    high = solve_proximal(model, _h_theta(model, 0.0), 1, shape, pose, guess_rad=math.radians(55))
    near_mid_low = solve_proximal(model, _h_theta(model, 0.0), 1, shape, pose, guess_rad=mid - 0.01)
    assert low == pytest.approx(mid - delta, abs=1e-9)
    assert high == pytest.approx(mid + delta, abs=1e-9)
    assert near_mid_low == pytest.approx(low, abs=1e-12)
    # The default guess is the current angle.
    assert solve_proximal(model, _h_theta(model, math.radians(50)), 1, shape, pose) == high


def test_solve_proximal_raises_out_of_reach(model: HandModel) -> None:
    """A sphere no proximal angle can touch raises NoContactSolution naming the finger."""
    pose = pose_from_position(np.array([0.0, 0.0, 1.0]))
    with pytest.raises(NoContactSolution) as info:
        solve_proximal(model, _h_theta(model, 0.0), 1, Sphere(R_BALL), pose)
    assert info.value.finger == 1
    assert info.value.residual > 0.5


@pytest.mark.parametrize("radius_m", [0.020, R_BALL, 0.045])
@pytest.mark.parametrize("name", MODES)
def test_nominal_grasps_touch_on_the_side_within_limits(
    model: HandModel, name: str, radius_m: float
) -> None:
    """Every nominal grasp, 20–45 mm: used fingers touch (1e-9) on the side, within limits."""
    grasp = nominal_grasp(name, radius_m, model=model)
    config = configuration(name)
    shape = Sphere(grasp.radius_m)
    pose = pose_from_position(grasp.object_position_G, grasp.object_orientation_xyzw)
    cs = contacts(model, grasp.q, shape, pose)
    for i in config.used:
        assert abs(cs[i].gap_m) < 1e-9, (i, cs[i].gap_m)
        assert cs[i].on_side
    for i in config.unused:
        assert cs[i].gap_m > 0.0  # an unused finger is clear of the object
    assert np.all(grasp.q >= model.lower_rad) and np.all(grasp.q <= model.upper_rad)
    pivots = config.pivot_targets_rad()
    for i in config.used:
        assert grasp.q[model.fingers[i].pivot] == pivots[i]


@pytest.mark.parametrize("radius_m", [0.020, 0.025, 0.035, 0.045])
@pytest.mark.parametrize("name", [n for n in MODES if NOMINAL_RULES[n].similar])
def test_similar_grasp_keeps_the_nominal_contact_directions(
    model: HandModel, name: str, radius_m: float
) -> None:
    """Another size keeps the nominal ball's kept normal components; HHx closes on a small ball."""
    rule = NOMINAL_RULES[name]
    nominal = nominal_grasp(name, R_BALL, model)
    other = nominal_grasp(name, radius_m, model)
    for cond in rule.keep:
        finger, axis = int(cond[6]), "xyz".index(cond[-1])
        normal = {}
        for grasp in (nominal, other):
            pose = pose_from_position(grasp.object_position_G)
            c = contacts(model, grasp.q, Sphere(grasp.radius_m), pose, fingers=(finger,))
            normal[grasp.radius_m] = c[finger].normal_G[axis]
        assert normal[radius_m] == pytest.approx(normal[R_BALL], abs=1e-9)
    p12 = model.fingers[1].proximal
    if "p12" in rule.similar:
        assert (other.q[p12] > nominal.q[p12]) == (radius_m < R_BALL)
