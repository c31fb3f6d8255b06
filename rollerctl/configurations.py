"""The manipulation configurations of Table II, as data, and their nominal sphere grasps.

A configuration names, for each finger, its role: ``V`` (pivot at 0), ``H`` (pivot at
|90°|: +90° for fingers 1 and 3, −90° for finger 2, whose range is mirrored), ``P`` (pivot
moving between H and V, in sync with the other P finger) or unused (``x``, ``None`` here).
H and V fingers move their proximal and roller joints; P fingers move only their pivots.

The nominal grasp of a sphere in a configuration is found by the contact solver: unknowns
(object centre coordinates and proximal angles) and conditions (contact gaps, contact at the
roller's mid-length) are listed per configuration in :data:`NOMINAL_RULES`; the ball lies
on the symmetry plane of fingers 1 and 2 (x = 0) in every configuration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rollerctl.contact import Contact, Sphere, contacts, pose_from_position
from rollerctl.exceptions import NoContactSolution, UnknownConfiguration
from rollerctl.grasp import ContactType
from rollerctl.model import PIVOT_IDX, PROXIMAL_IDX, ROLLER_IDX, HandModel, index_of
from rollerctl.params import FINGERS, JOINT_NAMES, NOMINAL_SPHERE, joint_name

__all__ = [
    "CONFIGURATIONS",
    "COUPLINGS",
    "H_PIVOT_RAD",
    "MODES",
    "NOMINAL_RULES",
    "PAPER_TABLE_II",
    "P_NOMINAL_FRACTION",
    "TWIST_AXES",
    "Configuration",
    "Grasp",
    "NominalRule",
    "configuration",
    "coupling_weights",
    "nominal_grasp",
    "nominal_grasp_with",
    "pivot_angle",
]

#: The manipulation configurations of the paper's Table II (``x`` = finger not used); the
#: wire protocol's ``cmd/mode`` accepts exactly these names.
MODES: tuple[str, ...] = ("HHx", "VVx", "PPx", "VVH", "VVV", "HHH")

#: Pivot angle [rad] of an H roller per finger (finger 2's range is [-90°, 0°]).
H_PIVOT_RAD: dict[int, float] = {1: math.pi / 2, 2: -math.pi / 2, 3: math.pi / 2}
#: Pivot angle of the P fingers in their nominal (mid-transition) grasp.
P_NOMINAL_FRACTION = 0.5


def pivot_angle(finger: int, role: str, fraction_to_h: float = P_NOMINAL_FRACTION) -> float:
    """Pivot angle [rad] of a role: V → 0, H → ±π/2, P → the fraction of the way to H."""
    if role == "V":
        return 0.0
    if role == "H":
        return H_PIVOT_RAD[finger]
    if role == "P":
        return fraction_to_h * H_PIVOT_RAD[finger]
    raise ValueError(f"no pivot angle for role {role!r}")


@dataclass(frozen=True)
class Configuration:
    """One row of Table II: each finger's role (``None`` = unused)."""

    name: str
    roles: dict[int, str | None]
    #: The contact model of a used finger (one physical model for every configuration).
    contact_type: ContactType = ContactType.SOFT

    @property
    def used(self) -> tuple[int, ...]:
        """Fingers in contact with the object."""
        return tuple(i for i in FINGERS if self.roles[i] is not None)

    @property
    def unused(self) -> tuple[int, ...]:
        """Fingers held clear of the object."""
        return tuple(i for i in FINGERS if self.roles[i] is None)

    def pivot_targets_rad(self) -> dict[int, float]:
        """Pivot angles [rad] the configuration holds (P fingers: their nominal angle)."""
        out = {}
        for i in FINGERS:
            role = self.roles[i]
            out[i] = pivot_angle(i, role) if role is not None else pivot_angle(i, "V")
        return out

    def moving_joints(self) -> np.ndarray:
        """Indices (in the 9-vector) of the joints this configuration moves (Table II)."""
        idx: list[int] = []
        for i in self.used:
            if self.roles[i] == "P":
                idx.append(index_of(joint_name("pivot", i)))
            else:
                idx += [index_of(joint_name("proximal", i)), index_of(joint_name("roller", i))]
        return np.array(sorted(idx), dtype=int)

    def contact_types(self) -> dict[int, ContactType]:
        """The contact model of each used finger."""
        return {i: self.contact_type for i in self.used}


