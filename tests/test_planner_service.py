"""The planner service's goal handling (pure: its inputs given as the wire messages would be).

Pre-emption, cancel, a palm-frame goal on an unknown orientation, waiting out stale inputs;
the same service over real processes is tests/test_goto.py's.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rollerctl.services.planner import INPUT_TIMEOUT_S, GoalService, goal_of

from rollerctl.contact import Sphere
from rollerctl.controller_status import ControllerStatus
from rollerctl.exceptions import ValidationError
from rollerctl.messages import GoalCancel, GoalCommand, ObjectState
from rollerctl.params import NOMINAL_SPHERE
from rollerctl.planning import ExecutionState, Planner

QUARTER_Z = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]
SETTLED_VVV = ControllerStatus("ok", "running", "VVV", "VVV", "solved", 1.0)


@pytest.fixture(scope="module")
def service() -> GoalService:
    return GoalService(Planner(Sphere(NOMINAL_SPHERE.radius)))


def _object(known: bool = True) -> ObjectState:
    return ObjectState(
        position=[0.0, 0.0, 0.08],
        orientation=[0.0, 0.0, 0.0, 1.0],
        linear=[0.0] * 3,
        angular=[0.0] * 3,
        source="odometry",
        orientation_known=known,
    )


def test_a_new_goal_preempts_the_running_one_and_a_cancel_stops_it(service):
    """Goal b pre-empts a (a: canceled, naming b); a cancel of b stops it with zero twist."""
    service.accept(GoalCommand(id="a", orientation=QUARTER_Z, frame="relative"))
    out, fb = service.step(0.0, _object(), SETTLED_VVV, None)
    assert out.state is ExecutionState.ACTIVE and fb.state == "active"
    assert fb.plan == ["VVV RZ +90.0°"] and fb.running == "VVV RZ +90.0°"
    out, _ = service.step(0.1, _object(), SETTLED_VVV, None)
    assert out.twist_G[5] > 0.0  # turning about +Z
    assert service.accept(GoalCommand(id="a", orientation=QUARTER_Z, frame="relative")) == []
    sent = service.accept(GoalCommand(id="b", orientation=QUARTER_Z, frame="relative"))
    assert [(f.id, f.state) for f in sent] == [("a", "canceled"), ("b", "accepted")]
    assert "pre-empted by b" in sent[0].reason
    service.step(0.2, _object(), SETTLED_VVV, None)
    assert service.cancel(GoalCancel(id="a")) == []  # not the running goal
    (fb,) = service.cancel(GoalCancel())
    assert (fb.id, fb.state) == ("b", "canceled")
    assert service.step(0.3, _object(), SETTLED_VVV, None) == (None, None)
    assert service.counters["canceled"] == 2


def test_palm_goal_on_an_unknown_orientation_is_a_bad_goal(service):
    """A goal in G while the controller does not know the orientation: refused, bad_goal."""
    service.accept(GoalCommand(id="palm", orientation=QUARTER_Z))
    _, fb = service.step(0.0, _object(known=False), SETTLED_VVV, None)
    assert fb.state == "aborted" and fb.bad_goal and "orientation_known" in fb.reason
    service.accept(GoalCommand(id="rel", orientation=QUARTER_Z, frame="relative"))
    _, fb = service.step(0.0, _object(known=False), SETTLED_VVV, None)
    assert fb.state == "active"  # a relative goal needs no known orientation


def test_stale_inputs_wait_at_zero_twist_then_abort(service):
    """No fresh state/object: zero twist while it lasts, an abort naming it after the timeout."""
    service.accept(GoalCommand(id="gap", orientation=QUARTER_Z, frame="relative"))
    service.step(0.0, _object(), SETTLED_VVV, None)
    out, _ = service.step(0.1, _object(), SETTLED_VVV, None)
    assert out.twist_G.any()
    out, fb = service.step(0.2, None, SETTLED_VVV, None)
    assert fb is None and not np.asarray(out.twist_G).any()
    out, fb = service.step(0.3 + INPUT_TIMEOUT_S, None, SETTLED_VVV, None)
    assert fb.state == "aborted" and "no fresh state/object" in fb.reason


def test_a_controller_fault_aborts_with_its_detail(service):
    """The controller's fault status ends the goal, its detail the reason."""
    service.accept(GoalCommand(id="f", orientation=QUARTER_Z, frame="relative"))
    service.step(0.0, _object(), SETTLED_VVV, None)
    _, fb = service.step(0.1, _object(), SETTLED_VVV, "fault: finger 1 lost the object")
    assert fb.state == "aborted" and "finger 1 lost the object" in fb.reason


@pytest.mark.parametrize(
    "fields, reason",
    [
        ({}, "schema"),  # neither orientation nor position
        ({"orientation": [0.0, 0.0, 0.0, 2.0]}, "not_unit_quaternion"),
        ({"position": [0.0, 0.0, math.nan]}, "non_finite"),
        ({"position": [0.1, 0.0, 0.0], "frame": "relative"}, "out_of_range"),
        ({"orientation": QUARTER_Z, "frame": "world"}, "schema"),
        ({"orientation": QUARTER_Z, "tolerance_rad": 0.0}, "out_of_range"),
        ({"orientation": QUARTER_Z, "final_mode": "XYZ"}, "unknown_mode"),
    ],
)
def test_bad_goals_are_refused_with_a_reason(fields, reason):
    """A goal that cannot mean anything is refused by its message type, with its reason key."""
    with pytest.raises(ValidationError) as error:
        GoalCommand(id="bad", **fields)
    assert error.value.reason == reason


def test_wire_goal_becomes_the_planning_goal():
    """Frame, tolerances, position and final configuration carry over unchanged."""
    goal = goal_of(
        GoalCommand(
            id="g",
            position=[0.0, 0.002, 0.0],
            frame="relative",
            tolerance_m=5e-4,
            final_mode="VVH",
        )
    )
    assert goal.orientation_xyzw is None and goal.frame == "relative"
    assert goal.position_G == (0.0, 0.002, 0.0) and goal.position_tolerance_m == 5e-4
    assert goal.final_configuration == "VVH"
