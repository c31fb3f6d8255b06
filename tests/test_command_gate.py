"""The owner rule, the command rule and the actuation limits, as pure functions.

The owner rule is that of ``cmd/joints`` at the sim and the bridge and of ``state/joints``
at the controller. (Over real processes: ``tests/test_untrusted_inputs.py`` for the sim,
``tests/test_bridge_process.py`` for the bridge against its emulators.)
"""

from __future__ import annotations

import logging
import math

import pytest

from rollerctl.actuation_limits import DEFAULT_GRIP_EFFORT_MAX_NM, SlewLimiter, clamp_effort
from rollerctl.command_gate import CommandGate
from rollerctl.messages import JointCommand
from rollerctl.params import JOINT_NAMES, limits_of
from rollerctl.transport import SessionOwner

TIMEOUT_S = 0.1


def _command(names=JOINT_NAMES) -> JointCommand:
    n = len(names)
    return JointCommand(name=list(names), position=[0.0] * n, velocity=[0.0] * n, effort=[0.0] * n)


def test_only_a_complete_identified_command_is_accepted():
    """Partial and empty commands are incomplete; a complete one without a source, anonymous."""
    gate = CommandGate(JOINT_NAMES, TIMEOUT_S, "test")
    assert gate.check(_command(JOINT_NAMES[:3]), "a", 0.0)[0] == "incomplete"
    assert gate.check(_command(()), "a", 0.0)[0] == "incomplete"
    assert gate.check(_command(), "", 0.0)[0] == "anonymous"
    assert gate.owner == "" and gate.owner_changes == 0
    assert gate.check(_command(), "a", 0.0) is None
    assert gate.owner == "a" and gate.owner_changes == 1


def test_a_foreign_sender_is_refused_while_the_owner_token_is_up(caplog):
    """With alive/controller up, another sender is foreign however long the owner is silent."""
    gate = CommandGate(JOINT_NAMES, TIMEOUT_S, "test")
    gate.token_changed(True)
    assert gate.check(_command(), "owner", 0.0) is None
    assert gate.check(_command(), "intruder", 0.01)[0] == "foreign"
    assert gate.check(_command(), "intruder", 10.0)[0] == "foreign"  # silent owner, token up
    with caplog.at_level(logging.WARNING, logger="rollerctl.transport.owner"):
        gate.token_changed(False)  # the owner's token went: released, logged
        assert gate.owner == ""
        assert gate.check(_command(), "intruder", 10.1) is None
    assert gate.owner == "intruder" and gate.owner_changes == 2
    changes = [
        (r.levelno, r.message) for r in caplog.records if "owner of cmd/joints" in r.message
    ]  # the first owner is INFO (a normal start), below the captured level
    assert [level for level, _ in changes] == [logging.WARNING] * 2  # released, intruder
    assert "token went" in changes[0][1] and "-> intruder" in changes[1][1]


def test_without_a_token_a_silent_owner_can_be_replaced():
    """No alive/controller token: the owner holds while it commands, not after a timeout."""
    gate = CommandGate(JOINT_NAMES, TIMEOUT_S, "test")
    assert gate.check(_command(), "tool", 0.0) is None
    assert gate.check(_command(), "other", 0.05)[0] == "foreign"
    assert gate.check(_command(), "tool", 0.08) is None
    assert gate.check(_command(), "other", 0.15)[0] == "foreign"  # 0.07 s since the owner
    assert gate.check(_command(), "other", 0.19) is None  # 0.11 s: taken over
    assert gate.owner == "other"


def test_grip_ceiling_applies_to_proximals_only():
    """A 4.1 N·m proximal effort becomes the ceiling; other joints keep their actuator limit."""
    assert clamp_effort("proximal_2", 4.1, DEFAULT_GRIP_EFFORT_MAX_NM) == DEFAULT_GRIP_EFFORT_MAX_NM
    assert clamp_effort("proximal_2", -0.2, DEFAULT_GRIP_EFFORT_MAX_NM) == 0.2
    assert clamp_effort("roller_1", 9.0, 0.01) == limits_of("roller_1").effort


