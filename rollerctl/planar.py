"""Closed-form planar HH× kinematics of the paper (Sec. III-C, Eq. 4–11, Fig. 6).

Fingers 1 and 2 hold the ball D (radius R) with horizontal rollers: pivots at +90° and
-90° (Table II's H), so both roller axes lie along Y_G and the problem is planar in the
X_G-Z_G plane — a five-bar geared linkage. Everything here is in the paper's vector notation
and frame G; ``D`` is the ball centre, ``C_i`` the roller centres (Eq. 2), ``A_i`` the
proximal joint origins. The rollers are the paper's infinite rollers (the y of the ball is
free for Eq. 1); points are taken in the X-Z plane (their y is ignored).

What the Table III chain gives, for i = 1, 2 with mirror sign ``e_1 = +1``, ``e_2 = -1``
(finger 2 is turned by R_Z(π), so its X_A points along -X_G):

- ``C_i = A_i + ℓ_i (e_i sin(θ_Ai + γ_i) X_G + cos(θ_Ai + γ_i) Z_G)``, with
  ``h_i = a + c·sin(θ_Bi)`` (a + c for finger 1 at +90°, **a − c** for finger 2 at −90°),
  ``ℓ_i = √(h_i² + b²)`` (Eq. 9) and ``γ_i = atan2(b, h_i)`` (Eq. 8);
- the proximal axis of finger i is ``e_i·Y_G`` (R_Z(π) flips Y_A2), the roller axis Z_B is
  ``-Y_G`` for *both* fingers (R_X(+90°)Z = -Y; R_Z(π)R_X(-90°)Z = -Y as well).

Corrections to the printed formulas (why: docs/planar.md):

- Eq. 7: ``β_i = atan2((D − A_i)·Z_G, e_i (D − A_i)·X_G)`` — the angle of D − A_i measured
  in the finger's own (mirrored) X axis, *without* the absolute value. As printed,
  ``|atan2(·, (D − A_i)·X_G)|`` gives π − β_2 for finger 2 (wrong whenever the ball is not
  straight above A_2) and flips the sign for finger 1 when D is below A_1's height.
- Eq. 8/9 hold for finger 1; finger 2 has ``a − c`` in place of ``a + c`` (the pivot at −90°
  turns c·Y_B to −c·Z_A). With our c = 0 both agree.
- Angles about Y_G (θ_A1, θ_D/G, θ_DC_i, roller rates) are right-handed about +Y_G, as
  Table I defines rotations; "θ_DC_i counted positively towards Y_G" cannot be meant
  literally (C_i − D ⟂ Y_G) and is read as "about Y_G": ``θ_DC_i = atan2(−w·Z_G, w·X_G)`` for
  ``w = C_i − D``. With that reading Eq. 10 holds as printed.
- Eq. 11: the roller term is ``r(θ̇_C2 + θ̇_A2)``, not ``r(−θ̇_C2 + θ̇_A2)``: under Table III
  roller 2 turns about −Y_G like roller 1 (a rotation R_Z(π), not a reflection, maps finger 1
  to finger 2), while its proximal joint turns about −Y_G. The printed sign would be right
  for a truly mirror-image (reflected) roller drive, which Table III does not describe.
- Eq. 5's sign: the negative sign (the paper's choice) is exactly the branch in which a
  closing proximal torque pushes the roller into the ball (:func:`presses_toward_ball`);
  "centre of gravity between the rollers" (:func:`between_rollers`) is a further
  workspace condition, not a branch selector.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rollerctl.exceptions import ContactError
from rollerctl.params import HAND, HandParams

__all__ = [
    "H_PIVOT_RAD",
    "MIRROR",
    "PLANAR_FINGERS",
    "ROLLER_AXIS_Y",
    "X_G",
    "Y_G",
    "Z_G",
    "FingerGeometry",
    "PlanarRates",
    "alpha_beta",
    "ball_rotation_rate",
    "between_rollers",
    "finger_geometry",
    "forward",
    "forward_sign",
    "forward_velocity",
    "inverse",
    "inverse_branches",
    "inverse_finger",
    "joint_rates",
    "presses_toward_ball",
    "proximal_rates",
    "roller_centre",
    "roller_centre_velocity",
    "roller_rate",
    "selection_rule_holds",
    "theta_dc",
    "theta_dc_rate",
]

X_G = np.array([1.0, 0.0, 0.0])
Y_G = np.array([0.0, 1.0, 0.0])
Z_G = np.array([0.0, 0.0, 1.0])

PLANAR_FINGERS: tuple[int, int] = (1, 2)
#: Pivot angles [rad] of the H rollers (Table II; finger 2's range is mirrored).
H_PIVOT_RAD: dict[int, float] = {1: math.pi / 2, 2: -math.pi / 2}
#: e_i: finger 2 is R_Z(π)-turned, so its X_A and its proximal axis Y_A are -X_G and -Y_G.
MIRROR: dict[int, float] = {1: 1.0, 2: -1.0}
#: Z_B_i · Y_G at the H pivot angle: both roller axes point along -Y_G.
ROLLER_AXIS_Y: dict[int, float] = {1: -1.0, 2: -1.0}


@dataclass(frozen=True)
class FingerGeometry:
    """Planar geometry of finger i in HH×: proximal origin and the arm A_i → C_i."""

    finger: int
    origin_G: np.ndarray  # A_i [m]
    arm_m: float  # ℓ_i = ‖C_i − A_i‖ (Eq. 9)
    gamma_rad: float  # γ_i (Eq. 8)
    mirror: float  # e_i


def finger_geometry(finger: int, params: HandParams = HAND) -> FingerGeometry:
    """A_i, ℓ_i and γ_i of finger 1 or 2 with its roller horizontal."""
    # c·Y_B lands on ±Z_A at the pivot's ±90°: a + c for finger 1, a - c for finger 2.
    h = params.a + params.c * math.sin(H_PIVOT_RAD[finger])
    origin = {1: -params.d[1] * X_G, 2: params.d[2] * X_G}[finger]
    return FingerGeometry(
        finger=finger,
        origin_G=origin,
        arm_m=math.hypot(h, params.b),
        gamma_rad=math.atan2(params.b, h),
        mirror=MIRROR[finger],
    )


def _planar(v: np.ndarray) -> np.ndarray:
    out = np.array(v, dtype=float)
    out[1] = 0.0
    return out


def _wrap(angle: float) -> float:
    return math.remainder(angle, 2.0 * math.pi)


def roller_centre(finger: int, theta_a_rad: float, params: HandParams = HAND) -> np.ndarray:
    """C_i (Eq. 2) in G [m] for proximal angle θ_Ai, roller horizontal."""
    g = finger_geometry(finger, params)
    phi = theta_a_rad + g.gamma_rad
    return g.origin_G + g.arm_m * (g.mirror * math.sin(phi) * X_G + math.cos(phi) * Z_G)


def roller_centre_velocity(
    finger: int, theta_a_rad: float, theta_a_dot_rad_s: float, params: HandParams = HAND
) -> np.ndarray:
    """dC_i/dt [m/s]: C_i turns about the proximal axis e_i·Y_G through A_i."""
    g = finger_geometry(finger, params)
    arm = roller_centre(finger, theta_a_rad, params) - g.origin_G
    return theta_a_dot_rad_s * g.mirror * np.cross(Y_G, arm)


def forward(
    theta_a1_rad: float,
    theta_a2_rad: float,
    radius_m: float,
    sign: int = 1,
    params: HandParams = HAND,
) -> np.ndarray:
    """Eq. 4: ball centre D [m] from the proximal angles (sign +1: ball on top of the rollers).

    Raises:
        ContactError: the rollers are more than 2(r + R) apart (the ball cannot touch both).
    """
    if sign not in (1, -1):
        raise ValueError(f"sign must be +1 or -1, got {sign!r}")
    c1 = roller_centre(1, theta_a1_rad, params)
    c2 = roller_centre(2, theta_a2_rad, params)
    e = c2 - c1
    dist2 = float(e @ e)
    k2 = (params.roller_radius + radius_m) ** 2 / dist2 - 0.25
    if k2 < 0.0:
        raise ContactError(
            f"rollers {math.sqrt(dist2):.4g} m apart: a ball of radius {radius_m} m cannot "
            "touch both"
        )
    return 0.5 * (c1 + c2) + sign * np.cross(e, Y_G) * math.sqrt(k2)


def forward_sign(theta_a1_rad: float, theta_a2_rad: float, centre_G: np.ndarray) -> int:
    """The sign of Eq. 4 that a ball centre corresponds to (+1 above the rollers' line)."""
    c1, c2 = roller_centre(1, theta_a1_rad), roller_centre(2, theta_a2_rad)
    side = (_planar(centre_G) - 0.5 * (c1 + c2)) @ np.cross(c2 - c1, Y_G)
    return 1 if side >= 0.0 else -1


def forward_velocity(
    theta_a_rad: tuple[float, float],
    theta_a_dot_rad_s: tuple[float, float],
    radius_m: float,
    sign: int = 1,
    params: HandParams = HAND,
) -> np.ndarray:
    """dD/dt [m/s]: the time derivative of Eq. 4 for proximal rates θ̇_A1, θ̇_A2."""
    c1 = roller_centre(1, theta_a_rad[0], params)
    c2 = roller_centre(2, theta_a_rad[1], params)
    v1 = roller_centre_velocity(1, theta_a_rad[0], theta_a_dot_rad_s[0], params)
    v2 = roller_centre_velocity(2, theta_a_rad[1], theta_a_dot_rad_s[1], params)
    e, e_dot = c2 - c1, v2 - v1
    dist2 = float(e @ e)
    s2 = (params.roller_radius + radius_m) ** 2
    k = math.sqrt(s2 / dist2 - 0.25)
    k_dot = -s2 * float(e @ e_dot) / dist2**2 / k
    return 0.5 * (v1 + v2) + sign * (np.cross(e_dot, Y_G) * k + np.cross(e, Y_G) * k_dot)


def alpha_beta(
    finger: int, centre_G: np.ndarray, radius_m: float, params: HandParams = HAND
) -> tuple[float, float]:
    """α_i (Eq. 6) and β_i (Eq. 7, corrected: mirrored X, no absolute value) [rad].

    Raises:
        ContactError: no proximal angle puts the roller at r + R from D (triangle inequality).
    """
    g = finger_geometry(finger, params)
    delta = _planar(centre_G) - g.origin_G
    dist = float(np.linalg.norm(delta))
    reach = params.roller_radius + radius_m
    cos_alpha = (g.arm_m**2 - reach**2 + dist**2) / (2.0 * g.arm_m * dist)
    if abs(cos_alpha) > 1.0:
        raise ContactError(f"finger {finger}: ball centre {centre_G} out of reach")
    beta = math.atan2(float(delta @ Z_G), g.mirror * float(delta @ X_G))
    return math.acos(cos_alpha), beta


def inverse_finger(
    finger: int, centre_G: np.ndarray, radius_m: float, sign: int = -1, params: HandParams = HAND
) -> float:
    """Eq. 5: θ_Ai = π/2 ± α_i − β_i − γ_i [rad], wrapped to (−π, π]; the paper picks −."""
    if sign not in (1, -1):
        raise ValueError(f"sign must be +1 or -1, got {sign!r}")
    alpha, beta = alpha_beta(finger, centre_G, radius_m, params)
    gamma = finger_geometry(finger, params).gamma_rad
    return _wrap(math.pi / 2 + sign * alpha - beta - gamma)


def inverse(
    centre_G: np.ndarray, radius_m: float, sign: int = -1, params: HandParams = HAND
) -> tuple[float, float]:
    """Eq. 5 for both fingers with the same sign (default: the paper's negative sign)."""
    return (
        inverse_finger(1, centre_G, radius_m, sign, params),
        inverse_finger(2, centre_G, radius_m, sign, params),
    )


def inverse_branches(
    centre_G: np.ndarray, radius_m: float, params: HandParams = HAND
) -> dict[int, tuple[float, float]]:
    """Both branches of Eq. 5: ``{-1: (θ_A1, θ_A2), +1: (θ_A1, θ_A2)}`` (each finger's two roots).

    The signs are independent per finger; a mixed grasp takes finger 1 from one entry and
    finger 2 from the other.
    """
    return {s: inverse(centre_G, radius_m, s, params) for s in (-1, 1)}


def presses_toward_ball(
    finger: int, theta_a_rad: float, centre_G: np.ndarray, params: HandParams = HAND
) -> bool:
    """True when a closing proximal torque pushes roller i into the ball (Eq. 5's − branch)."""
    c = roller_centre(finger, theta_a_rad, params)
    closing = roller_centre_velocity(finger, theta_a_rad, 1.0, params)
    return bool(closing @ (_planar(centre_G) - c) > 0.0)


def between_rollers(
    theta_a_rad: tuple[float, float], centre_G: np.ndarray, params: HandParams = HAND
) -> bool:
    """Viewed from above, the ball centre lies between the two roller axes."""
    x1 = roller_centre(1, theta_a_rad[0], params)[0]
    x2 = roller_centre(2, theta_a_rad[1], params)[0]
    return bool(x1 < centre_G[0] < x2)


def selection_rule_holds(
    theta_a_rad: tuple[float, float], centre_G: np.ndarray, params: HandParams = HAND
) -> bool:
    """The paper's two conditions: CoG between the rollers and both fingers pressing inward."""
    return between_rollers(theta_a_rad, centre_G, params) and all(
        presses_toward_ball(i, theta_a_rad[k], centre_G, params)
        for k, i in enumerate(PLANAR_FINGERS)
    )


def theta_dc(
    finger: int, theta_a_rad: float, centre_G: np.ndarray, params: HandParams = HAND
) -> float:
    """θ_DC_i [rad]: angle from X_G to C_i − D, right-handed about Y_G."""
    w = roller_centre(finger, theta_a_rad, params) - _planar(centre_G)
    return math.atan2(-float(w @ Z_G), float(w @ X_G))


def theta_dc_rate(
    finger: int,
    theta_a_rad: float,
    theta_a_dot_rad_s: float,
    centre_G: np.ndarray,
    centre_velocity_G: np.ndarray,
    params: HandParams = HAND,
) -> float:
    """dθ_DC_i/dt [rad/s] from the proximal rate and the ball centre velocity."""
    w = roller_centre(finger, theta_a_rad, params) - _planar(centre_G)
    w_dot = roller_centre_velocity(finger, theta_a_rad, theta_a_dot_rad_s, params) - _planar(
        centre_velocity_G
    )
    return float(np.cross(w, w_dot) @ Y_G) / float(w @ w)


def _roller_rate_about_y(finger: int, theta_a_dot: float, theta_c_dot: float) -> float:
    # Ω_Ci/G · Y_G = e_i θ̇_Ai + (Z_Bi · Y_G) θ̇_Ci
    return MIRROR[finger] * theta_a_dot + ROLLER_AXIS_Y[finger] * theta_c_dot


def ball_rotation_rate(
    finger: int,
    theta_a_rad: float,
    theta_a_dot_rad_s: float,
    theta_c_dot_rad_s: float,
    centre_G: np.ndarray,
    centre_velocity_G: np.ndarray,
    radius_m: float,
    params: HandParams = HAND,
) -> float:
    """θ̇_D/G [rad/s] about +Y_G from finger i's no-slip condition (Eq. 10 / corrected Eq. 11).

    ``R θ̇_D = (r + R) θ̇_DC_i − r Ω_Ci·Y_G``, which is, with Table III's axes,
    finger 1: ``R θ̇_D = r(θ̇_C1 − θ̇_A1) + (r + R) θ̇_DC1`` (Eq. 10 as printed),
    finger 2: ``R θ̇_D = r(θ̇_C2 + θ̇_A2) + (r + R) θ̇_DC2`` (Eq. 11 printed −θ̇_C2).
    """
    r = params.roller_radius
    rate_dc = theta_dc_rate(
        finger, theta_a_rad, theta_a_dot_rad_s, centre_G, centre_velocity_G, params
    )
    omega_c = _roller_rate_about_y(finger, theta_a_dot_rad_s, theta_c_dot_rad_s)
    return ((r + radius_m) * rate_dc - r * omega_c) / radius_m


def roller_rate(
    finger: int,
    theta_a_rad: float,
    theta_a_dot_rad_s: float,
    centre_G: np.ndarray,
    centre_velocity_G: np.ndarray,
    ball_rate_rad_s: float,
    radius_m: float,
    params: HandParams = HAND,
) -> float:
    """θ̇_Ci [rad/s] that realises the ball rotation rate θ̇_D/G without slip (Eq. 10/11 solved)."""
    r = params.roller_radius
    rate_dc = theta_dc_rate(
        finger, theta_a_rad, theta_a_dot_rad_s, centre_G, centre_velocity_G, params
    )
    omega_c = ((r + radius_m) * rate_dc - radius_m * ball_rate_rad_s) / r
    return (omega_c - MIRROR[finger] * theta_a_dot_rad_s) / ROLLER_AXIS_Y[finger]


def proximal_rates(
    centre_G: np.ndarray,
    centre_velocity_G: np.ndarray,
    radius_m: float,
    sign: int = -1,
    params: HandParams = HAND,
) -> tuple[float, float]:
    """θ̇_A1, θ̇_A2 [rad/s] that move the ball centre at dD/dt (contacts kept, Eq. 1 differentiated).

    ``(D − C_i)·(Ḋ − Ċ_i) = 0`` with ``Ċ_i = θ̇_Ai e_i Y_G × (C_i − A_i)``.
    """
    theta = inverse(centre_G, radius_m, sign, params)
    d, d_dot = _planar(centre_G), _planar(centre_velocity_G)
    out = []
    for k, i in enumerate(PLANAR_FINGERS):
        n = d - roller_centre(i, theta[k], params)
        per_rate = roller_centre_velocity(i, theta[k], 1.0, params)
        out.append(float(n @ d_dot) / float(n @ per_rate))
    return out[0], out[1]


@dataclass(frozen=True)
class PlanarRates:
    """Joint rates of fingers 1 and 2 in HH× [rad/s]."""

    proximal: tuple[float, float]
    roller: tuple[float, float]


def joint_rates(
    centre_G: np.ndarray,
    centre_velocity_G: np.ndarray,
    ball_rate_rad_s: float,
    radius_m: float,
    sign: int = -1,
    params: HandParams = HAND,
) -> PlanarRates:
    """Planar inverse velocity kinematics: proximal and roller rates for (Ḋ_x, Ḋ_z, θ̇_D/G)."""
    theta = inverse(centre_G, radius_m, sign, params)
    prox = proximal_rates(centre_G, centre_velocity_G, radius_m, sign, params)
    rollers = tuple(
        roller_rate(
            i, theta[k], prox[k], centre_G, centre_velocity_G, ball_rate_rad_s, radius_m, params
        )
        for k, i in enumerate(PLANAR_FINGERS)
    )
    return PlanarRates(proximal=prox, roller=(rollers[0], rollers[1]))
