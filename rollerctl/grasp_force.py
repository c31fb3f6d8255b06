"""Grip force: the proximal effort limits (XM430 goal current) that hold the object.

The bridge runs the proximal joints in current-limited position mode and the controller
presses each used proximal's position target into the object by a small angle
(``ControllerSettings.preload_rad``): the joint then pushes with its effort limit, which
is the grip force. Two ways to choose that limit, both with a stated margin on gravity:

- **rule** — each of the n contacts must carry ``f_n = m·g·margin / (μ·n)`` of normal
  force (friction alone then holds ``margin`` times the weight, whatever the direction of
  the normals), mapped to the proximal torque by the contact Jacobian, ``τ = J_pᵀ f_n n``;
- **QP** (what the paper left open) — contact forces ``f_k`` (on the object, in G)
  inside linearised friction cones (an inscribed pyramid of ``facets`` faces), in
  equilibrium with ``margin`` times the weight, ``G f = −margin·m·g``, minimising
  ``Σ‖f_k‖²`` with at least ``min_normal_N`` on each contact; the joint efforts are
  ``τ = Σ_k J_p,kᵀ f_k``. Point contacts only (a soft finger's torsional moment is not
  counted: conservative).

Gravity is −Z_G by default (tabletop base, Z_G up); pass ``gravity_G`` for another mount.
Efforts are clamped to the actuator limits (XM430: 4.1 N·m at 12 V).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from rollerctl.contact import Contact, Sphere, contacts, pose_from_position
from rollerctl.exceptions import NoContactSolution, NoGrasp, SolverError
from rollerctl.grasp import contact_frame, roller_point_jacobian
from rollerctl.model import PROXIMAL_IDX, HandModel
from rollerctl.params import FINGERS, NOMINAL_SPHERE

__all__ = [
    "GRAVITY_G",
    "IDLE_PROXIMAL_EFFORT",
    "STANDARD_GRAVITY",
    "GripForce",
    "grip_by_qp",
    "grip_by_rule",
    "grip_table",
    "hold_grip",
    "nominal_grip",
    "rule_normal_force",
    "uniform_grip",
]

STANDARD_GRAVITY = 9.80665  # [m/s²]
GRAVITY_G = np.array([0.0, 0.0, -STANDARD_GRAVITY])
#: Effort limit of a proximal that touches nothing (enough to move the finger, no more).
IDLE_PROXIMAL_EFFORT = 0.1  # [N·m]


@dataclass(frozen=True)
class GripForce:
    """Contact forces and the joint efforts that hold the object."""

    method: str  # "rule" or "qp"
    margin: float
    forces_G: dict[int, np.ndarray]  # force of each finger on the object [N], in G
    normal_N: dict[int, float]  # its normal component [N]
    torque: np.ndarray  # (9,) joint torques that produce the forces [N·m]
    effort: np.ndarray  # (9,) effort limits for the command [N·m]

    @property
    def proximal_effort(self) -> dict[int, float]:
        """Effort limit of each finger's proximal joint [N·m]."""
        return {i: float(self.effort[PROXIMAL_IDX[i - 1]]) for i in FINGERS}


def uniform_grip(model: HandModel, proximal_effort: float) -> np.ndarray:
    """Effort limits (9): one proximal effort [N·m] for every finger, the URDF's elsewhere.

    For a fixed grip instead of the grip table (``Controller(effort_limits=...)``).
    """
    effort = np.array(model.effort_limit, dtype=float)
    effort[PROXIMAL_IDX] = np.clip(proximal_effort, 0.0, effort[PROXIMAL_IDX])
    return effort


def rule_normal_force(
    mass_kg: float, friction: float, n_contacts: int, margin: float = 2.0
) -> float:
    """Normal force per contact [N] for friction to carry ``margin`` times the weight."""
    if n_contacts < 1 or friction <= 0.0:
        raise ValueError("need at least one contact and a positive friction coefficient")
    return mass_kg * STANDARD_GRAVITY * margin / (friction * n_contacts)


def _efforts(model: HandModel, torque: np.ndarray, used: tuple[int, ...]) -> np.ndarray:
    effort = np.array(model.effort_limit, dtype=float)
    for i in FINGERS:
        j = PROXIMAL_IDX[i - 1]
        need = abs(float(torque[j])) if i in used else 0.0
        effort[j] = min(max(need, IDLE_PROXIMAL_EFFORT), float(model.effort_limit[j]))
    return effort