#: Table II's couplings (the subscripts of its ✓): commanding the key axis in that
#: configuration moves the listed axes too. A service lets those follow ("don't care") when
#: the user leaves them at zero, instead of trading the commanded motion against them.
COUPLINGS: dict[str, dict[str, tuple[str, ...]]] = {
    "VVx": {"TX": ("RY",), "RY": ("TX",)},
    "VVH": {"TZ": ("RX",), "RX": ("TZ",)},
}
TWIST_AXES: tuple[str, ...] = ("TX", "TY", "TZ", "RX", "RY", "RZ")

#: Table II of the paper: axis -> "pure", or "coupled:<axis>" (subscript of the ✓).
PAPER_TABLE_II: dict[str, dict[str, str]] = {
    "HHx": {"TX": "pure", "TZ": "pure", "RY": "pure"},
    "VVx": {"TX": "coupled:RY", "TY": "pure", "RY": "coupled:TX", "RZ": "pure"},
    "PPx": {"RX": "pure"},
    "VVH": {"TY": "pure", "TZ": "coupled:RX", "RX": "coupled:TZ"},
    "VVV": {"TY": "pure", "RZ": "pure"},
    "HHH": {"TZ": "pure"},
}


def coupling_weights(
    name: str, twist: np.ndarray, follow_weight: float = 1e-3
) -> np.ndarray | None:
    """Twist weights (6) that let the couplings of the commanded axes follow, or None.

    Args:
        name: the configuration.
        twist: the commanded twist [m/s, rad/s] (TX … RZ).
        follow_weight: weight of an axis that follows a commanded one (others: 1).
    """
    table = COUPLINGS.get(name)
    if not table:
        return None
    weights = np.ones(6)
    for axis, followers in table.items():
        if twist[TWIST_AXES.index(axis)] != 0.0:
            for f in followers:
                k = TWIST_AXES.index(f)
                if twist[k] == 0.0:
                    weights[k] = follow_weight
    return None if np.all(weights == 1.0) else weights


def _cfg(name: str) -> Configuration:
    roles = {i + 1: (None if ch == "x" else ch) for i, ch in enumerate(name)}
    return Configuration(name=name, roles=roles)


CONFIGURATIONS: dict[str, Configuration] = {m: _cfg(m) for m in MODES}


def configuration(name: str) -> Configuration:
    """The configuration called ``name``, or :class:`UnknownConfiguration`."""
    try:
        return CONFIGURATIONS[name]
    except KeyError:
        raise UnknownConfiguration(name, MODES) from None


@dataclass(frozen=True)
class NominalRule:
    """How a nominal grasp is pinned down: free unknowns, fixed values, conditions.

    Unknowns: ``y``, ``z`` (object centre in G; x = 0 always), ``p12`` (proximal angle of
    fingers 1 and 2, mirrored), ``p3`` (finger 3). Conditions: ``gap1``/``gap3`` (contact),
    ``axial1``/``axial3`` (contact at the roller's mid-length), ``normal1y``/``normal3z``…
    (a component of that finger's contact normal in G, equal to a target).

    The fixed values hold at the nominal ball. A sphere of another radius gets the
    *similar* grasp: the values in ``similar`` are freed and the normal components in
    ``keep`` (one per freed value) keep the values they have at the nominal ball. The
    grasp then carries the load the same way at every size (the same elevation of the
    contacts above the rollers' line, the same angle of contacts 1 and 2 off the X axis in
    VVH), instead of the nominal ball's finger angles, between which a ball below 26 mm
    falls.
    """

    free: tuple[str, ...]
    conditions: tuple[str, ...]
    fixed: dict[str, float] = field(default_factory=dict)
    similar: tuple[str, ...] = ()
    keep: tuple[str, ...] = ()


