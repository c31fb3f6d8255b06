"""In-process PyBullet behaviour of the sim's scene: grasp, actuation, watchdog."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rollerctl.sim.scene import JointTargets, ObjectSpec, Scene

from rollerctl.configurations import nominal_grasp
from rollerctl.params import JOINT_NAMES, limits_of

ROLLERS = ("roller_1", "roller_2", "roller_3")


def _settled(mode: str) -> Scene:
    grasp = nominal_grasp(mode)
    scene = Scene(ObjectSpec.sphere())
    scene.close_on_object(grasp.q_by_name, grasp.object_position_G)
    return scene


@pytest.mark.parametrize("mode", ["VVV", "HHx"])
def test_settled_grasp_holds_ball_against_gravity(mode: str) -> None:
    """The settled nominal grasp holds the ball for 2 s of sim time with < 2 mm drift."""
    with _settled(mode) as scene:
        used = {"VVV": {1, 2, 3}, "HHx": {1, 2}}[mode]
        assert set(scene.fingers_in_grasp) == used
        start = scene.object_state().position_m
        scene.step(2000)
        end = scene.object_state()
        assert np.linalg.norm(end.position_m - start) < 2e-3
        assert np.linalg.norm(end.linear_m_s) < 1e-2
        assert {c.finger for c in scene.contacts()} == used


def _expected_spin_about_z(scene: Scene, roller_speed_rad_s: float) -> float:
    """Ball angular velocity about Z_G that matches the rollers' surface velocity (no slip)."""
    centre = scene.object_state().position_m
    z = np.array([0.0, 0.0, 1.0])
    num = den = 0.0
    for contact in scene.contacts():
        roller_centre, rot = scene.link_frame(f"roller_{contact.finger}")
        p = contact.position_on_roller_m
        v_roller = roller_speed_rad_s * np.cross(rot[:, 2], p - roller_centre)
        lever = np.cross(z, p - centre)  # velocity of p on the ball per rad/s about Z
        num += float(v_roller @ lever)
        den += float(lever @ lever)
    return num / den


def test_vvv_rollers_turn_ball_about_z_the_right_way() -> None:
    """Spinning all three rollers in VVV turns the ball about Z as the contact geometry says."""
    with _settled("VVV") as scene:
        speed = 4.0
        expected = _expected_spin_about_z(scene, speed)
        assert abs(expected) > 1.0  # r/R ≈ 0.4: a real rotation is expected
        start = scene.object_state().position_m
        scene.command(JointTargets(velocity_rad_s=dict.fromkeys(ROLLERS, speed)), scene.time_s)
        scene.step(200)  # spin up
        yaw_rates = []
        for _ in range(10):
            scene.step(30)
            yaw_rates.append(scene.object_state().angular_rad_s[2])
        measured = float(np.mean(yaw_rates))
        assert math.copysign(1.0, measured) == math.copysign(1.0, expected)
        assert abs(measured - expected) < 0.1 * abs(expected)
        assert np.linalg.norm(scene.object_state().position_m - start) < 3e-3


def test_stale_command_stops_rollers_and_holds_joints() -> None:
    """A joint command older than 0.1 s stops the rollers and holds the other joints."""
    with _settled("VVV") as scene:
        scene.command(JointTargets(velocity_rad_s=dict.fromkeys(ROLLERS, 4.0)), scene.time_s)
        index = [JOINT_NAMES.index(n) for n in ROLLERS]
        for _ in range(80):  # 80 ms: still fresh
            scene.step()
            assert not scene.enforce_watchdog(scene.time_s)
        assert np.all(scene.joint_state().velocity_rad_s[index] > 3.0)
        for _ in range(300):
            scene.step()
            scene.enforce_watchdog(scene.time_s)
        assert scene.held
        state = scene.joint_state()
        assert np.all(np.abs(state.velocity_rad_s[index]) < 0.05)
        assert np.linalg.norm(scene.object_state().angular_rad_s) < 0.05
        q_held = state.position_rad
        scene.step(300)
        scene.enforce_watchdog(scene.time_s)
        others = [k for k, n in enumerate(JOINT_NAMES) if not n.startswith("roller")]
        drift = np.abs(scene.joint_state().position_rad[others] - q_held[others])
        assert np.max(drift) < math.radians(0.5)
        assert len(scene.contacts()) >= 3  # still grasping


def test_targets_are_clipped_to_joint_limits() -> None:
    """Commands beyond the joint limits drive the joints no further than the limits."""
    with Scene(ObjectSpec.sphere()) as scene:
        scene.command(
            JointTargets(
                position_rad={"proximal_1": 9.0, "pivot_1": -2.0, "pivot_2": 2.0},
                velocity_rad_s={"roller_1": 500.0},
                effort={"proximal_1": 99.0},
            ),
            0.0,
        )
        scene.step(1500)
        q = scene.q_by_name()
        v = dict(zip(JOINT_NAMES, scene.joint_state().velocity_rad_s, strict=True))
        assert q["proximal_1"] <= limits_of("proximal_1").upper_rad + 0.02
        assert q["pivot_1"] >= limits_of("pivot_1").lower_rad - 0.02
        assert q["pivot_2"] <= limits_of("pivot_2").upper_rad + 0.02
        assert abs(v["roller_1"]) <= limits_of("roller_1").velocity_rad_s + 0.1


def test_box_and_cylinder_objects_plug_in() -> None:
    """A box and a cylinder are created with the given mass and fall under gravity."""
    for spec in (
        ObjectSpec("box", (0.02, 0.02, 0.02), 0.04, 0.8),
        ObjectSpec("cylinder", (0.02, 0.05), 0.04, 0.8),
    ):
        with Scene(spec) as scene:
            scene.reset({}, (0.0, 0.3, 0.3))
            scene.step(100)
            obj = scene.object_state()
            assert obj.linear_m_s[2] < -0.5  # falling freely, nothing in the way
    with pytest.raises(ValueError, match="unknown object shape"):
        Scene(ObjectSpec("torus", (0.01,)))
