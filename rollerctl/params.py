"""The hand's parameter set: the one place where every dimension and actuator limit lives.

The URDF in ``urdf/roller_grasper.urdf`` is generated from this module (``python -m
rollerctl.urdf``); a test checks that the committed file is up to date. Symbols follow the
paper's Table I/III: ``d_i`` is the distance from the palm origin G to the proximal joint of
finger i, ``a`` the distance along Z_A from the proximal axis to the pivot axis, ``b`` and
``c`` the offset of the roller centre from the pivot, along X_B and Y_B.

Why these numbers (the paper gives none; the reasoning is in ``docs/kinematics.md``):

- ``c = 0``: the paper requires the axis of finger 3's vertical roller to lie on the
  symmetry plane of fingers 1 and 2 (x = 0). Finger 3 stands at x = 0 with Y_B3 = X_G, so
  its roller centre has x = c: hence c = 0. It also makes fingers 1 and 2 exact mirror
  images despite the R_Z(pi) of Table III (with c != 0 their H rollers would sit at heights
  a + c and a - c, and Eq. 9 would not hold for both). The parallelogram is a remote
  centre of motion: the roller pivots about its own centre, which lies on the pivot axis.
- ``r = 12.5 mm``: a 25 mm roller houses a 12 mm micro metal gearmotor.
- ``d1 = d2 = b + r + R = 55 mm`` (``a = 90 mm``, ``b = 12.5 mm``, nominal ball R = 30 mm):
  at proximal angle 0 the two pivot axes are one horizontal line through the ball centre, so
  PPx turns each roller about its contact normal and the ball about X_G with no coupling
  (Table II marks PPx R_X pure); with the pivot axes tilted the same motion couples a T_Y of
  R·sin(theta_A) per unit R_X.
- ``d3 = d1 = b + r + R = 55 mm``: in VVV all three rollers are then exactly vertical at
  proximal angle 0 with the ball centre on all pivot axes; any tilt of a V roller gives its
  contact normal a vertical component and R_Z a spin about it, which a soft contact forbids
  (see docs/kinematics.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = [
    "FINGERS",
    "HAND",
    "JOINT_KINDS",
    "JOINT_NAMES",
    "NOMINAL_PROXIMAL_RAD",
    "NOMINAL_SPHERE",
    "PIVOT",
    "PIVOT_EFFORT",
    "PIVOT_SPEED_RAD_S",
    "PROXIMAL",
    "ROLLER",
    "ActuatorLimits",
    "HandParams",
    "LinkInertia",
    "SphereParams",
    "joint_name",
    "limits_of",
]

FINGERS: tuple[int, ...] = (1, 2, 3)


@dataclass(frozen=True)
class ActuatorLimits:
    """Position, velocity and effort limits of one actuated joint."""

    lower_rad: float
    upper_rad: float
    velocity_rad_s: float
    effort: float  # [N·m]
    continuous: bool = False


# Dynamixel XM430-W350 (ROBOTIS e-Manual, XM430-W350-T/R specifications): stall torque
# 4.1 N·m at 12.0 V, no-load speed 46 rpm at 12.0 V (= 4.82 rad/s). We limit the proximal
# range mechanically to [-30°, 60°] (fingers cannot cross the palm).
PROXIMAL = ActuatorLimits(
    lower_rad=math.radians(-30.0),
    upper_rad=math.radians(60.0),
    velocity_rad_s=46.0 * 2.0 * math.pi / 60.0,
    effort=4.1,
)
# Savox SW0250MG micro digital servo (Savox datasheet): 0.11 s/60° at 6.0 V (= 9.52 rad/s),
# 5.0 kg·cm at 6.0 V (= 0.49 N·m). The pivot range is the paper's (Sec. II): [0°, 90°] for
# fingers 1 and 3, [-90°, 0°] for finger 2.
PIVOT_SPEED_RAD_S = math.radians(60.0) / 0.11
PIVOT_EFFORT = 5.0 * 9.80665 / 100.0
PIVOT = {
    1: ActuatorLimits(0.0, math.pi / 2, PIVOT_SPEED_RAD_S, PIVOT_EFFORT),
    2: ActuatorLimits(-math.pi / 2, 0.0, PIVOT_SPEED_RAD_S, PIVOT_EFFORT),
    3: ActuatorLimits(0.0, math.pi / 2, PIVOT_SPEED_RAD_S, PIVOT_EFFORT),
}
# Micro DC gearmotor with quadrature encoder (the paper does not name it; we take the Pololu
# Micro Metal Gearmotor HPCB 6 V, 100:1, datasheet: 320 rpm no-load (= 33.5 rad/s), stall
# 2.2 kg·cm (= 0.22 N·m) at 6 V). We cap the roller at 10 rad/s (surface speed 0.125 m/s),
# well inside the no-load speed, so that the velocity loop keeps authority under load.
ROLLER = ActuatorLimits(
    lower_rad=-math.inf,
    upper_rad=math.inf,
    velocity_rad_s=10.0,
    effort=2.2 * 9.80665 / 100.0,
    continuous=True,
)


@dataclass(frozen=True)
class LinkInertia:
    """Mass [kg] of a link; the inertia follows from its box/cylinder geometry."""

    mass_kg: float


@dataclass(frozen=True)
class HandParams:
    """Dimensions of the hand (Table III symbols), in metres."""

    d: dict[int, float] = field(default_factory=lambda: {1: 0.055, 2: 0.055, 3: 0.055})
    a: float = 0.090  # [m] proximal axis → pivot axis, along Z_A
    b: float = 0.0125  # [m] pivot → roller centre, along X_B
    c: float = 0.0  # [m] pivot → roller centre, along Y_B (see module docstring)
    roller_radius: float = 0.0125  # r [m]
    roller_length: float = 0.040  # [m] along Z_C
    link_width: float = 0.020  # [m] visual/collision width of the finger links
    proximal_mass_kg: float = 0.040
    pivot_mass_kg: float = 0.020
    roller_mass_kg: float = 0.015


@dataclass(frozen=True)
class SphereParams:
    """The nominal object: a neoprene-friendly rubber ball."""

    radius: float = 0.030  # R [m]
    mass_kg: float = 0.050
    friction: float = 0.8  # [-] Coulomb coefficient, rubber ball on neoprene O-rings
    #: [m] torsional friction: the moment about its normal a contact holds per newton of
    #: normal force (a soft finger's contact patch; the simulator's combined value)
    torsional_friction_m: float = 1.5e-3
    #: [N/m] normal stiffness of a contact (the rollers' neoprene layer; the simulator's
    #: value): a squeezed contact is compressed by f_n / k
    contact_stiffness_n_m: float = 1.0e4


HAND = HandParams()
NOMINAL_SPHERE = SphereParams()
NOMINAL_PROXIMAL_RAD = math.radians(5.0)  # proximal angle around which the grasps sit


def joint_name(kind: str, finger: int) -> str:
    """Name of a joint in the URDF and on the wire: ``proximal_1``, ``pivot_2``, ``roller_3``."""
    return f"{kind}_{finger}"


JOINT_KINDS: tuple[str, ...] = ("proximal", "pivot", "roller")
JOINT_NAMES: tuple[str, ...] = tuple(joint_name(k, i) for i in FINGERS for k in JOINT_KINDS)


def limits_of(name: str) -> ActuatorLimits:
    """Actuator limits of a joint by its wire name."""
    kind, finger = name.rsplit("_", 1)
    if kind == "proximal":
        return PROXIMAL
    if kind == "pivot":
        return PIVOT[int(finger)]
    if kind == "roller":
        return ROLLER
    raise KeyError(f"unknown joint {name!r}; expected one of {JOINT_NAMES}")