_DEG = math.pi / 180.0
NOMINAL_RULES: dict[str, NominalRule] = {
    # Ball just above two horizontal rollers (Eq. 4, + sign), fingers closed to 3°: the
    # contacts are 27° above the rollers' line, far from the singular T_Z of a ball sitting
    # on top. Other sizes: the same contact elevation (a 20 mm ball needs the fingers closed
    # further, a 45 mm ball opened).
    "HHx": NominalRule(
        ("z",), ("gap1",), {"y": 0.0, "p12": 3 * _DEG}, similar=("p12",), keep=("normal1z",)
    ),
    # Ball centre on both pivot axes: contact at mid-roller for every pivot angle.
    "VVx": NominalRule(("z", "p12"), ("gap1", "axial1"), {"y": 0.0}),
    "PPx": NominalRule(("z", "p12"), ("gap1", "axial1"), {"y": 0.0}),
    # Fig. 5: the ball displaced along +Y, toward finger 3, so that the contacts of fingers 1
    # and 2 lie off the X axis (the effective radius of the R_X rolling) and their normals
    # push the ball toward finger 3, which pushes back: on the −Y side every contact would
    # push the ball out of the hand.
    # Other sizes: the same angle of contacts 1 and 2 off the X axis (y scales with R + r).
    "VVH": NominalRule(
        ("z", "p12", "p3"),
        ("gap1", "gap3", "axial1"),
        {"y": 0.006},
        similar=("y",),
        keep=("normal1y",),
    ),
    "VVV": NominalRule(("y", "z", "p12", "p3"), ("gap1", "gap3", "axial1", "axial3")),
    # Ball resting on three horizontal rollers, its centre inside the triangle of contacts
    # (4 mm toward finger 3 from the rollers 1-2 line), fingers nearly open: contacts low on
    # the ball are close to the singular T_Z.
    # Other sizes: the same elevation of contacts 1 and 2, finger 3 closing onto the ball
    # (its contact then stays within 2° of its nominal elevation from 20 to 45 mm).
    "HHH": NominalRule(
        ("z", "p12"),
        ("gap1", "gap3"),
        {"y": 0.004, "p3": 1 * _DEG},
        similar=("p3",),
        keep=("normal1z",),
    ),
}

_START = {"y": 0.01, "z": 0.09, "p12": 2 * _DEG, "p3": 5 * _DEG}


@dataclass(frozen=True)
class Grasp:
    """A grasp: joint angles and the object pose, in G."""

    configuration: str
    q: np.ndarray  # (9,) joint angles [rad], JOINT_NAMES order
    object_position_G: np.ndarray  # (3,) [m]
    object_orientation_xyzw: np.ndarray  # (4,)
    radius_m: float

    @property
    def q_by_name(self) -> dict[str, float]:
        """Joint angles by wire name."""
        return {n: float(v) for n, v in zip(JOINT_NAMES, self.q, strict=True)}


def _theta_from(values: dict[str, float], config: Configuration) -> np.ndarray:
    theta = np.zeros(9)
    pivots = config.pivot_targets_rad()
    for k, i in enumerate(FINGERS):
        theta[PIVOT_IDX[k]] = pivots[i]
        theta[PROXIMAL_IDX[k]] = values["p12"] if i in (1, 2) else values["p3"]
    theta[ROLLER_IDX] = 0.0
    return theta


def nominal_grasp(
    name: str,
    radius: float = NOMINAL_SPHERE.radius,
    model: HandModel | None = None,
) -> Grasp:
    """The nominal grasp of a sphere of ``radius`` [m] in configuration ``name``.

    At the nominal ball, the rule's fixed values; at another radius, the similar grasp
    (:class:`NominalRule`). Solved by Gauss-Newton on the rule's unknowns
    (finite-difference Jacobian), to a residual below 1e-12. Unused fingers are opened to
    their lower proximal limit.

    Raises:
        UnknownConfiguration: ``name`` is not one of :data:`MODES`.
        NoContactSolution: the sphere cannot be held in that configuration.
    """
    rule = NOMINAL_RULES[configuration(name).name]
    if not rule.similar or radius == NOMINAL_SPHERE.radius:
        return nominal_grasp_with(name, radius, model, rule.free, rule.conditions, rule.fixed)
    model = model or HandModel()
    reference = nominal_grasp(name, NOMINAL_SPHERE.radius, model)
    fixed = {k: v for k, v in rule.fixed.items() if k not in rule.similar}
    start = {k: rule.fixed[k] for k in rule.similar}
    targets = {k: _condition_value(k, reference, model) for k in rule.keep}
    return nominal_grasp_with(
        name,
        radius,
        model,
        rule.free + rule.similar,
        rule.conditions + rule.keep,
        fixed,
        targets=targets,
        start=start,
    )