def test_slew_limiter_moves_targets_at_the_speed_limit():
    """A 1 rad jump of a proximal goal takes 1/4.82 s of advances; never more per step."""
    slew = SlewLimiter(["proximal_1", "pivot_1"])
    slew.reset({"proximal_1": 0.0, "pivot_1": 0.5})
    slew.command({"proximal_1": 1.0})
    v_max = limits_of("proximal_1").velocity_rad_s
    steps, previous = 0, 0.0
    while not slew.settled:
        slew.advance(0.002)
        step = slew.target_rad["proximal_1"] - previous
        assert step <= v_max * 0.002 + 1e-12
        previous = slew.target_rad["proximal_1"]
        steps += 1
    assert steps == math.ceil(1.0 / (v_max * 0.002))
    assert slew.target_rad == {"proximal_1": 1.0, "pivot_1": 0.5}
    slew.command({"proximal_1": 0.0})
    slew.advance(0.01)
    slew.stop()  # a hold: the goal is where the target is now
    assert slew.settled and slew.target_rad["proximal_1"] == pytest.approx(1.0 - v_max * 0.01)


def test_the_state_owner_is_one_hardware_session_until_its_token_goes(caplog):
    """The controller's rule for state/joints: the same owner rule, tokens alive/sim, /bridge."""
    caplog.set_level(logging.INFO, logger="rollerctl.transport.owner")
    owner = SessionOwner("state/joints", ("sim", "bridge"), TIMEOUT_S, "test")
    owner.token_changed("sim", True)
    assert owner.check(None, "", 0.0)[0] == "anonymous"
    assert owner.check(None, "sim-1", 0.0) is None
    assert owner.check(None, "forger", 0.001)[0] == "foreign"
    assert owner.check(None, "forger", 5.0)[0] == "foreign"  # a silent owner, its token up
    owner.token_changed("bridge", True)  # another hardware token: the owner stays
    assert owner.check(None, "sim-1", 5.1) is None
    with caplog.at_level(logging.WARNING, logger="rollerctl.transport.owner"):
        owner.token_changed("sim", False)
        assert owner.owner == ""
        assert owner.check(None, "bridge-1", 5.2) is None
    assert owner.owner == "bridge-1" and owner.owner_changes == 2
    changes = [r for r in caplog.records if "owner of state/joints" in r.getMessage()]
    assert len(changes) == 3 and "(its sim token went)" in changes[1].getMessage()
    # the first owner is a normal start (INFO); the release and the next owner are warnings
    assert [r.levelno for r in changes] == [logging.INFO, logging.WARNING, logging.WARNING]


def test_the_last_samples_of_a_released_owner_do_not_make_it_the_owner_again():
    """A sim stopped: its last states arrive after its token's DELETE; the next sim's are followed.

    (The controller took the stopped sim back on such a straggler and refused the new sim.)
    """
    owner = SessionOwner("state/joints", ("sim", "bridge"), TIMEOUT_S, "test")
    owner.token_changed("sim", True)
    assert owner.check(None, "sim-1", 0.0) is None
    owner.token_changed("sim", False)
    assert owner.check(None, "sim-1", 0.007)[0] == "departed"  # in flight when it stopped
    assert owner.owner == ""
    owner.token_changed("sim", True)  # the new sim's token
    assert owner.check(None, "sim-2", 2.0) is None
    assert owner.owner == "sim-2" and owner.owner_changes == 2
    assert owner.check(None, "sim-1", 2.1)[0] == "foreign"
    # A session that goes on sending after its token went claims again once it has been
    # heard for longer than a straggler would be (the timeout), as before.
    owner.token_changed("sim", False)
    assert owner.check(None, "sim-2", 2.0 + 0.5 * TIMEOUT_S)[0] == "departed"
    assert owner.check(None, "sim-2", 2.0 + 1.5 * TIMEOUT_S) is None
