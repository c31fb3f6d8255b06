"""The control loop on a fake clock: catch-up, timeouts, mode changes, rejects and safe holds."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from rollerctl.services.control_loop import MAX_CATCH_UP_S, ControlLoop

from rollerctl.configurations import nominal_grasp
from rollerctl.control import Controller
from rollerctl.kinematic_plant import RIGID_SETTINGS
from rollerctl.messages import JointState
from rollerctl.params import JOINT_NAMES, NOMINAL_SPHERE

PERIOD_S = 0.002


class FakeClock:
    """Monotonic seconds that a test advances by hand."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        """The time now [s]."""
        return self.now_s


class RecordingController(Controller):
    """A real controller that records the times each step was given."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.calls: list[tuple[float, float, str]] = []
        self.fail_next = False

    def step(self, joint_state, target, elapsed_s, horizon_s):
        """Record the times, fail when told, else the real step."""
        self.calls.append((elapsed_s, horizon_s, target.configuration))
        if self.fail_next:
            self.fail_next = False
            raise RuntimeError("injected failure")
        return super().step(joint_state, target, elapsed_s, horizon_s)


@pytest.fixture
def setup(model):
    clock = FakeClock()
    # The joints stay at the model's nominal grasp: rigid contacts, nothing compressed.
    ctl = RecordingController(model, "VVV", settings=RIGID_SETTINGS)
    loop = ControlLoop(ctl, PERIOD_S, clock=clock, wall_clock=lambda: 0.0)
    grasp = nominal_grasp("VVV", NOMINAL_SPHERE.radius, model)
    return clock, ctl, loop, grasp.q.copy()


def state(theta: np.ndarray, names=JOINT_NAMES) -> JointState:
    by_name = dict(zip(JOINT_NAMES, theta.tolist(), strict=True))
    return JointState(
        name=list(names),
        position=[by_name[n] for n in names],
        velocity=[0.0] * len(names),
        effort=[0.0] * len(names),
        stamp=0.0,
    )


def tick(loop, clock, theta, twist=None, dt=PERIOD_S, names=JOINT_NAMES):
    clock.now_s += dt
    return loop.tick(state(theta, names), clock.now_s, twist, clock.now_s)


def test_a_late_tick_integrates_the_time_since_the_last_one(setup):
    """Elapsed time is the real gap (first tick: one period); the horizon stays one period."""
    clock, ctl, loop, theta = setup
    tick(loop, clock, theta)
    tick(loop, clock, theta, dt=0.007)
    assert ctl.calls[0][:2] == (PERIOD_S, PERIOD_S)
    assert ctl.calls[1][0] == pytest.approx(0.007) and ctl.calls[1][1] == PERIOD_S


def test_a_stall_longer_than_the_cap_is_caught_up_to_the_cap_only(setup):
    """A 0.5 s stall integrates MAX_CATCH_UP_S, not 0.5 s (references would jump the preload)."""
    clock, ctl, loop, theta = setup
    tick(loop, clock, theta)
    clock.now_s += 0.5
    loop.tick(state(theta), clock.now_s, np.zeros(6), clock.now_s)
    assert ctl.calls[-1][0] == MAX_CATCH_UP_S


def test_a_stale_twist_commands_zero_twist_and_is_counted(setup):
    """A twist older than the timeout is replaced by zero: the rollers get no rate from it."""
    clock, _, loop, theta = setup
    twist = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5])
    for _ in range(20):  # the tracked twist ramps up to the command (twist shaping)
        fresh = tick(loop, clock, theta, twist)
    assert abs(fresh.diagnostics.twist[5] - 0.5) < 0.05
    clock.now_s += 0.25  # the twist is 0.25 s old: stale
    stale = loop.tick(state(theta), clock.now_s, twist, clock.now_s - 0.25)
    assert loop.stats.stale_twist_ticks == 1
    assert np.abs(stale.diagnostics.twist).max() < 1e-6


def test_a_stale_state_sends_nothing_and_is_logged_once(setup, caplog):
    """No fresh state/joints: no command, counted, one warning; its return is logged once."""
    clock, ctl, loop, theta = setup
    tick(loop, clock, theta)
    caplog.set_level(logging.INFO, logger="rollerctl.controller")
    old = state(theta)
    for _ in range(5):
        clock.now_s += PERIOD_S
        out = loop.tick(old, clock.now_s - 0.5, None, 0.0)
        assert out.command is None
    assert loop.stats.waiting_state_ticks == 5
    assert sum("stale" in r.message for r in caplog.records) == 1
    out = tick(loop, clock, theta)
    assert out.command is not None
    assert sum("fresh again" in r.message for r in caplog.records) == 1
    assert ctl.calls[-1][0] == PERIOD_S  # after a gap, no catch-up over the gap