def _point_jacobians(model: HandModel, cs: dict[int, Contact]) -> dict[int, np.ndarray]:
    return {i: roller_point_jacobian(model, i, c.point_G)[:3] for i, c in cs.items()}


def grip_by_rule(
    model: HandModel,
    cs: dict[int, Contact],
    mass_kg: float,
    friction: float,
    margin: float = 2.0,
) -> GripForce:
    """The documented rule: equal normal forces ``m g margin / (μ n)`` (model updated at θ)."""
    f_n = rule_normal_force(mass_kg, friction, len(cs), margin)
    jac = _point_jacobians(model, cs)
    torque = np.zeros(model.model.nv)
    forces = {}
    for i, c in cs.items():
        forces[i] = f_n * c.normal_G
        torque += jac[i].T @ forces[i]
    return GripForce(
        "rule",
        margin,
        forces,
        {i: f_n for i in cs},
        torque,
        _efforts(model, torque, tuple(cs)),
    )


def grip_by_qp(
    model: HandModel,
    cs: dict[int, Contact],
    centre_G: np.ndarray,
    mass_kg: float,
    friction: float,
    margin: float = 2.0,
    gravity_G: np.ndarray = GRAVITY_G,
    facets: int = 8,
    min_normal_N: float = 0.1,
) -> GripForce:
    """Contact forces in friction pyramids resisting ``margin``·weight (model updated at θ).

    Every used finger's effort is floored at :data:`IDLE_PROXIMAL_EFFORT`; a finger raised
    to that floor pushes harder than the distribution asked, a load the other contacts'
    friction must hold. When they can (with the floored normal forces, some tangential
    forces in the pyramids balance the load), the distribution stands. When they cannot
    (VVV at μ 0.5: finger 3's floor pushes the ball along −Y between fingers 1 and 2, whose
    floors' friction does not hold it: it slid out at rest), the QP is solved again with each
    contact's floor normal force as its minimum, so that the others press enough to hold it.

    When no distribution keeps ``min_normal_N`` on every contact (HHH: finger 3's push
    can only be balanced by friction moments the others cannot cancel), the QP is solved
    again with a zero minimum: that contact then carries no load.

    Raises:
        SolverError: no force distribution exists (e.g. one contact cannot hold it).
    """
    args = (model, cs, centre_G, mass_kg, friction, margin, gravity_G, facets)
    try:
        grip = _grip_qp(*args, min_normal_N)
    except SolverError:
        if min_normal_N <= 0.0:
            raise
        grip = _grip_qp(*args, 0.0)
    floor = _floor_normals_N(model, cs)
    asked = np.array([grip.normal_N[i] for i in cs])
    if (floor <= asked).all():  # no finger raised: the distribution is its own proof
        return grip
    floored = np.maximum(asked, floor)
    try:
        _grip_qp(*args, floored, max_normal_N=floored)  # the floors held as they are
    except SolverError:
        try:
            return _grip_qp(*args, np.maximum(floor, min_normal_N))
        except SolverError:  # no distribution carries every floor: the floors as they are
            pass
    return grip


def hold_grip(
    model: HandModel,
    cs: dict[int, Contact],
    centre_G: np.ndarray,
    mass_kg: float,
    friction: float,
    torsion_m: float,
    least_effort: np.ndarray,
    most_effort: float,
    margin: float = 2.0,
    gravity_G: np.ndarray = GRAVITY_G,
    facets: int = 8,
) -> GripForce:
    """The grip that holds the object at ``centre_G`` on soft-finger contacts (model at θ).

    As :func:`grip_by_qp` (friction pyramids, ``margin`` × the weight), and

    - each contact also carries a moment about its normal of at most ``torsion_m`` [m] times
      its normal force (torsional friction). Off a configuration's nominal grasp that moment
      is what holds the object (VV× moved along Y: the weight's line misses the line through
      the two contacts). It loads the pivot, not the proximal: the efforts are the forces';
    - each finger's proximal pushes, closing, with at least ``least_effort`` (per contact,
      [N·m]; the grip table's) and at most ``most_effort``: a current-limited finger pushes
      with its whole effort, and where the contacts' normals tilt past the friction cone
      that squeeze pushes the object out (HH× moved up), which no distribution can hold;
    - the grip must hold anything from the weight itself to ``margin`` times it: the margin
      covers a heavier load (a shake, an acceleration), and the weight alone is what a
      squeeze pops out (by convexity, the two ends hold every load between them). The
      efforts are the larger of the two.

    Raises:
        SolverError: no force distribution holds the object there.
    """
    bounds = (np.asarray(least_effort, dtype=float), float(most_effort))
    kwargs = {"torsion_m": torsion_m, "effort_bounds": bounds, "solver": "daqp"}
    grips = []
    for load in (margin, 1.0):
        args = (model, cs, centre_G, mass_kg, friction, load, gravity_G, facets)
        try:
            grips.append(_grip_qp(*args, 0.1, **kwargs))
        except SolverError:
            grips.append(_grip_qp(*args, 0.0, **kwargs))
    heavy, light = grips
    return replace(heavy, effort=np.maximum(heavy.effort, light.effort))