_AXIS = {"x": 0, "y": 1, "z": 2}


def _condition(cond: str, c: Contact) -> float:
    """The value of a condition at one contact (its finger is the name's digit)."""
    if cond.startswith("gap"):
        return c.gap_m
    if cond.startswith("axial"):
        return c.axial_m
    if cond.startswith("normal"):
        return float(c.normal_G[_AXIS[cond[-1]]])
    raise ValueError(f"unknown nominal-grasp condition {cond!r}")


def _finger_of(cond: str) -> int:
    return int(cond[6] if cond.startswith("normal") else cond[-1])


def _condition_value(cond: str, grasp: Grasp, model: HandModel) -> float:
    """The value of ``cond`` in ``grasp`` (the target a similar grasp keeps)."""
    finger = _finger_of(cond)
    pose = pose_from_position(grasp.object_position_G)
    c = contacts(model, grasp.q, Sphere(grasp.radius_m), pose, fingers=(finger,))[finger]
    return _condition(cond, c)


def nominal_grasp_with(
    name: str,
    radius: float,
    model: HandModel | None,
    free: tuple[str, ...],
    conditions: tuple[str, ...],
    fixed: dict[str, float],
    targets: dict[str, float] | None = None,
    start: dict[str, float] | None = None,
) -> Grasp:
    """A grasp in configuration ``name`` pinned down by an explicit rule (see NominalRule).

    ``targets``: the value each condition must take (default 0); ``start``: initial values
    of some free unknowns (default :data:`_START`).
    """
    config = configuration(name)
    rule = NominalRule(free, conditions, fixed)
    targets = targets or {}
    model = model or HandModel()
    shape = Sphere(radius)
    values = dict(_START)
    values.update(start or {})
    values.update(rule.fixed)

    def residual(x: np.ndarray) -> np.ndarray:
        v = dict(values)
        v.update(zip(rule.free, x, strict=True))
        theta = _theta_from(v, config)
        pose = pose_from_position(np.array([0.0, v["y"], v["z"]]))
        cs = contacts(model, theta, shape, pose, fingers=(1, 3))
        return np.array(
            [_condition(k, cs[_finger_of(k)]) - targets.get(k, 0.0) for k in rule.conditions]
        )

    x = np.array([values[k] for k in rule.free])
    for _ in range(100):
        r = residual(x)
        if np.max(np.abs(r)) < 1e-12:
            break
        jac = np.empty((len(r), len(x)))
        for k in range(len(x)):
            dx = np.zeros_like(x)
            dx[k] = 1e-7
            jac[:, k] = (residual(x + dx) - residual(x - dx)) / 2e-7
        step = np.linalg.lstsq(jac, -r, rcond=None)[0]
        x = x + np.clip(step, -0.05, 0.05)
    r = residual(x)
    if np.max(np.abs(r)) > 1e-9:
        raise NoContactSolution(config.used[0], float(np.max(np.abs(r))), f"{name} nominal grasp")
    values.update(zip(rule.free, x, strict=True))
    theta = _theta_from(values, config)
    for i in config.unused:
        theta[index_of(joint_name("proximal", i))] = model.lower_rad[
            index_of(joint_name("proximal", i))
        ]
    outside = np.flatnonzero((theta < model.lower_rad - 1e-12) | (theta > model.upper_rad + 1e-12))
    if outside.size:
        k = int(outside[0])
        raise NoContactSolution(
            int(JOINT_NAMES[k].rsplit("_", 1)[1]),
            0.0,
            f"{name} grasp outside the joint limits: {JOINT_NAMES[k]} at "
            f"{math.degrees(theta[k]):.1f}° (range {math.degrees(model.lower_rad[k]):.0f}° to "
            f"{math.degrees(model.upper_rad[k]):.0f}°)",
        )
    return Grasp(
        configuration=name,
        q=theta,
        object_position_G=np.array([0.0, values["y"], values["z"]]),
        object_orientation_xyzw=np.array([0.0, 0.0, 0.0, 1.0]),
        radius_m=radius,
    )
