"""Weights, gains and tolerances of the controller (one frozen dataclass, units in comments)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rollerctl.params import NOMINAL_SPHERE

__all__ = ["DEFAULT_SETTINGS", "ControllerSettings"]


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
    #: Spin slip of a contact whose roller moves the object (H and V rollers): resisted by
    #: finite torsional friction, so only lightly penalised.
    torsion_weight: float = 0.01  # [cost] / [rad/s]²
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
    #: ... stopping this short of the object [m] while the turning pivots are farther than
    #: approach_near_rad from their targets (a joining roller on the object early holds it)
    approach_clearance_m: float = 1e-3
    approach_near_rad: float = math.radians(3.0)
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
    #: two contacts are opposite when their normals' horizontal parts' cosine is below
    opposed_cos: float = -0.5
    #: Position targets integrate the commanded rates (the reference), kept within this band
    #: of the measured angle so that a blocked joint cannot wind its reference up.
    reference_band_rad: float = math.radians(2.5)
    #: Gain [-] of the per-tick correction of the object centre from the contact gaps of the
    #: measured joints (rollerctl.estimation); 0 disables it.
    contact_fit_gain: float = 1.0
    #: Gauss-Newton steps of that fit per tick (it runs every tick: one step keeps up).
    contact_fit_iterations: int = 1
    #: Normal stiffness [N/m] of the contacts the fit sees: it aims at the gap f_n / k
    #: below zero that the grip compresses them by (``math.inf``: rigid contacts, as in
    #: :class:`rollerctl.kinematic_plant.KinematicPlant`).
    contact_stiffness_n_m: float = NOMINAL_SPHERE.contact_stiffness_n_m
    #: Centre hold (rollerctl.control.centre_hold): at rest, the estimated centre is
    #: brought back to where the hand stopped along the configuration's pure translation
    #: axes, with this gain [1/s], its reference within the band of the estimate [m], the
    #: correction within the speed [m/s]; a gain of 0 disables it.
    centre_hold_gain_1_s: float = 5.0
    centre_hold_band_m: float = 0.002
    centre_hold_speed_m_s: float = 0.003
    #: Centring before a turn (rollerctl.control.centring): the centre approaches the
    #: point on fingers 1 and 2's pivot axes with this gain [1/s], within the speed [m/s],
    #: until within the tolerance [m]; the pivots turn after the timeout [s] anyway.
    centring_gain_1_s: float = 8.0
    centring_speed_m_s: float = 0.03
    centring_tolerance_m: float = 5e-4
    centring_timeout_s: float = 2.0
    #: While fingers 1 and 2 turn (a V/P ↔ H switch) the centre is held where the turn
    #: started, with this gain [1/s] within this speed [m/s], its linear twist weighted
    #: this many times the rotation's: under no-slip the turn rolls the object about the
    #: line through their contacts, which misses the centre (docs/controller.md,
    #: "Configuration transitions"); a gain of 0 disables it.
    turn_hold_gain_1_s: float = 5.0
    turn_hold_speed_m_s: float = 0.02
    turn_hold_weight: float = 100.0
    #: A transition's joining fingers are seated when their proximals have moved slower
    #: than the speed [rad/s] for the time [s], pressing (the switch is done then, or
    #: after the timeout [s]).
    seat_speed_rad_s: float = 0.05
    #: A joining finger within this model gap [m] that stands still while commanded to
    #: close is on the object (the estimate a fraction of a millimetre off).
    seat_gap_m: float = 1e-3
    seat_time_s: float = 0.04
    seat_timeout_s: float = 0.5
    #: Grasp health (rollerctl.control.grasp_health): a pressing finger whose press stays
    #: below this fraction of its commanded press for loss_time_s has lost the object,
    #: unless its measured effort toward the object lies within loaded_effort_fraction of
    #: its limit (on its target and not saturated: the object still against it); a contact
    #: whose no-slip residual exceeds slip_speed_m_s for slip_time_s slips.
    loss_press_fraction: float = 0.25
    loaded_effort_fraction: tuple[float, float] = (0.05, 0.98)
    loss_time_s: float = 0.06
    slip_speed_m_s: float = 0.005
    slip_time_s: float = 0.05
    #: Holding the object where it is (rollerctl.control.hold): once the estimated centre
    #: has moved this far [m] from the last solve, the grip is solved again there; a
    #: commanded translation stops where no grip up to the ceiling [N·m] holds the object
    #: ahead (the workspace edge), by at least the look-ahead [m], and at speed by what the
    #: command covers in the time [s] plus its braking distance at max_linear_decel_m_s2;
    #: the grip follows its solves at most at the rate [N·m/s].
    hold_update_m: float = 5e-4
    hold_lookahead_m: float = 2e-3
    hold_lookahead_s: float = 0.02
    max_grip_effort: float = 0.5
    grip_rate_n_m_s: float = 0.5
    #: The commanded twist, per axis, at most this fraction of the speed the joints' velocity
    #: limits allow along it in the goal configuration (rollerctl.control.twist_shaping).
    twist_bound_fraction: float = 0.9
    #: The tracked twist speeds up at most this fast, and slows down at most the decel limits
    #: (a stop from a slow motion within one tick: the yielding policy keeps its last choice).
    max_linear_accel_m_s2: float = 2.0
    max_angular_accel_rad_s2: float = 30.0
    max_linear_decel_m_s2: float = 20.0
    max_angular_decel_rad_s2: float = 300.0
    #: The QP solver of the hot path: "daqp" (dual active set, DAQP's workspace) or
    #: "proxsuite" (dense ProxQP, warm-started); see :mod:`rollerctl.control.solvers`.
    solver_backend: str = "daqp"
    eps_abs: float = 1e-7  # solver tolerance (ProxQP: absolute; DAQP: primal feasibility)
    max_iter: int = 200


DEFAULT_SETTINGS = ControllerSettings()