def _floor_normals_N(model: HandModel, cs: dict[int, Contact]) -> np.ndarray:
    """Per contact: the normal force [N] its proximal pushes with at the idle effort."""
    jac = _point_jacobians(model, cs)
    lever = [abs(float(c.normal_G @ jac[i][:, PROXIMAL_IDX[i - 1]])) for i, c in cs.items()]
    return IDLE_PROXIMAL_EFFORT / np.maximum(lever, 1e-9)


def _grip_qp(
    model: HandModel,
    cs: dict[int, Contact],
    centre_G: np.ndarray,
    mass_kg: float,
    friction: float,
    margin: float,
    gravity_G: np.ndarray,
    facets: int,
    min_normal_N: float | np.ndarray,
    max_normal_N: np.ndarray | None = None,
    torsion_m: float = 0.0,
    effort_bounds: tuple[np.ndarray, float] | None = None,
    solver: str = "proxqp",
) -> GripForce:
    """The grip QP; ``torsion_m`` > 0 adds each contact's moment about its normal.

    The moment ``t_k`` (a soft finger's torsional friction) is bounded by ``torsion_m`` times
    the normal force and costs like a force of ``t_k / torsion_m``. ``effort_bounds``
    (least per contact, most) [N·m] bound each finger's proximal torque, closing: a
    current-limited finger pushes with its effort, however little the load asks.
    ``solver``: "proxqp" (the grip table's) or "daqp" (the hold's, per tick: faster, and
    ProxQP at 1e-8 with no relative tolerance called a feasible hold from measured angles
    infeasible).
    """
    import qpsolvers

    min_normal = np.broadcast_to(np.asarray(min_normal_N, dtype=float), (len(cs),))
    fingers = tuple(cs)
    k = len(fingers)
    soft = torsion_m > 0.0
    n = 3 * k + (k if soft else 0)
    # Equilibrium: Σ f = −margin m g, Σ (p − o) × f + Σ t n = 0.
    a = np.zeros((6, n))
    for s, i in enumerate(fingers):
        d = cs[i].object_point_G - centre_G  # the force acts on the object at its surface
        a[:3, 3 * s : 3 * s + 3] = np.eye(3)
        a[3:, 3 * s : 3 * s + 3] = np.array(
            [[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]]
        )
        if soft:
            a[3:, 3 * k + s] = cs[i].normal_G
    b = np.zeros(6)
    b[:3] = -margin * mass_kg * np.asarray(gravity_G, dtype=float)
    # Drop dependent rows (e.g. the moment about the line through two contacts): keep an
    # orthonormal basis of the row space, so the equality block has full rank.
    u, sv, vt = np.linalg.svd(a, full_matrices=False)
    rank = int(np.sum(sv > 1e-9 * sv[0]))
    if np.linalg.norm(b - u[:, :rank] @ (u[:, :rank].T @ b)) > 1e-9 * max(1.0, np.linalg.norm(b)):
        raise SolverError("grip force QP: the contacts cannot balance the load")
    a, b = vt[:rank], (u[:, :rank].T @ b) / sv[:rank]
    # Friction pyramid (inscribed): t_jᵀ f ≤ μ cos(π/F) nᵀ f, f_min ≤ nᵀ f (≤ f_max).
    mu = friction * math.cos(math.pi / facets)
    rows, h = [], []
    jac = _point_jacobians(model, cs)
    for s, i in enumerate(fingers):
        frame = contact_frame(cs[i].normal_G)
        t1, t2, nrm = frame[:, 0], frame[:, 1], frame[:, 2]
        for j in range(facets):
            phi = 2.0 * math.pi * j / facets
            row = np.zeros(n)
            row[3 * s : 3 * s + 3] = math.cos(phi) * t1 + math.sin(phi) * t2 - mu * nrm
            rows.append(row)
            h.append(0.0)
        row = np.zeros(n)
        row[3 * s : 3 * s + 3] = -nrm
        rows.append(row)
        h.append(-float(min_normal[s]))
        if soft:  # |t| ≤ torsion_m · nᵀf
            for sign in (1.0, -1.0):
                twist_row = torsion_m * row
                twist_row[3 * k + s] = sign
                rows.append(twist_row)
                h.append(0.0)
        if max_normal_N is not None:
            rows.append(-row)
            h.append(float(max_normal_N[s]) * (1.0 + 1e-9))
        if effort_bounds is not None:  # least ≤ closing proximal torque ≤ most
            lever = jac[i][:, PROXIMAL_IDX[i - 1]]
            closing = math.copysign(1.0, float(cs[i].normal_G @ lever))
            row = np.zeros(n)
            row[3 * s : 3 * s + 3] = closing * lever
            rows += [-row, row]
            h += [-float(effort_bounds[0][s]), float(effort_bounds[1])]
    cost = np.ones(n)
    if soft:
        cost[3 * k :] = 1.0 / torsion_m**2
    f = qpsolvers.solve_qp(
        np.diag(cost),
        np.zeros(n),
        G=np.array(rows),
        h=np.array(h),
        A=a,
        b=b,
        solver=solver,
        **({"eps_abs": 1e-8, "eps_rel": 0.0, "max_iter": 10000} if solver == "proxqp" else {}),
    )
    if f is None or not np.all(np.isfinite(f)):
        raise SolverError("grip force QP: no force distribution in the friction cones")
    torque = np.zeros(model.model.nv)
    forces, normals = {}, {}
    for s, i in enumerate(fingers):
        forces[i] = f[3 * s : 3 * s + 3]
        normals[i] = float(cs[i].normal_G @ forces[i])
        torque += jac[i].T @ forces[i]
    return GripForce("qp", margin, forces, normals, torque, _efforts(model, torque, fingers))