def test_repeated_stale_states_are_logged_once_per_interval(setup, caplog):
    """Three stalls in a row (a loaded sim): one warning and one return, every tick counted."""
    clock, _, loop, theta = setup
    tick(loop, clock, theta)
    caplog.set_level(logging.INFO, logger="rollerctl.controller")
    for _ in range(3):  # within STALE_LOG_INTERVAL_S of each other (real time: microseconds)
        clock.now_s += PERIOD_S
        assert loop.tick(state(theta), clock.now_s - 0.5, None, 0.0).command is None
        assert tick(loop, clock, theta).command is not None
    assert loop.stats.waiting_state_ticks == 3
    assert sum("stale" in r.message for r in caplog.records) == 1
    assert sum("fresh again" in r.message for r in caplog.records) == 1


def test_a_mode_change_mid_transition_retargets_the_controller(setup):
    """set_mode during a transition sends the new goal; the active configuration is kept."""
    clock, ctl, loop, theta = setup
    tick(loop, clock, theta)
    assert loop.stats.transition_progress == 1.0  # settled in VVV
    loop.set_mode("HHx")
    assert loop.stats.transition_progress == 0.0  # not "100 %" before the transition starts
    tick(loop, clock, theta)
    assert ctl.goal == "HHx" and ctl.active == "VVV"
    loop.set_mode("HHH")  # its pivots are 90° away too: still a transition
    tick(loop, clock, theta)
    assert ctl.calls[-1][2] == "HHH" and ctl.goal == "HHH" and ctl.active == "VVV"
    assert loop.stats.mode_changes == 2
    assert not loop.set_mode("XYZ") and loop.goal == "HHH"


def test_a_failed_tick_holds_the_last_good_command_not_the_message(setup):
    """A tick that raises answers with the previous command's targets, rollers stopped."""
    clock, ctl, loop, theta = setup
    good = tick(loop, clock, theta, np.array([0, 0, 0, 0, 0, 0.5])).command
    ctl.fail_next = True
    forged = theta.copy()
    forged[[0, 3, 6]] -= 0.01  # proximals opened a little: must not reach the command
    out = tick(loop, clock, forged)
    assert loop.stats.tick_errors == 1
    assert out.command.position == good.position
    assert out.command.effort == good.effort
    assert out.command.velocity == [0.0] * 9


def test_an_incomplete_state_is_rejected_and_held(setup):
    """A state/joints without every joint is counted and answered by the last good command."""
    clock, ctl, loop, theta = setup
    good = tick(loop, clock, theta).command
    calls = len(ctl.calls)
    out = tick(loop, clock, theta, names=JOINT_NAMES[:3])
    assert loop.stats.rejected_incomplete == 1
    assert len(ctl.calls) == calls  # the controller never saw it
    assert out.command.position == good.position


def test_a_state_that_jumps_beyond_the_velocity_limits_is_rejected(setup):
    """A proximal 0.5 rad away 2 ms after the last state is suspect: counted, not used."""
    clock, ctl, loop, theta = setup
    tick(loop, clock, theta)
    jumped = theta.copy()
    jumped[0] -= 0.5
    calls = len(ctl.calls)
    out = tick(loop, clock, jumped)
    assert loop.stats.rejected_suspect_jump == 1 and len(ctl.calls) == calls
    assert out.command is not None and out.command.velocity == [0.0] * 9
    tick(loop, clock, theta)  # the real state goes on
    assert len(ctl.calls) == calls + 1


def test_an_axis_the_configuration_cannot_produce_is_reported_limited(setup):
    """VVV asked for T_Z (Table II: none): limited, with the axis and the reason named."""
    clock, _, loop, theta = setup
    tick(loop, clock, theta, np.array([0, 0, 0.01, 0, 0, 0.5]))
    assert loop.stats.limited.startswith("T_Z at"), loop.stats.limited
    assert "not a motion of VVV" in loop.stats.limited
    assert "R_Z" not in loop.stats.limited  # the possible axis is delivered
    tick(loop, clock, theta, np.array([0, 0, 0, 0, 0, 0.5]))
    assert loop.stats.limited == ""


def test_the_estimate_says_when_its_orientation_is_unknown(setup):
    """Started on the assumed grasp: orientation unknown; a measured pose makes it known."""
    import pinocchio as pin

    from rollerctl.messages import ObjectState

    clock, ctl, loop, theta = setup
    out = tick(loop, clock, theta)
    assert out.object_state(0.0).orientation_known is False
    assert out.object_state(0.0).orientation_uncertainty_rad is None  # nothing to bound
    pose = ctl.object_pose_G
    measured = ObjectState(
        position=pose.translation.tolist(),
        orientation=[0.0, 0.0, 0.0, 1.0],
        linear=[0.0] * 3,
        angular=[0.0] * 3,
        source="mocap",
    )
    clock.now_s += PERIOD_S
    out = loop.tick(state(theta), clock.now_s, None, clock.now_s, measured)
    assert out.object_state(0.0).orientation_known is True
    stated = out.object_state(0.0).orientation_uncertainty_rad
    assert stated == ctl.odometry.orientation_uncertainty_rad and 0.0 <= stated < 1e-3
    ctl.reset(pin.SE3(pose), "VVV")
    assert ctl.orientation_known
