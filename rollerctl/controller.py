"""The per-tick QP twist controller: no-slip, limit-safe, configuration-aware (pure, no I/O).

One QP per tick over x = (θ̇ ∈ R⁹, ν ∈ R⁶) — joint rates and the object twist of its centre
in G — (½ of) the objective

    ‖W(ν − ν_d)‖² + ε‖θ̇‖² + w_slip‖support slip‖² + w_approach‖gap closing‖² + w_pivot‖pivot drive‖²

subject to the hard equalities

- no slip of the DRIVING contacts (the relative velocity of the contact points, three rows
  in G, plus the spin about the normal for a soft finger), ``J_h θ̇ − Gᵀ ν = b`` with
  ``b = (k·gap/dt) n`` bounded — a normal gap correction (Baumgarte: integration drift
  cannot accumulate) — and 0 on the spin row;
- the normal row of a SUPPORT contact (contact kept, slip only penalised);
- fixed joint rates: held pivots ``(target − θ)/dt``, unused fingers (proximal opening,
  roller stopped), joints a configuration does not move (P fingers' proximal and roller);
- PPx: the P pivots move in sync (finger 2's rate = −finger 1's);

and the box ``max(−v, (q_min − q)/dt) ≤ θ̇ ≤ min(v, (q_max − q)/dt)`` (rollers: only ±v).

:func:`build_problem` assembles the matrices (tests inspect them); :func:`solve_reference`
solves one through qpsolvers; :class:`Controller` owns the hot path: a proxsuite dense QP
per number of equality rows (the layout of a pair of configurations fixes it), allocated on
first use, updated and solved warm-started each tick. Contact roles per configuration are
the data in :data:`CONTROL_ROLES`, documented in ``docs/controller.md``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
import pinocchio as pin

from rollerctl.configurations import (
    H_PIVOT_RAD,
    MODES,
    Configuration,
    configuration,
)
from rollerctl.contact import Contact, ObjectShape, Sphere
from rollerctl.estimation import fit_centre_to_contacts, fit_sphere_centre
from rollerctl.exceptions import ContactError, SolverError
from rollerctl.grasp import object_point_map, roller_point_jacobian
from rollerctl.model import PIVOT_IDX, PROXIMAL_IDX, ROLLER_IDX, HandModel
from rollerctl.params import FINGERS, JOINT_NAMES, NOMINAL_SPHERE

N_Q = 9  # joint rates θ̇
N_NU = 6  # object twist ν = (v, ω) of the centre, in G
N_X = N_Q + N_NU
ROWS_PER_CONTACT = 5  # x, y, z (linear slip in G), spin, normal
_EYE_ROWS = np.arange(3)
_EYE_COLS = np.arange(N_Q, N_Q + 3)
NU_BOUND = 10.0  # [m/s], [rad/s]: box on ν (far beyond anything the hand can do)


class Role(Enum):
    """What a finger does for the controller in a tick."""

    DRIVE = "drive"  # soft-finger no-slip rows (linear + spin), hard
    DRIVE_POINT = "drive_point"  # point contact with friction: linear rows hard, spin free
    SUPPORT = "support"  # normal row hard (contact kept), tangential + spin slip penalised
    APPROACH = "approach"  # joining in a transition: gap closed by a soft term
    OPEN = "open"  # unused or leaving: proximal opened, roller stopped, pivot held


_D, _P, _S, _O = Role.DRIVE, Role.DRIVE_POINT, Role.SUPPORT, Role.OPEN
#: Contact roles for control, per configuration (data, not branches; docs/controller.md).
#: Fingers 1 and 2 drive; finger 3, when used with them, is a support whose slip is
#: penalised: it keeps contact and rolls along, and lets VVV produce T_Y (its proximal arc
#: lifts its contact by (b + r)/a per unit retreat, which a hard soft-finger cannot absorb).
#: VVH's fingers 1 and 2 are point contacts: Fig. 5's T_Z rolls the ball about X on them,
#: a spin about their (nearly X) normals that a soft finger forbids.
CONTROL_ROLES: dict[str, dict[int, Role]] = {
    "HHx": {1: _D, 2: _D, 3: _O},
    "VVx": {1: _D, 2: _D, 3: _O},
    "PPx": {1: _D, 2: _D, 3: _O},
    "VVH": {1: _P, 2: _P, 3: _P},
    "VVV": {1: _D, 2: _D, 3: _S},
    "HHH": {1: _D, 2: _D, 3: _S},
}
if set(CONTROL_ROLES) != set(MODES):  # pragma: no cover - a data error
    raise RuntimeError("CONTROL_ROLES must cover every configuration of Table II")

_AXES = ("TX", "TY", "TZ", "RX", "RY", "RZ")
_PRESSING = (Role.DRIVE, Role.DRIVE_POINT, Role.SUPPORT)  # roles whose proximal preloads


@dataclass(frozen=True)
class ControllerSettings:
    """Weights, gains and tolerances of the controller (units in the comments)."""

    length_scale_m: float = NOMINAL_SPHERE.radius  # linear twist error weighted by 1/R
    regularisation: float = 1e-6  # ε [cost] / [rad/s]²
    slip_weight: float = 0.01  # support slip, relative to the twist weight at the length scale
    spin_weight: float = 0.01  # support spin [cost] / [rad/s]²
    #: Driving contacts' spin about the normal, penalised rather than hard: a hard spin row
    #: makes R_Z in VVV infeasible as soon as a roller tilts by a fraction of a degree (its
    #: normal gains a vertical component), and torsional friction is finite anyway.
    drive_spin_weight: float = 100.0  # [cost] / [rad/s]²
    #: Joints of a used finger that its configuration does not move (a P finger's proximal
    #: and roller): penalised, not locked, so that they absorb the small geometric
    #: mismatches of a real grasp (a hard lock makes PPx ill-posed off the exact pose).
    still_weight: float = 100.0  # [cost] / [rad/s]²
    approach_weight: float = 1.0  # joining finger's gap closing (relative, at the length scale)
    pivot_drive_weight: float = 1e3  # transition pivot tracking [cost] / [rad/s]²
    gap_gain: float = 0.1  # [-] fraction of the gap corrected per tick
    gap_rate_max_m_s: float = 0.005  # bound on the gap correction
    #: A squeezed contact is compressed (neoprene, ~0.4 mm at the grip force): negative gaps
    #: down to this are the grasp, not an error to correct (only beyond it, or a gap > 0).
    compression_m: float = 1e-3
    approach_gain_1_s: float = 10.0  # joining finger's closing rate per metre of gap [1/s]
    approach_rate_m_s: float = 0.03  # ... bounded to this speed
    transition_rate_rad_s: float = 1.0  # pivot rate during a transition
    pivot_tolerance_rad: float = math.radians(0.5)  # transition done below this
    contact_tolerance_m: float = 2e-4  # a joining finger is in contact below this gap
    open_proximal_rad: float = math.radians(-25.0)  # unused fingers open to here
    open_rate_rad_s: float = 1.0
    preload_rad: float = math.radians(1.0)  # proximal target pressed into the object
    #: A pressing finger the object moves toward (along its contact normal, the commanded
    #: twist) while it moves away from an opposite one yields: its preload goes, fully at
    #: this speed (the smaller of the two), and its effort limit rises by
    #: ``yield_effort_gain`` so that it tracks its (retreating) target while the opposite
    #: finger's saturated effort squeezes. Two current-limited fingers both pressed past
    #: saturation hold the object still whatever their targets do, and off-centre, where
    #: their levers differ, let it drift until one reaches its target: one side must hold
    #: the position, the other the force.
    yield_speed_m_s: float = 0.002
    yield_deadband_m_s: float = 0.0005  # ... beyond this approach speed
    yield_effort_gain: float = 1.0
    opposed_cos: float = -0.5  # two contacts are opposite when their normals' cosine is below
    #: Position targets integrate the commanded rates (the reference), kept within this band
    #: of the measured angle so that a blocked joint cannot wind its reference up.
    reference_band_rad: float = math.radians(2.5)
    #: Gain [-] of the per-tick correction of the object centre from the contact gaps of the
    #: measured joints (rollerctl.estimation); 0 disables it.
    contact_fit_gain: float = 1.0
    eps_abs: float = 1e-7
    max_iter: int = 200


DEFAULT_SETTINGS = ControllerSettings()


@dataclass
class JointState:
    """Measured joint angles and rates, JOINT_NAMES order (roller angle as a plain angle)."""

    position_rad: np.ndarray  # (9,)
    velocity_rad_s: np.ndarray  # (9,) over the last period


@dataclass
class Target:
    """What the user asks: an object twist (of the centre, in G) and a configuration.

    ``weights`` (6, optional) overrides W per axis; 0 means "don't care" about that axis
    (e.g. let VVH's R_X follow from a commanded T_Z).
    """

    twist: np.ndarray  # (6,) [vx, vy, vz, wx, wy, wz]  [m/s], [rad/s]
    configuration: str = "VVV"
    weights: np.ndarray | None = None


@dataclass
class ControllerState:
    """What a tick knows: joint angles, object pose estimate, active configuration."""

    theta_rad: np.ndarray  # (9,)
    object_pose_G: pin.SE3
    active: str  # active configuration (the transition's source while one runs)
    shape: ObjectShape = field(default_factory=lambda: Sphere(NOMINAL_SPHERE.radius))


@dataclass
class QPProblem:
    """One tick's QP: min ½xᵀHx + gᵀx s.t. A x = b, lb ≤ x ≤ ub, x = (θ̇, ν)."""

    H: np.ndarray  # (15, 15)
    g: np.ndarray  # (15,)
    A: np.ndarray  # (m, 15)
    b: np.ndarray  # (m,)
    lb: np.ndarray  # (15,)
    ub: np.ndarray  # (15,)
    eq_labels: list[str]  # one per row of A: "noslip/1/t1", "fix/pivot_2", "sync/pivots", ...
    roles: dict[int, Role]
    contact_data: dict[int, Contact] | tuple  # Contacts, or arrays turned into them on access
    goal: str
    #: no-slip rows of the driving contacts (J_h, Gᵀ), for odometry and tests
    drive_J: np.ndarray = field(default_factory=lambda: np.zeros((0, N_Q)))
    drive_G_T: np.ndarray = field(default_factory=lambda: np.zeros((0, N_NU)))
    #: linear rows of the support contacts (odometry's secondary rows)
    support_J: np.ndarray = field(default_factory=lambda: np.zeros((0, N_Q)))
    support_G_T: np.ndarray = field(default_factory=lambda: np.zeros((0, N_NU)))
    pivot_error_rad: float = 0.0  # max |target − θ| over the pivots with a target
    approach_gap_m: float = 0.0  # max gap of the joining fingers
    proximal_closing: np.ndarray = field(default_factory=lambda: np.zeros(3))  # sign per finger
    free: np.ndarray = field(default_factory=lambda: np.ones(N_Q, dtype=bool))  # no fix row

    @functools.cached_property
    def contacts(self) -> dict[int, Contact]:
        """The contacts used this tick, by finger (built on first access)."""
        if isinstance(self.contact_data, dict):
            return self.contact_data
        fingers, point, obj, normal, gap, axial = self.contact_data
        return {
            i: Contact(
                i,
                np.array(point[k], dtype=float),
                np.array(obj[k], dtype=float),
                np.array(normal[k], dtype=float),
                float(gap[k]),
                float(axial[k]),
                True,
            )
            for k, i in enumerate(fingers)
        }


@dataclass
class Command:
    """Joint commands in JOINT_NAMES order (what goes on ``cmd/joints``)."""

    position_rad: np.ndarray  # (9,) position targets
    velocity_rad_s: np.ndarray  # (9,) θ̇
    effort: np.ndarray  # (9,) effort limits [N·m]
    names: tuple[str, ...] = JOINT_NAMES


@dataclass
class Diagnostics:
    """What a tick reports besides the command."""

    twist: np.ndarray  # (6,) achieved ν
    remainder: np.ndarray  # (6,) ν_d − ν
    active_limits: list[str]
    status: str  # "solved" or the reason of a safe command
    iterations: int
    solve_time_us: float
    configuration: str  # active configuration
    goal: str
    progress: float  # transition progress 0..1 (1 when settled)
    active: bool  # goal configuration reached
    object_pose_G: pin.SE3
    noslip_residual: float = 0.0  # max |A x − b| over the hard rows


class _SolvedDiagnostics(Diagnostics):
    """A solved tick's :class:`Diagnostics`, two fields computed on first read.

    ``active_limits`` and ``noslip_residual`` are derived from the solution and the problem
    (neither changes after the tick); most ticks nobody reads them, so that the hot path
    does not pay for them. The values are the ones an eager computation gives.
    """

    def __init__(
        self, x: np.ndarray | None = None, problem: QPProblem | None = None, **fields: object
    ) -> None:
        """The solution ``x``, its problem and every other :class:`Diagnostics` field.

        Without ``x`` (``dataclasses.replace``, a copy): the plain dataclass constructor.
        """
        if x is None:
            Diagnostics.__init__(self, **fields)  # type: ignore[arg-type]
            return
        # Not the dataclass __init__: it would assign the two lazy fields.
        self.__dict__.update(fields)
        self._x = x
        self._problem = problem

    @functools.cached_property
    def active_limits(self) -> list[str]:  # type: ignore[override]
        """Free joints whose rate sits on a bound of the box (:func:`active_limits`)."""
        return active_limits(self._x, self._problem)

    @functools.cached_property
    def noslip_residual(self) -> float:  # type: ignore[override]
        """The largest |A x − b| over the hard rows (max(max r, −min r): fewer numpy calls)."""
        r = (self._problem.A @ self._x - self._problem.b).tolist()
        return max(max(r), -min(r)) if r else 0.0


def transition_roles(source: str, goal: str) -> dict[int, Role]:
    """Roles while going from ``source`` to ``goal`` (equal names: the settled roles)."""
    src, dst = CONTROL_ROLES[source], CONTROL_ROLES[goal]
    if source == goal:
        return dict(dst)
    out: dict[int, Role] = {}
    for i in FINGERS:
        used_src, used_dst = src[i] is not Role.OPEN, dst[i] is not Role.OPEN
        if used_src and used_dst:
            out[i] = dst[i]
        elif used_dst:
            out[i] = Role.APPROACH
        else:
            out[i] = Role.OPEN
    return out


def pivot_targets(config: Configuration) -> dict[int, float | None]:
    """Pivot angle each finger is held at; ``None`` for P fingers (their pivot is the motion)."""
    out: dict[int, float | None] = {}
    nominal = config.pivot_targets_rad()
    for i in FINGERS:
        out[i] = None if config.roles[i] == "P" else nominal[i]
    return out


def _clamp(value: float, lo: float, hi: float) -> float:
    """Scalar clip (np.clip costs microseconds on scalars)."""
    return lo if value < lo else hi if value > hi else value


_LIMITS: dict[int, tuple[HandModel, list[tuple[float, float, float]]]] = {}


def _bounds_lists(
    model: HandModel, theta: list[float], dt: float
) -> tuple[list[float], list[float]]:
    """:func:`_bounds` in floats, extended to x = (θ̇, ν) (ν: ±NU_BOUND): (lb, ub), 15 each.

    The URDF limits are read once per model (they are constants of the hand). Nine joints:
    float arithmetic is cheaper than five numpy calls; the same operations, the same values
    (rollers: ±inf − θ stays ±inf and clips to ±v).
    """
    cached = _LIMITS.get(id(model))
    if cached is None or cached[0] is not model:
        limits = list(
            zip(
                model.lower_rad.tolist(),
                model.upper_rad.tolist(),
                model.velocity_limit_rad_s.tolist(),
                strict=True,
            )
        )
        cached = _LIMITS[id(model)] = (model, limits)
    lo: list[float] = []
    hi: list[float] = []
    for (lower, upper, v), t in zip(cached[1], theta, strict=True):
        a = (lower - t) / dt
        a = -v if a < -v else a  # np.minimum(np.maximum(a, −v), v)
        lo.append(v if a > v else a)
        a = (upper - t) / dt
        a = -v if a < -v else a
        hi.append(v if a > v else a)
    return lo + [-NU_BOUND] * N_NU, hi + [NU_BOUND] * N_NU


def _bounds(model: HandModel, theta: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Box on θ̇: position limits over the tick within the velocity limits (rollers: ±v)."""
    v = model.velocity_limit_rad_s
    # Rollers: ±inf position limits clip to ±v (inf − θ stays inf, never NaN).
    lo = np.minimum(np.maximum((model.lower_rad - theta) / dt, -v), v)
    hi = np.minimum(np.maximum((model.upper_rad - theta) / dt, -v), v)
    return lo, hi


def build_problem_plain(
    model: HandModel,
    state: ControllerState,
    target: Target,
    dt: float,
    settings: ControllerSettings = DEFAULT_SETTINGS,
    update: bool = True,
) -> QPProblem:
    """The readable, per-contact assembly of one tick's QP (tests check the fast one by it).

    Same arguments and result as :func:`build_problem`.

    Args:
        model: the hand model.
        state: joint angles, object estimate, active configuration.
        target: desired twist and configuration (a different configuration than
            ``state.active`` means a transition toward it).
        dt: tick period [s].
        settings: weights and gains.
        update: recompute the kinematics (False when the caller already did at this θ).

    Raises:
        UnknownConfiguration: the target names no configuration.
        ContactError: a contact's geometry is degenerate.
    """
    s = settings
    theta = state.theta_rad
    goal = configuration(target.configuration)
    roles = transition_roles(state.active, goal.name)
    in_transition = goal.name != state.active
    if update:
        model.update(theta)
    centre = state.object_pose_G.translation
    p = model.params

    H = np.zeros((N_X, N_X))
    g = np.zeros(N_X)
    # Twist tracking: W = diag(1/L, 1/L, 1/L, 1, 1, 1) (× per-axis user weights).
    w_twist = np.empty(N_NU)
    w_twist[:3] = 1.0 / s.length_scale_m**2
    w_twist[3:] = 1.0
    if target.weights is not None:
        w_twist = w_twist * np.asarray(target.weights, dtype=float)
    nu_d = np.asarray(target.twist, dtype=float)
    idx_nu = np.arange(N_Q, N_X)
    H[idx_nu, idx_nu] = w_twist
    g[N_Q:] = -w_twist * nu_d
    idx_q = np.arange(N_Q)
    H[idx_q, idx_q] = s.regularisation

    lb = np.empty(N_X)
    ub = np.empty(N_X)
    lb[:N_Q], ub[:N_Q] = _bounds(model, theta, dt)
    lb[N_Q:], ub[N_Q:] = -NU_BOUND, NU_BOUND

    rows_a: list[np.ndarray] = []
    rows_b: list[float] = []
    labels: list[str] = []
    contacts_out: dict[int, Contact] = {}
    drive_j: list[np.ndarray] = []
    drive_g: list[np.ndarray] = []
    support_j: list[np.ndarray] = []
    support_g: list[np.ndarray] = []
    closing = np.zeros(3)
    approach_gap = 0.0
    w_lin = 1.0 / s.length_scale_m**2

    for k, i in enumerate(FINGERS):
        role = roles[i]
        if role is Role.OPEN:
            continue
        c = state.shape.contact_with_roller(
            state.object_pose_G, model.roller_placement(i), p.roller_radius, p.roller_length, i
        )
        contacts_out[i] = c
        n = c.normal_G
        jf = roller_point_jacobian(model, i, c.point_G)  # roller point: [v_p; ω_roller]
        gf = object_point_map(c.point_G, centre)  # object point: [v_p; ω_object] from ν
        lin = np.hstack((jf[:3], -gf[:3]))  # (3, 15), in G: J_p θ̇ − (v + ω × d)
        spin = np.concatenate((n @ jf[3:], -(n @ gf[3:])))
        nrow = n @ lin
        closing[k] = 1.0 if nrow[PROXIMAL_IDX[k]] >= 0.0 else -1.0
        gap_eff = max(c.gap_m, 0.0) + min(c.gap_m + s.compression_m, 0.0)
        gap_rate = _clamp(s.gap_gain * gap_eff / dt, -s.gap_rate_max_m_s, s.gap_rate_max_m_s)
        if role in (Role.DRIVE, Role.DRIVE_POINT):
            rows_a.append(lin)
            rows_b += list(gap_rate * n)
            labels += [f"noslip/{i}/x", f"noslip/{i}/y", f"noslip/{i}/z"]
            drive_j.append(jf[:3])
            drive_g.append(gf[:3])
            if role is Role.DRIVE:  # spin: penalised (see drive_spin_weight)
                H += s.drive_spin_weight * np.outer(spin, spin)
                drive_j.append((n @ jf[3:])[None, :])
                drive_g.append((n @ gf[3:])[None, :])
        elif role is Role.SUPPORT:
            rows_a.append(nrow[None, :])
            rows_b.append(gap_rate)
            labels.append(f"noslip/{i}/n")
            # tangential slip ‖(I − nnᵀ) lin x‖² = ‖lin x‖² − (nrow x)², and the spin
            w_t = s.slip_weight * w_lin
            H += w_t * (lin.T @ lin - np.outer(nrow, nrow)) + s.spin_weight * np.outer(spin, spin)
            support_j.append(jf[:3])
            support_g.append(gf[:3])
        else:  # APPROACH: close the gap at a bounded speed, softly
            approach_gap = max(approach_gap, c.gap_m)
            rate = _clamp(s.approach_gain_1_s * c.gap_m, -s.approach_rate_m_s, s.approach_rate_m_s)
            wa = s.approach_weight * w_lin
            H += wa * np.outer(nrow, nrow)
            g -= wa * rate * nrow

    # Fixed joint rates and pivots.
    pivots = pivot_targets(goal)
    pivot_error = 0.0
    p_fingers = [i for i in FINGERS if pivots[i] is None and roles[i] is not Role.OPEN]
    moving = set(goal.moving_joints().tolist())

    def fix(index: int, rate: float) -> None:
        row = np.zeros(N_X)
        row[index] = 1.0
        rows_a.append(row[None, :])
        rows_b.append(_clamp(float(rate), lb[index], ub[index]))
        labels.append(f"fix/{JOINT_NAMES[index]}")

    for k, i in enumerate(FINGERS):
        jp, jr, jx = PIVOT_IDX[k], ROLLER_IDX[k], PROXIMAL_IDX[k]
        tgt = pivots[i]
        if roles[i] is Role.OPEN:
            rate = (s.open_proximal_rad - theta[jx]) / dt
            fix(jx, _clamp(rate, -s.open_rate_rad_s, s.open_rate_rad_s))
            fix(jr, 0.0)
            fix(jp, 0.0)  # held where it is
            continue
        if not in_transition:
            for j in (jx, jr):
                if j not in moving:
                    H[j, j] += s.still_weight  # not the configuration's motion: kept still
        if tgt is None:
            continue  # P pivot: free (synchronised below)
        err = tgt - theta[jp]
        pivot_error = max(pivot_error, abs(err))
        if in_transition:
            rate = _clamp(err / dt, -s.transition_rate_rad_s, s.transition_rate_rad_s)
            rate = _clamp(rate, lb[jp], ub[jp])
            H[jp, jp] += s.pivot_drive_weight
            g[jp] -= s.pivot_drive_weight * rate
        else:
            fix(jp, err / dt)
    if len(p_fingers) >= 2 and not in_transition:
        # Synchronised P pivots: sign_i θ̇_pivot_i equal (finger 2's H is mirrored).
        ref = p_fingers[0]
        for i in p_fingers[1:]:
            row = np.zeros(N_X)
            row[PIVOT_IDX[ref - 1]] = math.copysign(1.0, H_PIVOT_RAD[ref])
            row[PIVOT_IDX[i - 1]] = -math.copysign(1.0, H_PIVOT_RAD[i])
            rows_a.append(row[None, :])
            rows_b.append(0.0)
            labels.append("sync/pivots")

    A = np.vstack(rows_a) if rows_a else np.zeros((0, N_X))
    return QPProblem(
        H=H,
        g=g,
        A=A,
        b=np.array(rows_b),
        lb=lb,
        ub=ub,
        eq_labels=labels,
        roles=roles,
        contact_data=contacts_out,
        goal=goal.name,
        drive_J=np.vstack(drive_j) if drive_j else np.zeros((0, N_Q)),
        drive_G_T=np.vstack(drive_g) if drive_g else np.zeros((0, N_NU)),
        support_J=np.vstack(support_j) if support_j else np.zeros((0, N_Q)),
        support_G_T=np.vstack(support_g) if support_g else np.zeros((0, N_NU)),
        pivot_error_rad=pivot_error,
        approach_gap_m=approach_gap,
        proximal_closing=closing,
        free=~np.isin(
            np.arange(N_Q), [JOINT_NAMES.index(lab[4:]) for lab in labels if lab[:4] == "fix/"]
        ),
    )


@dataclass(frozen=True)
class _Layout:
    """The tick-independent structure of the QP for a (source, goal) pair of configurations."""

    roles: dict[int, Role]
    in_transition: bool
    contact_fingers: tuple[int, ...]  # fingers whose contact is computed
    contact_index: np.ndarray  # their rows in roller_kinematics (finger − 1)
    contact_rows: np.ndarray  # indices into the stacked (K·5) contact rows → hard rows
    drive_rows: np.ndarray  # indices into the stacked contact rows: odometry primary rows
    support_rows: np.ndarray  # support fingers' linear rows (odometry secondary rows)
    support_soft: np.ndarray  # soft rows: support slip and spin, driving contacts' spin
    support_soft_w: np.ndarray  # their weights, as a column (S, 1)
    approach: np.ndarray  # positions (in contact_fingers) of joining fingers
    fixed_index: np.ndarray  # joint index of each fixed-rate row
    fixed_kind: np.ndarray  # 0: zero rate, 1: pivot hold, 2: open proximal
    fixed_target: np.ndarray  # pivot target [rad] (kind 1)
    fixed_rows: np.ndarray  # (F, 15) unit rows
    sync_rows: np.ndarray  # (S, 15)
    drive_pivots: np.ndarray  # transition: pivots driven softly
    drive_targets: np.ndarray
    error_pivots: np.ndarray  # pivots whose error counts for the progress
    error_targets: np.ndarray
    proximal_of: np.ndarray  # per contact finger: its proximal joint index
    still: np.ndarray  # joints of used fingers the configuration does not move (penalised)
    labels: list[str]
    free: np.ndarray  # (9,) bool: joints without a fixed-rate row
    # Constant parts of the problem, precomputed for the hot path:
    h_base: np.ndarray  # (15, 15) regularisation, still joints, default twist weights
    w_twist: np.ndarray  # (6,) default twist weights
    #: (K·5 + F + S, 15): the K contacts' five rows (template: the −v entries of the linear
    #: slip rows), then the fixed-rate and sync rows (complete). One copy per tick is filled.
    rows_all: np.ndarray
    #: Rows of ``rows_all`` taken by one gather: A's rows (hard contact rows, fixed, sync),
    #: then the odometry's drive and support rows, then the soft rows (sliced from it).
    gather: np.ndarray
    n_eq: int  # rows of A
    n_drive: int
    n_support: int
    fixed_hold: np.ndarray  # positions (in the fixed rows) of the pivot holds
    fixed_hold_joint: np.ndarray
    fixed_hold_target: np.ndarray
    fixed_open: np.ndarray  # positions of the opening proximals
    fixed_open_joint: np.ndarray
    closing_flat: np.ndarray  # flat indices in rows_all of the normal rows' proximal entries
    # The same as plain lists, for float arithmetic:
    closing_slot_list: list[int]  # finger − 1 of each contact finger
    w_twist_list: list[float]
    contact_index_list: list[int]
    contact_rows_list: list[int]
    fixed_index_list: list[int]
    fixed_hold_list: list[tuple[int, int, float]]  # (row, joint, target)
    fixed_open_list: list[tuple[int, int]]  # (row, joint)
    error_list: list[tuple[int, float]]  # (joint, target)


_LAYOUTS: dict[tuple[str, str, int], tuple[ControllerSettings, _Layout]] = {}


def _layout(source: str, goal_name: str, s: ControllerSettings) -> _Layout:
    """Cached :class:`_Layout` (pure function of its arguments).

    Keyed by the settings' identity (hashing the frozen dataclass costs microseconds per
    tick); the entry keeps the settings alive so that the identity cannot be reused.
    """
    key = (source, goal_name, id(s))
    cached = _LAYOUTS.get(key)
    if cached is not None and cached[0] is s:
        return cached[1]
    goal = configuration(goal_name)
    roles = transition_roles(source, goal.name)
    in_transition = goal.name != source
    w_lin = 1.0 / s.length_scale_m**2
    fingers = tuple(i for i in FINGERS if roles[i] is not Role.OPEN)
    contact_rows: list[int] = []
    labels: list[str] = []
    drive_rows: list[int] = []
    support_rows: list[int] = []
    support_soft: list[int] = []
    support_w: list[float] = []
    approach: list[int] = []
    names = ("x", "y", "z", "spin", "n")
    for k, i in enumerate(fingers):
        base = ROWS_PER_CONTACT * k
        role = roles[i]
        if role is Role.DRIVE:
            picks: tuple[int, ...] = (0, 1, 2)
            support_soft.append(base + 3)  # the spin, penalised
            support_w.append(s.drive_spin_weight)
        elif role is Role.DRIVE_POINT:
            picks = (0, 1, 2)
        elif role is Role.SUPPORT:
            picks = (4,)
            support_rows += [base, base + 1, base + 2]
            # ‖lin‖² − (n-row)² = tangential slip; plus the spin
            w_t = s.slip_weight * w_lin
            support_soft += [base, base + 1, base + 2, base + 4, base + 3]
            support_w += [w_t, w_t, w_t, -w_t, s.spin_weight]
        else:
            picks = ()
            approach.append(k)
        if role in (Role.DRIVE, Role.DRIVE_POINT):
            drive_rows += [base + r for r in picks]
            if role is Role.DRIVE:
                drive_rows.append(base + 3)  # odometry keeps the spin row
        contact_rows += [base + r for r in picks]
        labels += [f"noslip/{i}/{names[r]}" for r in picks]
    pivots = pivot_targets(goal)
    moving = set(goal.moving_joints().tolist())
    f_index: list[int] = []
    f_kind: list[int] = []
    f_target: list[float] = []
    d_piv: list[int] = []
    d_tgt: list[float] = []
    still: list[int] = []
    e_piv: list[int] = []
    e_tgt: list[float] = []

    def fix(j: int, kind: int, tgt: float = 0.0) -> None:
        f_index.append(j)
        f_kind.append(kind)
        f_target.append(tgt)
        labels.append(f"fix/{JOINT_NAMES[j]}")

    for k, i in enumerate(FINGERS):
        jp, jr, jx = int(PIVOT_IDX[k]), int(ROLLER_IDX[k]), int(PROXIMAL_IDX[k])
        tgt = pivots[i]
        if roles[i] is Role.OPEN:
            fix(jx, 2)
            fix(jr, 0)
            fix(jp, 0)  # held where it is
            continue
        if not in_transition:
            for j in (jx, jr):
                if j not in moving:
                    still.append(j)
        if tgt is None:
            continue
        e_piv.append(jp)
        e_tgt.append(tgt)
        if in_transition:
            d_piv.append(jp)
            d_tgt.append(tgt)
        else:
            fix(jp, 1, tgt)
    sync: list[np.ndarray] = []
    p_fingers = [i for i in FINGERS if pivots[i] is None and roles[i] is not Role.OPEN]
    if len(p_fingers) >= 2 and not in_transition:
        ref = p_fingers[0]
        for i in p_fingers[1:]:
            row = np.zeros(N_X)
            row[PIVOT_IDX[ref - 1]] = math.copysign(1.0, H_PIVOT_RAD[ref])
            row[PIVOT_IDX[i - 1]] = -math.copysign(1.0, H_PIVOT_RAD[i])
            sync.append(row)
            labels.append("sync/pivots")
    fixed_rows = np.zeros((len(f_index), N_X))
    fixed_rows[np.arange(len(f_index)), f_index] = 1.0
    ints = lambda v: np.array(v, dtype=int)  # noqa: E731
    w_twist = np.empty(N_NU)
    w_twist[:3] = 1.0 / s.length_scale_m**2
    w_twist[3:] = 1.0
    h_base = np.zeros((N_X, N_X))
    h_diag = h_base.reshape(-1)[:: N_X + 1]
    h_diag[:N_Q] = s.regularisation
    h_diag[ints(still)] += s.still_weight
    h_diag[N_Q:] = w_twist
    rows_template = np.zeros((len(fingers), ROWS_PER_CONTACT, N_X))
    rows_template[:, _EYE_ROWS, _EYE_COLS] = -1.0  # − v
    n_contact_rows = ROWS_PER_CONTACT * len(fingers)
    n_static = len(f_index) + len(sync)
    gather = [
        *contact_rows,
        *range(n_contact_rows, n_contact_rows + n_static),
        *drive_rows,
        *support_rows,
        *support_soft,
    ]
    kinds = np.array(f_kind, dtype=int)
    hold = np.flatnonzero(kinds == 1)
    opening = np.flatnonzero(kinds == 2)
    sync_rows = np.array(sync).reshape(-1, N_X)
    layout = _Layout(
        roles=roles,
        in_transition=in_transition,
        contact_fingers=fingers,
        contact_index=ints([i - 1 for i in fingers]),
        contact_rows=ints(contact_rows),
        drive_rows=ints(drive_rows),
        support_rows=ints(support_rows),
        support_soft=ints(support_soft),
        support_soft_w=np.array(support_w).reshape(-1, 1),
        approach=ints(approach),
        fixed_index=ints(f_index),
        fixed_kind=ints(f_kind),
        fixed_target=np.array(f_target),
        fixed_rows=fixed_rows,
        sync_rows=sync_rows,
        drive_pivots=ints(d_piv),
        drive_targets=np.array(d_tgt),
        error_pivots=ints(e_piv),
        error_targets=np.array(e_tgt),
        proximal_of=ints([PROXIMAL_IDX[i - 1] for i in fingers]),
        still=ints(still),
        labels=labels,
        free=~np.isin(np.arange(N_Q), f_index),
        h_base=h_base,
        w_twist=w_twist,
        rows_all=np.concatenate(
            (rows_template.reshape(n_contact_rows, N_X), fixed_rows, sync_rows)
        ),
        gather=ints(gather),
        n_eq=len(contact_rows) + n_static,
        n_drive=len(drive_rows),
        n_support=len(support_rows),
        fixed_hold=hold,
        fixed_hold_joint=ints(f_index)[hold],
        fixed_hold_target=np.array(f_target)[hold],
        fixed_open=opening,
        fixed_open_joint=ints(f_index)[opening],
        closing_flat=ints(
            [(ROWS_PER_CONTACT * k + 4) * N_X + PROXIMAL_IDX[i - 1] for k, i in enumerate(fingers)]
        ),
        closing_slot_list=[i - 1 for i in fingers],
        w_twist_list=w_twist.tolist(),
        contact_index_list=[i - 1 for i in fingers],
        contact_rows_list=[int(r) for r in contact_rows],
        fixed_index_list=[int(j) for j in f_index],
        fixed_hold_list=[(int(k), int(f_index[k]), float(f_target[k])) for k in hold],
        fixed_open_list=[(int(k), int(f_index[k])) for k in opening],
        error_list=[(int(j), float(t)) for j, t in zip(e_piv, e_tgt, strict=True)],
    )
    _LAYOUTS[key] = (s, layout)
    return layout


#: skew(v).reshape(9) = v @ _SKEW_MAP: cross-product matrices of stacked vectors, one matmul.
_SKEW_MAP = np.zeros((3, 9))
for _a, _b, _c, _sign in ((0, 1, 2, -1), (0, 2, 1, 1), (1, 0, 2, 1), (1, 2, 0, -1), (2, 0, 1, -1)):
    _SKEW_MAP[_c, 3 * _a + _b] = _sign
_SKEW_MAP[0, 7] = 1.0  # (2, 1) entry: v_x
del _a, _b, _c, _sign


def _skew_batch(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices (K×3×3) of K vectors (K×3)."""
    return (v @ _SKEW_MAP).reshape(-1, 3, 3)


#: The 5×6 row blocks T (over the roller frame's twist [v_C; ω]) and U (over ν) of
#: :func:`_sphere_side_rows` as one linear map of a contact's features
#: ``(e, n, e × n, d, n × d, 1)`` (16): ``(T, U).reshape(60) = features @ _SIDE_MAP``.
#: Every column has a single ±1 entry, so that the product copies (or negates) one feature
#: exactly; a (K, 16) @ (16, 60) matmul replaces building 60 floats per contact.
_SIDE_MAP = np.zeros((16, 60))
_E, _N, _EN, _D, _ND, _ONE = 0, 3, 6, 9, 12, 15
for _row, _entries in enumerate(
    (
        # T: linear slip J_v − [e]× J_ω, spin nᵀJ_ω, normal nᵀ(J_v − [e]× J_ω)
        ((0, _ONE, 1), (4, _E + 2, 1), (5, _E + 1, -1)),
        ((1, _ONE, 1), (3, _E + 2, -1), (5, _E, 1)),
        ((2, _ONE, 1), (3, _E + 1, 1), (4, _E, -1)),
        ((3, _N, 1), (4, _N + 1, 1), (5, _N + 2, 1)),
        ((0, _N, 1), (1, _N + 1, 1), (2, _N + 2, 1), (3, _EN, 1), (4, _EN + 1, 1), (5, _EN + 2, 1)),
        # U: −v + [d]× ω, −nᵀω, its normal component
        ((0, _ONE, -1), (4, _D + 2, -1), (5, _D + 1, 1)),
        ((1, _ONE, -1), (3, _D + 2, 1), (5, _D, -1)),
        ((2, _ONE, -1), (3, _D + 1, -1), (4, _D, 1)),
        ((3, _N, -1), (4, _N + 1, -1), (5, _N + 2, -1)),
        (
            (0, _N, -1),
            (1, _N + 1, -1),
            (2, _N + 2, -1),
            (3, _ND, 1),
            (4, _ND + 1, 1),
            (5, _ND + 2, 1),
        ),
    )
):
    for _col, _feature, _sign in _entries:
        _SIDE_MAP[_feature, 6 * _row + _col] = _sign
del _E, _N, _EN, _D, _ND, _ONE, _row, _entries, _col, _feature, _sign


def _sphere_side_rows(
    sphere_radius_m: float,
    centre: list[float],
    c: list[list[float]],
    axis: list[list[float]],
    r: float,
    half: float,
    gap_gain_1_s: float,
    gap_rate_max_m_s: float,
    compression_m: float,
) -> tuple[list, list, list, list, list, list, list] | None:
    """Sphere-on-roller-side contacts of K rollers in float arithmetic, with their row features.

    Per contact: point, object point, normal, gap, axial coordinate, the 16 features of
    its row blocks (``features @ _SIDE_MAP``: the 5×6 block T of the rows over the roller
    frame's twist [v_C; ω] — linear slip J_v − [e]× J_ω with e = p − C, spin nᵀJ_ω, normal
    nᵀ(J_v − [e]× J_ω) — and the 5×6 block U over ν — −v + [d]× ω with d = p − o, −nᵀω,
    its normal component) and the five right-hand sides (gap correction along n, 0 on the
    spin, its normal part). ``None`` when a contact is off a roller's side (the caller
    takes the exact method).

    Raises:
        ContactError: the centre lies on a roller axis.
    """
    ox, oy, oz = centre
    points, objs, normals, gaps, axials, rhs = [], [], [], [], [], []
    features: list[float] = []  # K × 16, row-major
    for (cx, cy, cz), (ax, ay, az) in zip(c, axis, strict=True):
        rx, ry, rz = ox - cx, oy - cy, oz - cz
        axial = ax * rx + ay * ry + az * rz
        rx, ry, rz = rx - axial * ax, ry - axial * ay, rz - axial * az
        rho = math.sqrt(rx * rx + ry * ry + rz * rz)
        if rho < 1e-12:
            raise ContactError("object centre on a roller axis")
        if abs(axial) > half:
            return None
        n0, n1, n2 = rx / rho, ry / rho, rz / rho
        px = cx + axial * ax + r * n0
        py = cy + axial * ay + r * n1
        pz = cz + axial * az + r * n2
        gap = rho - r - sphere_radius_m
        e0, e1, e2 = px - cx, py - cy, pz - cz
        d0, d1, d2 = px - ox, py - oy, pz - oz
        points.append((px, py, pz))
        objs.append(
            (ox - sphere_radius_m * n0, oy - sphere_radius_m * n1, oz - sphere_radius_m * n2)
        )
        normals.append((n0, n1, n2))
        gaps.append(gap)
        axials.append(axial)
        features += (
            *(e0, e1, e2, n0, n1, n2),
            *(e1 * n2 - e2 * n1, e2 * n0 - e0 * n2, e0 * n1 - e1 * n0),
            *(d0, d1, d2),
            *(n1 * d2 - n2 * d1, n2 * d0 - n0 * d2, n0 * d1 - n1 * d0),
            1.0,
        )
        gap_eff = max(gap, 0.0) + min(gap + compression_m, 0.0)
        rate = gap_gain_1_s * gap_eff
        rate = -gap_rate_max_m_s if rate < -gap_rate_max_m_s else min(rate, gap_rate_max_m_s)
        rhs += (rate * n0, rate * n1, rate * n2, 0.0, rate)
    return points, objs, normals, gaps, axials, features, rhs


def roller_kinematics(model: HandModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres (3×3), Z axes (3×3) and Jacobians (3×6×9) of the roller frames C_1..C_3 in G.

    Read from the data of the last ``model.update``: computed once per tick and shared by
    the contact fit and the QP assembly.
    """
    data = model.data
    frames = model.roller_frames
    oMf = data.oMf
    placements = np.array([oMf[f].homogeneous for f in frames])  # (3, 4, 4)
    lwa = pin.LOCAL_WORLD_ALIGNED
    jac = np.array([pin.getFrameJacobian(model.model, data, f, lwa) for f in frames])
    centres = placements[:, :3, 3]
    axes = placements[:, :3, 2]
    return centres, axes, jac


def build_problem(
    model: HandModel,
    state: ControllerState,
    target: Target,
    dt: float,
    settings: ControllerSettings = DEFAULT_SETTINGS,
    update: bool = True,
    kinematics: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> QPProblem:
    """Assemble one tick's QP (the model is updated at ``state.theta_rad`` unless told not to).

    Vectorised over the contacts, with the tick-independent structure (and the constant
    parts of H and A) cached per pair of configurations; :func:`build_problem_plain` is the
    same problem written per contact.

    Args:
        model: the hand model.
        state: joint angles, object estimate, active configuration.
        target: desired twist and configuration (a different configuration than
            ``state.active`` means a transition toward it).
        dt: tick period [s].
        settings: weights and gains.
        update: recompute the kinematics (False when the caller already did at this θ).
        kinematics: :func:`roller_kinematics` at this θ (implies ``update=False``).

    Raises:
        UnknownConfiguration: the target names no configuration.
        ContactError: a contact's geometry is degenerate.
    """
    s = settings
    theta = state.theta_rad
    lay = _layout(state.active, target.configuration, s)
    if kinematics is None:
        if update:
            model.update(theta)
        kinematics = roller_kinematics(model)
    pose = state.object_pose_G
    centre = pose.translation
    hp = model.params
    fingers = lay.contact_fingers
    n_c = len(fingers)
    th = theta.tolist()

    H = lay.h_base.copy()
    # g = (0, −W ν_d) and the box, in floats (one array each: numpy's per-call cost
    # exceeds the arithmetic on 15 entries).
    w_twist = lay.w_twist_list
    if target.weights is not None:
        user = np.broadcast_to(np.asarray(target.weights, dtype=float), (N_NU,)).tolist()
        w_twist = [w * u for w, u in zip(w_twist, user, strict=True)]
        for k, w in enumerate(w_twist, N_Q):
            H[k, k] = w
    twist = np.asarray(target.twist, dtype=float).tolist()
    g_list = [0.0] * N_Q + [-w * t for w, t in zip(w_twist, twist, strict=True)]
    lo, hi = _bounds_lists(model, th, dt)
    bounds = np.array((lo, hi))
    lb, ub = bounds[0], bounds[1]

    contacts_out: dict[int, Contact] | tuple = {}
    approach_gap = 0.0
    closing = [0.0, 0.0, 0.0]
    rows_all = lay.rows_all.copy()  # contact rows' template, then the fixed and sync rows
    if n_c:
        jac = kinematics[2] if n_c == 3 else kinematics[2][lay.contact_index]  # (K, 6, 9)
        rows = rows_all[: ROWS_PER_CONTACT * n_c].reshape(n_c, ROWS_PER_CONTACT, N_X)
        fast = None
        if isinstance(state.shape, Sphere):
            c_all, axis_all = kinematics[0].tolist(), kinematics[1].tolist()
            if n_c < 3:
                c_all = [c_all[k] for k in lay.contact_index_list]
                axis_all = [axis_all[k] for k in lay.contact_index_list]
            fast = _sphere_side_rows(
                state.shape.radius_m,
                centre.tolist(),
                c_all,
                axis_all,
                hp.roller_radius,
                0.5 * hp.roller_length,
                s.gap_gain / dt,
                s.gap_rate_max_m_s,
                s.compression_m,
            )
        if fast is not None:
            point, obj, normal, gap, axial, features, rhs = fast
            contacts_out = (fingers, point, obj, normal, gap, axial)
            tu = (np.array(features).reshape(n_c, 16) @ _SIDE_MAP).reshape(
                n_c, 2, ROWS_PER_CONTACT, 6
            )
            np.matmul(tu[:, 0], jac, out=rows[:, :, :N_Q])
            rows[:, :, N_Q:] = tu[:, 1]
            b_contact = [rhs[r] for r in lay.contact_rows_list]
        else:  # off the roller's end (or another shape): the exact method
            c = kinematics[0][lay.contact_index]
            cs = [
                state.shape.contact_with_roller(
                    pose, model.roller_placement(i), hp.roller_radius, hp.roller_length, i
                )
                for k, i in enumerate(fingers)
            ]
            point = np.array([x.point_G for x in cs])
            normal = np.array([x.normal_G for x in cs])
            gap_arr = np.array([x.gap_m for x in cs])
            gap = gap_arr.tolist()
            contacts_out = {x.finger: x for x in cs}
            # Per contact, five rows over x = (θ̇, ν), in G: the linear slip x, y, z
            # (J_p θ̇ − v − ω × d), the spin about the normal and the normal slip.
            jv, jw = jac[:, :3], jac[:, 3:]
            # [e]× for e = p − C (roller material point: J_v − [e]× J_ω) and [d]× for
            # d = p − o (− ω × d = [d]× ω), both from one matmul
            skews = (np.concatenate((point - c, point - centre)) @ _SKEW_MAP).reshape(2, n_c, 3, 3)
            rows[:, :3, :N_Q] = jv - skews[0] @ jw
            rows[:, :3, N_Q + 3 :] = skews[1]
            n_row = normal[:, None, :]
            rows[:, 3, :N_Q] = (n_row @ jw)[:, 0]
            rows[:, 3, N_Q + 3 :] = -normal
            rows[:, 4] = (n_row @ rows[:, :3])[:, 0]
            gap_eff = np.maximum(gap_arr, 0.0) + np.minimum(gap_arr + s.compression_m, 0.0)
            gap_rate = np.minimum(
                np.maximum(s.gap_gain / dt * gap_eff, -s.gap_rate_max_m_s), s.gap_rate_max_m_s
            )
            b_all = np.empty((n_c, ROWS_PER_CONTACT))
            b_all[:, :3] = gap_rate[:, None] * normal
            b_all[:, 3] = 0.0
            b_all[:, 4] = gap_rate
            b_contact = b_all.reshape(-1)[lay.contact_rows].tolist()
        for slot, v in zip(
            lay.closing_slot_list, rows_all.take(lay.closing_flat).tolist(), strict=True
        ):
            closing[slot] = 1.0 if v >= 0.0 else -1.0
    else:
        b_contact = []
        gap = []
    # One gather: A (hard contact rows, fixed, sync), the odometry rows, the soft rows.
    picked = rows_all[lay.gather]
    m, nd, ns = lay.n_eq, lay.n_drive, lay.n_support
    A = picked[:m]
    drive = picked[m : m + nd]
    support = picked[m + nd : m + nd + ns]
    if len(lay.support_soft):
        soft = picked[m + nd + ns :]
        H += soft.T @ (lay.support_soft_w * soft)
    g = np.array(g_list)
    if len(lay.approach):
        wa = s.approach_weight / s.length_scale_m**2
        for k in lay.approach:
            soft = rows[k, 4]
            rate = _clamp(s.approach_gain_1_s * gap[k], -s.approach_rate_m_s, s.approach_rate_m_s)
            H += wa * np.outer(soft, soft)
            g -= wa * rate * soft
        approach_gap = max(gap[k] for k in lay.approach)

    # Fixed joint rates: zero, pivot holds, opening proximals; within the box (floats).
    rate = [0.0] * (len(lay.fixed_index_list) + len(lay.sync_rows))
    for pos, j, tgt in lay.fixed_hold_list:
        rate[pos] = (tgt - th[j]) / dt
    v_open = s.open_rate_rad_s
    for pos, j in lay.fixed_open_list:
        rate[pos] = _clamp((s.open_proximal_rad - th[j]) / dt, -v_open, v_open)
    for pos, j in enumerate(lay.fixed_index_list):
        r_j, lo_j, hi_j = rate[pos], lo[j], hi[j]
        rate[pos] = lo_j if r_j < lo_j else hi_j if r_j > hi_j else r_j  # _clamp, inlined
    # Transition: pivots driven softly at a bounded rate.
    if len(lay.drive_pivots):
        jp_ = lay.drive_pivots
        r = np.clip(
            (lay.drive_targets - theta[jp_]) / dt, -s.transition_rate_rad_s, s.transition_rate_rad_s
        )
        r = np.minimum(np.maximum(r, lb[jp_]), ub[jp_])
        H[jp_, jp_] += s.pivot_drive_weight
        g[jp_] -= s.pivot_drive_weight * r
    pivot_error = 0.0
    for j, tgt in lay.error_list:
        err = abs(tgt - th[j])
        if err > pivot_error:
            pivot_error = err
    return QPProblem(
        H=H,
        g=g,
        A=A,
        b=np.array(b_contact + rate),
        lb=lb,
        ub=ub,
        eq_labels=lay.labels,
        roles=lay.roles,
        contact_data=contacts_out,
        goal=target.configuration,
        drive_J=drive[:, :N_Q],
        drive_G_T=-drive[:, N_Q:],
        support_J=support[:, :N_Q],
        support_G_T=-support[:, N_Q:],
        pivot_error_rad=pivot_error,
        approach_gap_m=approach_gap,
        proximal_closing=np.array(closing),
        free=lay.free,
    )


def solve_reference(
    problem: QPProblem, solver: str = "proxqp", eps_abs: float = 1e-9
) -> np.ndarray:
    """Solve a problem through ``qpsolvers.solve_qp`` (the reference path, not the hot path).

    Args:
        problem: the tick's QP.
        solver: any solver qpsolvers has installed.
        eps_abs: absolute tolerance of the solver.

    Raises:
        SolverError: the solver found no solution.
    """
    import qpsolvers

    x = qpsolvers.solve_qp(
        problem.H,
        problem.g,
        A=problem.A if problem.A.size else None,
        b=problem.b if problem.A.size else None,
        lb=problem.lb,
        ub=problem.ub,
        solver=solver,
        eps_abs=eps_abs,
        eps_rel=0.0,
    )
    if x is None or not np.all(np.isfinite(x)):
        raise SolverError(f"{solver}: no solution")
    return np.asarray(x)


def active_limits(x: np.ndarray, problem: QPProblem, tol: float = 1e-7) -> list[str]:
    """Names of the free joints whose rate sits on a bound of the box (position or velocity)."""
    # Floats over the nine joints: numpy's per-call cost exceeds this arithmetic (per tick).
    q = x[:N_Q].tolist()
    lo, hi = problem.lb[:N_Q].tolist(), problem.ub[:N_Q].tolist()
    return [
        JOINT_NAMES[j]
        for j, (qj, lj, uj, free) in enumerate(zip(q, lo, hi, problem.free.tolist(), strict=True))
        if free and min(qj - lj, uj - qj) < tol
    ]


_PRESS: dict[tuple[int, float], tuple[dict[int, Role], list[float]]] = {}
_PROXIMAL_LIST: list[int] = PROXIMAL_IDX.tolist()


def _press_preload(roles: dict[int, Role], preload_rad: float) -> list[float]:
    """Preload [rad] per proximal: ``preload_rad`` on the fingers in contact, else 0.

    Cached by the roles' identity (the layouts' dicts); the entry keeps them alive. The
    caller must not modify the list.
    """
    key = (id(roles), preload_rad)
    cached = _PRESS.get(key)
    if cached is None or cached[0] is not roles:
        if len(_PRESS) > 256:  # roles dicts built outside the layouts: keep it bounded
            _PRESS.clear()
        press = [preload_rad * float(roles.get(i) in _PRESSING) for i in FINGERS]
        cached = _PRESS[key] = (roles, press)
    return cached[1]


_TOUCHING: dict[int, tuple[dict[int, Role], tuple[int, ...]]] = {}


def _touching(roles: dict[int, Role]) -> tuple[int, ...]:
    """Fingers whose role keeps them on the object (driving or supporting).

    Cached by the roles' identity (the layouts' dicts, reused every tick); the entry keeps
    them alive so that the identity cannot be reused.
    """
    cached = _TOUCHING.get(id(roles))
    if cached is None or cached[0] is not roles:
        if len(_TOUCHING) > 256:  # roles dicts built outside the layouts: keep it bounded
            _TOUCHING.clear()
        fingers = tuple(i for i, r in roles.items() if r not in (Role.OPEN, Role.APPROACH))
        cached = _TOUCHING[id(roles)] = (roles, fingers)
    return cached[1]


def _approach_speeds(
    problem: QPProblem, nu: np.ndarray, centre_G: np.ndarray
) -> tuple[list[float], list[tuple[float, float, float] | None]]:
    """Per finger: the speed [m/s] at which the object moves toward its roller, and the normal.

    The speed is along the contact normal, for the twist ``nu`` (G, about ``centre_G``); the
    normal is the unit normal from the roller into the object in G. A finger without a
    contact this tick has speed 0 and normal None. (Plain floats: three contacts.)
    """
    data = problem.contact_data
    if isinstance(data, dict):
        items = [(c.finger, c.object_point_G.tolist(), c.normal_G.tolist()) for c in data.values()]
    else:  # the fast assembly's float tuples
        fingers, _, obj, normal, _, _ = data
        items = zip(fingers, obj, normal, strict=True)
    vx, vy, vz, wx, wy, wz = nu.tolist()
    cx, cy, cz = centre_G.tolist()
    speeds = [0.0, 0.0, 0.0]
    normals: list[tuple[float, float, float] | None] = [None, None, None]
    for i, (ox, oy, oz), (nx, ny, nz) in items:
        dx, dy, dz = ox - cx, oy - cy, oz - cz
        ux, uy, uz = vx + wy * dz - wz * dy, vy + wz * dx - wx * dz, vz + wx * dy - wy * dx
        speeds[i - 1] = -(nx * ux + ny * uy + nz * uz)
        normals[i - 1] = (nx, ny, nz)
    return speeds, normals


def _yield_targets(
    speeds: list[float],
    normals: list[tuple[float, float, float] | None],
    pressing: list[bool],
    settings: ControllerSettings,
) -> tuple[list[float], float]:
    """Per finger, how much it yields (0..1), and how decisive [m/s] the motion is for that.

    A pressing finger yields as fast as the object moves toward it *and* away from a finger
    opposite it (that one pushes). The decisiveness is the largest such speed beyond the
    deadband: a motion toward (or away from) both fingers of an opposed pair, or along the
    normals of none, decides nothing.
    """
    opposed_cos = settings.opposed_cos
    deadband = settings.yield_deadband_m_s
    full_speed = settings.yield_speed_m_s
    targets = [0.0, 0.0, 0.0]
    decisive = -math.inf
    for i in range(3):
        ni = normals[i]
        if not pressing[i] or ni is None:
            continue
        best = -math.inf
        for j in range(3):
            nj = normals[j]
            if j == i or not pressing[j] or nj is None:
                continue
            if ni[0] * nj[0] + ni[1] * nj[1] + ni[2] * nj[2] < opposed_cos:
                best = max(best, min(speeds[i], -speeds[j]))
        speed = best - deadband
        decisive = max(decisive, speed)
        targets[i] = _clamp(speed / full_speed, 0.0, 1.0)
    return targets, decisive


#: Rows of :func:`roller_kinematics` per tuple of fingers.
_FINGER_ROWS = {
    fs: np.array([i - 1 for i in fs])
    for fs in ((1,), (2,), (3,), (1, 2), (1, 3), (2, 3), (1, 2, 3))
}


class Controller:
    """The pure per-tick controller: ``step(joint_state, target, dt) -> (Command, Diagnostics)``.

    It keeps the object estimate (odometry), the active configuration and the proxsuite
    dense QP workspaces (one per number of equality rows), warm-started every tick.
    """

    def __init__(
        self,
        model: HandModel | None = None,
        configuration_name: str = "VVV",
        object_pose_G: pin.SE3 | None = None,
        shape: ObjectShape | None = None,
        settings: ControllerSettings = DEFAULT_SETTINGS,
        grip: dict[str, np.ndarray] | None = None,
        object_mass_kg: float = NOMINAL_SPHERE.mass_kg,
        friction: float = NOMINAL_SPHERE.friction,
        grip_margin: float = 2.0,
        effort_limits: np.ndarray | None = None,
    ) -> None:
        """Allocate the QP workspace and start the estimate at the nominal grasp.

        Args:
            model: the hand model (loaded from the URDF when omitted).
            configuration_name: the configuration the hand starts in.
            object_pose_G: initial object pose (default: the nominal grasp's).
            shape: the object shape (default: the nominal sphere).
            settings: weights, gains, tolerances.
            grip: effort limits (9) per configuration; default: the grip-force QP of
                :mod:`rollerctl.grasp_force` for ``object_mass_kg``, ``friction`` and
                ``grip_margin`` at each configuration's nominal grasp.
            object_mass_kg: object mass for the grip table [kg].
            friction: Coulomb friction coefficient for the grip table.
            grip_margin: factor on gravity the grip must resist.
            effort_limits: one fixed effort vector (9) for every configuration (overrides
                ``grip``).
        """
        from proxsuite import proxqp

        from rollerctl.configurations import nominal_grasp
        from rollerctl.odometry import Odometry

        self.model = model or HandModel()
        self.settings = settings
        config = configuration(configuration_name)
        self.shape = shape or Sphere(NOMINAL_SPHERE.radius)
        if object_pose_G is None:
            radius = getattr(self.shape, "radius_m", NOMINAL_SPHERE.radius)
            grasp = nominal_grasp(config.name, radius, self.model)
            object_pose_G = pin.SE3(np.eye(3), grasp.object_position_G.copy())
        self.odometry = Odometry(object_pose_G)
        self.active = config.name
        self.goal = config.name
        self._span_rad = 0.0
        self._span_m = 0.0
        if effort_limits is not None:
            fixed = np.asarray(effort_limits, dtype=float)
            grip = dict.fromkeys(MODES, fixed)
        elif grip is None:
            from rollerctl.grasp_force import grip_table

            radius = getattr(self.shape, "radius_m", NOMINAL_SPHERE.radius)
            grip = grip_table(self.model, radius, object_mass_kg, friction, grip_margin)
        self.grip = {k: np.asarray(v, dtype=float) for k, v in grip.items()}
        self._proxqp = proxqp
        # One dense workspace per number of equality rows, allocated on first use and
        # warm-started from its own last result: a workspace sized to the layout's rows
        # factorises a smaller KKT system than one padded with zero rows (proxsuite's solve
        # time about -30 %, same iterates up to rounding).
        self._workspaces: dict[int, list] = {}  # rows -> [QP, initialised]
        self._C = np.zeros((0, N_X))
        self._empty = np.zeros(0)
        self._solved = proxqp.QPSolverOutput.PROXQP_SOLVED
        self._last_problem: QPProblem | None = None
        self.last_problem: QPProblem | None = None
        self._reference: list[float] | None = None  # integrated joint reference [rad]
        self._limits = (self.model.lower_rad.tolist(), self.model.upper_rad.tolist())
        self._yielding = [0.0, 0.0, 0.0]  # per proximal: 0 presses, 1 yields (see _command)

    @property
    def object_pose_G(self) -> pin.SE3:
        """The current object estimate."""
        return self.odometry.pose_G

    def reset(self, object_pose_G: pin.SE3, configuration_name: str | None = None) -> None:
        """Restart the estimate (and optionally the configuration) from a known pose."""
        self.odometry.reset(object_pose_G)
        if configuration_name is not None:
            self.active = self.goal = configuration(configuration_name).name
        self._last_problem = None
        self._yielding = [0.0, 0.0, 0.0]
        self._reference = None

    def correct(self, measured_pose_G: pin.SE3, gain: float = 0.1) -> None:
        """Blend an external object pose measurement into the estimate."""
        self.odometry.correct(measured_pose_G, gain)

    def _workspace(self, rows: int) -> list:
        """The proxsuite workspace for ``rows`` equality rows (allocated on first use)."""
        ws = self._workspaces.get(rows)
        if ws is None:
            qp = self._proxqp.dense.QP(N_X, rows, 0, True)
            st = qp.settings
            st.eps_abs = self.settings.eps_abs
            st.eps_rel = 0.0
            st.max_iter = self.settings.max_iter
            st.verbose = False
            st.compute_timings = True
            ws = self._workspaces[rows] = [qp, False]
        return ws

    def _solve(self, problem: QPProblem) -> tuple[np.ndarray | None, str, int, float]:
        ws = self._workspace(problem.A.shape[0])
        qp = ws[0]
        if ws[1]:
            qp.update(
                H=problem.H,
                g=problem.g,
                A=problem.A,
                b=problem.b,
                l_box=problem.lb,
                u_box=problem.ub,
                update_preconditioner=False,
            )
            qp.solve()
            info = qp.results.info
            if info.status == self._solved:
                return np.array(qp.results.x), "solved", info.iter, info.solve_time
        # First use, or the warm start failed: initialise afresh (cold start) and solve.
        qp.settings.initial_guess = self._proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        qp.init(
            H=problem.H,
            g=problem.g,
            A=problem.A,
            b=problem.b,
            C=self._C,
            l=self._empty,
            u=self._empty,
            l_box=problem.lb,
            u_box=problem.ub,
        )
        qp.solve()
        # Only after a solve: warm-starting before any result segfaults (proxsuite 0.8).
        qp.settings.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        ws[1] = True
        info = qp.results.info
        ok = info.status == self._solved
        name = "solved" if ok else str(info.status).rsplit(".", 1)[-1].lower()
        x = np.array(qp.results.x) if ok else None
        return x, name, int(info.iter), float(info.solve_time)

    def step(
        self, joint_state: JointState, target: Target, dt: float
    ) -> tuple[Command, Diagnostics]:
        """One tick: odometry, contacts, QP, command.

        Args:
            joint_state: measured joint angles and rates (JOINT_NAMES order).
            target: desired twist and configuration.
            dt: tick period [s].

        Returns:
            The command and the tick's diagnostics. A failed solve or an invalid input gives
            a safe command (zero rates, positions held within limits) with its status.
        """
        theta = np.asarray(joint_state.position_rad, dtype=float)
        theta_dot = np.asarray(joint_state.velocity_rad_s, dtype=float)
        twist_d = np.asarray(target.twist, dtype=float)
        bad = (
            theta.shape != (N_Q,)
            or theta_dot.shape != (N_Q,)
            or twist_d.shape != (N_NU,)
            # one sum propagates any NaN/inf (inf − inf is NaN): cheaper than three isfinite
            or not math.isfinite(float(theta.sum() + theta_dot.sum() + twist_d.sum()))
            or not (dt > 0.0 and math.isfinite(dt))
            or target.configuration not in CONTROL_ROLES
        )
        if bad:
            return self._safe(theta, "invalid input", 0, 0.0, target)
        # Odometry over the last period, with last tick's no-slip rows (explicit Euler).
        last = self._last_problem
        if last is not None and last.drive_J.shape[0]:
            self.odometry.integrate(
                last.drive_J, last.drive_G_T, theta_dot, dt, last.support_J, last.support_G_T
            )
        if target.configuration != self.goal:  # a new transition (or its cancellation)
            self.goal = target.configuration
            self._span_rad = 0.0
            self._span_m = 0.0
        # Kinematics once per tick, shared by the contact fit and the QP assembly.
        self.model.update(theta)
        kinematics = roller_kinematics(self.model)
        self._fit_contacts(theta, kinematics)
        state = ControllerState(theta, self.odometry.pose_G, self.active, self.shape)
        goal_target = Target(target.twist, self.goal, target.weights)
        try:
            problem = build_problem(
                self.model, state, goal_target, dt, self.settings, kinematics=kinematics
            )
        except ContactError as exc:
            return self._safe(theta, f"contact: {exc}", 0, 0.0, target)
        self._last_problem = problem
        self.last_problem = problem
        x, status, iters, solve_us = self._solve(problem)
        if x is None or not math.isfinite(float(x.sum())):
            return self._safe(theta, status, iters, solve_us, target)
        np.minimum(np.maximum(x, problem.lb, out=x), problem.ub, out=x)  # x is ours
        # Transition bookkeeping.
        progress, reached = self._progress(problem)
        if reached and self.active != self.goal:
            self.active = self.goal
            self._span_rad = 0.0
            self._span_m = 0.0
        q_dot = x[:N_Q]
        nu = x[N_Q:]
        command = self._command(theta, q_dot, nu, problem, dt)
        diag = _SolvedDiagnostics(  # active limits and residual: computed when read
            x,
            problem,
            twist=nu.copy(),
            remainder=twist_d - nu,
            status=status,
            iterations=iters,
            solve_time_us=solve_us,
            configuration=self.active,
            goal=self.goal,
            progress=progress,
            active=self.active == self.goal,
            object_pose_G=self.odometry.pose_G,
        )
        return command, diag

    def contact_fingers(self) -> tuple[int, ...]:
        """Fingers touching the object in the last tick (driving or supporting)."""
        problem = self._last_problem
        roles = problem.roles if problem is not None else CONTROL_ROLES[self.active]
        return _touching(roles)

    def _fit_contacts(
        self, theta: np.ndarray, kinematics: tuple[np.ndarray, np.ndarray, np.ndarray]
    ) -> None:
        """Move the estimated centre to fit the measured contacts (model updated at ``theta``).

        The joints measure the object's centre along the contact normals; odometry alone
        does not see the compliance of a squeezed contact and drifts. See
        :mod:`rollerctl.estimation`; a sphere on the rollers' sides takes the vectorised
        fit on this tick's roller placements, anything else the exact contact method.
        """
        gain = self.settings.contact_fit_gain
        fingers = self.contact_fingers()
        if gain <= 0.0 or not fingers:
            return
        try:
            if isinstance(self.shape, Sphere):
                centres, axes = kinematics[0], kinematics[1]
                if len(fingers) < 3:
                    sel = _FINGER_ROWS[fingers]
                    centres, axes = centres[sel], axes[sel]
                hp = self.model.params
                fit = fit_sphere_centre(
                    self.shape.radius_m,
                    self.odometry.pose_G.translation,
                    centres,
                    axes,
                    hp.roller_radius,
                    hp.roller_length,
                )
                if fit is not None:
                    self.odometry.correct_position(fit[0], gain)
                    return
            pose, _ = fit_centre_to_contacts(
                self.model, theta, self.shape, self.odometry.pose_G, fingers
            )
        except ContactError:
            return
        self.odometry.correct(pose, gain)

    def _progress(self, problem: QPProblem) -> tuple[float, bool]:
        if self.active == self.goal:
            return 1.0, True
        self._span_rad = max(self._span_rad, problem.pivot_error_rad)
        self._span_m = max(self._span_m, problem.approach_gap_m)
        s = self.settings
        reached = (
            problem.pivot_error_rad <= s.pivot_tolerance_rad
            and problem.approach_gap_m <= s.contact_tolerance_m
        )
        progress = min(
            1.0 if self._span_rad <= 0 else 1.0 - problem.pivot_error_rad / self._span_rad,
            1.0 if self._span_m <= 0 else 1.0 - problem.approach_gap_m / self._span_m,
        )
        return (1.0 if reached else _clamp(progress, 0.0, 0.999)), reached

    def _command(
        self, theta: np.ndarray, q_dot: np.ndarray, nu: np.ndarray, problem: QPProblem, dt: float
    ) -> Command:
        # The reference integrates the commanded rates, so that a finger that must yield
        # gets a target behind it (re-anchoring on the measured angle every tick would leave
        # two current-limited fingers pressing against each other, the object held still);
        # it stays within a band of the measurement (no wind-up).
        # (Plain floats over the nine joints: numpy's per-call cost exceeds the arithmetic;
        # the same operations as np.minimum(np.maximum(...)), the same values.)
        s = self.settings
        band = s.reference_band_rad
        th = theta.tolist()
        qd = q_dot.tolist()
        ref = []
        for r, t, v in zip(th if self._reference is None else self._reference, th, qd, strict=True):
            r += v * dt
            lo, hi = t - band, t + band
            r = lo if r < lo else r
            ref.append(hi if r > hi else r)
        self._reference = ref
        # Fingers in contact press into the object. A joining finger does not: it tracks its
        # reference exactly, so that it meets the object with its reference on the contact
        # (a preload while approaching would leave the reference a preload behind it).
        press = _press_preload(problem.roles, s.preload_rad)
        effort = self.effort_limits
        y = self._update_yielding(press, problem, nu)
        # A finger that starts to yield holds where it is: its reference, which led it while
        # it pushed, is re-anchored on the measurement (else it pushes on for a moment).
        for j, y_new, y_old in zip(_PROXIMAL_LIST, y, self._yielding, strict=True):
            if y_new > y_old:
                ref[j] += (y_new - y_old) * (th[j] + qd[j] * dt - ref[j])
        self._yielding = y
        position = ref.copy()
        if any(y):
            press = [p * (1.0 - yk) for p, yk in zip(press, y, strict=True)]
            gain = s.yield_effort_gain
            for j, yk in zip(_PROXIMAL_LIST, y, strict=True):
                effort[j] *= 1.0 + gain * yk
        closing = problem.proximal_closing.tolist()
        for j, p, c in zip(_PROXIMAL_LIST, press, closing, strict=True):
            position[j] += p * c
        position = [  # within the limits: np.minimum(np.maximum(position, lower), upper)
            hi if a > hi else lo if a < lo else a
            for a, lo, hi in zip(position, *self._limits, strict=True)
        ]
        return Command(np.array(position), q_dot.copy(), effort)

    def _update_yielding(
        self, press: list[float], problem: QPProblem, nu: np.ndarray
    ) -> list[float]:
        """How much each proximal yields this tick (0 presses, 1 holds position; 0 if not pressing).

        The pressing finger the object moves toward, away from the finger opposite, yields.
        Where no motion decides it (at rest, R_Y, T_Z between the fingers) the last choice
        stands, so that the object stays where the yielding finger holds it; a decisive
        motion switches at once.
        """
        pressing = [p > 0.0 for p in press]
        y = self._yielding
        if any(pressing):
            speeds, normals = _approach_speeds(problem, nu, self.odometry.pose_G.translation)
            targets, decisive = _yield_targets(speeds, normals, pressing, self.settings)
            if decisive > 0.0:
                blend = min(1.0, decisive / self.settings.yield_speed_m_s)
                y = [yi + blend * (ti - yi) for yi, ti in zip(y, targets, strict=True)]
        return [yi if on else 0.0 for yi, on in zip(y, pressing, strict=True)]

    @property
    def effort_limits(self) -> np.ndarray:
        """Effort limits of the command: the active configuration's grip.

        During a transition: the larger of the source's and the goal's.
        """
        if self.active == self.goal:
            return self.grip[self.active].copy()
        return np.maximum(self.grip[self.active], self.grip[self.goal])

    def _safe(
        self, theta: np.ndarray, status: str, iters: int, solve_us: float, target: Target
    ) -> tuple[Command, Diagnostics]:
        """Zero rates, positions held (clipped to the limits), the grasp effort kept."""
        if theta.shape == (N_Q,) and np.all(np.isfinite(theta)):
            hold = self.model.clip_to_limits(theta)
        else:
            hold = self.model.clip_to_limits(np.zeros(N_Q))
        hold = np.where(np.isfinite(hold), hold, 0.0)
        cmd = Command(hold, np.zeros(N_Q), self.effort_limits.copy())
        twist = np.asarray(target.twist, dtype=float) if np.shape(target.twist) == (6,) else None
        diag = Diagnostics(
            twist=np.zeros(N_NU),
            remainder=np.nan_to_num(twist) if twist is not None else np.zeros(N_NU),
            active_limits=[],
            status=status,
            iterations=iters,
            solve_time_us=solve_us,
            configuration=self.active,
            goal=self.goal,
            progress=1.0 if self.active == self.goal else 0.0,
            active=self.active == self.goal,
            object_pose_G=self.odometry.pose_G,
        )
        return cmd, diag


class ReferenceController(Controller):
    """The same tick as :class:`Controller`, solved by ``qpsolvers.solve_qp`` each tick.

    Odometry, contact fit, kinematics, contacts, QP assembly and command are inherited; only
    the warm-started proxsuite workspace is replaced by the naive path (a new solver built
    from the dense matrices every tick, at the controller's tolerance). It is the benchmark's
    baseline and a test oracle; it reports no solver time or iterations.
    """

    def __init__(self, *args, solver: str = "proxqp", **kwargs) -> None:
        """Same arguments as :class:`Controller`, plus the qpsolvers ``solver`` name."""
        super().__init__(*args, **kwargs)
        self.solver = solver

    def _solve(self, problem: QPProblem) -> tuple[np.ndarray | None, str, int, float]:
        try:
            x = solve_reference(problem, self.solver, eps_abs=self.settings.eps_abs)
        except SolverError as exc:
            return None, f"qpsolvers: {exc}", 0, 0.0
        return x, "solved", 0, 0.0