def nominal_grip(
    name: str,
    method: str = "qp",
    model: HandModel | None = None,
    radius_m: float = NOMINAL_SPHERE.radius,
    mass_kg: float = NOMINAL_SPHERE.mass_kg,
    friction: float = NOMINAL_SPHERE.friction,
    margin: float = 2.0,
) -> GripForce:
    """Grip of the nominal sphere in configuration ``name`` at its nominal grasp."""
    from rollerctl.configurations import configuration, nominal_grasp

    model = model or HandModel()
    config = configuration(name)
    g = nominal_grasp(name, radius_m, model)
    cs = contacts(
        model, g.q, Sphere(radius_m), pose_from_position(g.object_position_G), config.used
    )
    if method == "rule":
        return grip_by_rule(model, cs, mass_kg, friction, margin)
    return grip_by_qp(model, cs, g.object_position_G, mass_kg, friction, margin)


def grip_table(
    model: HandModel,
    radius_m: float = NOMINAL_SPHERE.radius,
    mass_kg: float = NOMINAL_SPHERE.mass_kg,
    friction: float = NOMINAL_SPHERE.friction,
    margin: float = 2.0,
    method: str = "qp",
) -> dict[str, np.ndarray]:
    """Effort limits (9) per configuration at its nominal grasp (the controller's table).

    A configuration whose QP has no solution falls back to the rule.

    Raises:
        NoGrasp: some configurations have no nominal grasp of the sphere (all of them named).
    """
    from rollerctl.configurations import MODES

    out = {}
    failures = {}
    for name in MODES:
        try:
            try:
                grip = nominal_grip(name, method, model, radius_m, mass_kg, friction, margin)
            except SolverError:
                grip = nominal_grip(name, "rule", model, radius_m, mass_kg, friction, margin)
        except NoContactSolution as error:
            failures[name] = str(error)
            continue
        out[name] = grip.effort
    if failures:
        raise NoGrasp(radius_m, failures)
    return out
