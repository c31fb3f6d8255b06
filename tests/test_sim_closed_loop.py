"""Controller and PyBullet in lockstep (sim/lockstep.py): the closed loop in simulation.

The controller sees only the joint states (odometry + contact fit); PyBullet's ground
truth measures. These are the physics counterparts of the kinematic closed-loop tests.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from rollerctl.sim.lockstep import Lockstep

V, W = 0.01, 0.5  # [m/s], [rad/s]


def _unit(axis: str, value: float) -> np.ndarray:
    twist = np.zeros(6)
    twist[("TX", "TY", "TZ", "RX", "RY", "RZ").index(axis)] = value
    return twist


CASES = [
    ("VVV", "RZ", W, 0.02),
    ("VVV", "TY", V, 0.03),
    ("VVx", "RZ", W, 0.02),
    ("HHx", "TZ", -V, 0.03),  # up, the workspace edge stops it after 9 mm: test_hold.py
    ("HHx", "RY", W, 0.03),
    ("PPx", "RX", W, 0.03),
    ("VVH", "TY", V, 0.05),
    ("HHH", "TZ", -V, 0.05),
]


@pytest.mark.parametrize(("mode", "axis", "value", "tolerance"), CASES)
def test_pure_motion_tracked_in_physics(mode: str, axis: str, value: float, tolerance: float):
    """A pure Table II motion held for 1 s is achieved within the stated relative error."""
    loop = Lockstep(mode)
    loop.run(np.zeros(6), 0.2)
    trace = loop.run(_unit(axis, value), 1.0)
    k = ("TX", "TY", "TZ", "RX", "RY", "RZ").index(axis)
    achieved = trace.average_twist()[k]
    assert achieved == pytest.approx(value, rel=tolerance)
    assert all(s == "solved" for s in trace.status)
    # The estimate (joints only) stays on the ground truth.
    assert np.linalg.norm(trace.estimate_G[-1] - trace.position_G[-1]) < 1e-3


def test_hhx_tx_starts_at_once_and_the_ball_stays_where_it_stops():
    """HHx T_X both ways, then T_Z: moving within 0.1 s, on speed, held still, no wandering.

    (With both fingers pressed past saturation the ball used to wait ~0.15 s for the
    trailing finger's target to use up its preload, and off-centre, where the levers
    differ, ran on by a millimetre once stopped.)
    """
    loop = Lockstep("HHx")
    loop.run(np.zeros(6), 0.2)
    for sign in (+1, -1):
        trace = loop.run(_unit("TX", sign * V), 1.0)
        x = np.array(trace.position_G)[:, 0]
        assert sign * (x[50] - x[0]) > 0.8e-3  # 0.1 s at 10 mm/s: 1 mm
        assert trace.average_twist()[0] == pytest.approx(sign * V, rel=0.03)
        rest = loop.run(np.zeros(6), 0.5)
        assert rest.drift_m() < 0.2e-3
    # T_Z between the fingers decides nothing: the finger that holds the position keeps it,
    # and the ball does not wander along X (it did by 0.8 mm, both fingers saturated).
    for sign in (+1, -1):
        trace = loop.run(_unit("TZ", sign * V), 1.0)
        assert abs(trace.position_G[-1][0] - trace.position_G[0][0]) < 0.3e-3


def test_vvh_tz_rolls_with_rx_about_the_effective_radius():
    """VVH T_Z: the ball rolls up the vertical rollers, R_X ≈ T_Z / R_eff (Fig. 5 coupling)."""
    loop = Lockstep("VVH")
    loop.run(np.zeros(6), 0.2)
    start = loop.scene.object_state().position_m
    trace = loop.run(_unit("TZ", V), 0.6)
    twist = trace.average_twist()
    assert twist[2] == pytest.approx(V, rel=0.1)
    # Contacts of fingers 1 and 2 at R·|y|/(r + R) from the X axis through the centre.
    r_eff = 0.030 * abs(start[1]) / 0.0425
    assert abs(twist[3]) == pytest.approx(V / r_eff, rel=0.15)
    assert np.linalg.norm(trace.estimate_G[-1] - trace.position_G[-1]) < 1e-3


def test_transition_vvv_to_hhx_keeps_the_ball():
    """VVV → HHx in physics: finger 3 leaves, pivots turn 90°, the ball stays put and held."""
    loop = Lockstep("VVV")
    loop.run(np.zeros(6), 0.2)
    start = np.array(loop.scene.object_state().position_m)
    trace = loop.run(np.zeros(6), 2.5, mode="HHx")
    assert loop.controller.active == "HHx"
    assert np.linalg.norm(trace.position_G[-1] - start) < 1e-3
    after = loop.run(_unit("TZ", V), 0.5)
    assert after.average_twist()[2] == pytest.approx(V, rel=0.05)


@pytest.mark.parametrize(("radius_m", "mass_kg"), [(0.02, 0.2), (0.045, 0.05)])
def test_the_estimate_reads_vvv_r_z_at_the_object_s_own_radius(radius_m, mass_kg):
    """A squeezed ball rolls on its own radius: the odometry reads R_Z within 0.5 %.

    A 0.2 kg ball at 20 mm is compressed ~0.3 mm at fingers 1 and 2; taking the roller's
    surface point for the object's velocity as well made its lever arm the radius less
    that, and the estimate read the turn 1.5 % high (3° over a 180° plan).
    """
    loop = Lockstep("VVV", radius_m=radius_m, mass_kg=mass_kg)
    loop.run(np.zeros(6), 0.2)
    trace = loop.run(_unit("RZ", W), 2.0)
    true = pin.log3(trace.rotation_G[-1] @ trace.rotation_G[0].T)[2]
    read = pin.log3(trace.estimate_rotation_G[-1] @ trace.estimate_rotation_G[0].T)[2]
    assert true > 0.9  # [rad] the ball turned
    assert read / true == pytest.approx(1.0, abs=0.005)


@pytest.mark.parametrize(
    ("mode", "radius_m", "mass_kg", "axis", "speed"),
    [
        ("VVx", 0.03, 0.05, "TY", 0.01),
        ("VVx", 0.045, 0.05, "TY", -0.01),
        ("VVH", 0.045, 0.05, "TY", 0.005),
        ("HHx", 0.02, 0.2, "TZ", 0.01),
    ],
)
def test_the_contact_fit_reads_a_squeeze_as_a_squeeze(mode, radius_m, mass_kg, axis, speed):
    """Aimed at the grip's compression, the fit keeps the estimate within 0.5 mm.

    Where the normals lean alike a squeeze read as a move is magnified: aimed at zero gap,
    VV× moved 10 mm along Y ended 1.2–1.6 mm ahead, and VVH at 45 mm (all three normals
    0.15 up) read the first squeeze as 2.3 mm of height and kept it. HH× lifting a heavy
    20 mm ball onto the top of its rollers, where the fingers close across the normals:
    the effort over the normal's own arm read centimetres of compression (8.8 mm off).
    """
    loop = Lockstep(mode, radius_m=radius_m, mass_kg=mass_kg)
    loop.run(np.zeros(6), 0.2)
    trace = loop.run(_unit(axis, speed), 1.0)
    moved = np.linalg.norm(trace.position_G[-1] - trace.position_G[0])
    assert moved > 0.8 * abs(speed)  # [m] it moved
    assert trace.estimate_position_error_m() < 0.5e-3
