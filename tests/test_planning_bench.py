"""``rollerctl goals``: its goals and its summary (the lockstep runs are the benchmark's)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollerctl.commands.goals import GoalRun, axis_goals, random_goals, summary


def _run(name: str, radius_m: float, state: str, error_deg: float, mm: float = 0.2) -> GoalRun:
    return GoalRun(name, radius_m, state, "", error_deg, mm, 10.0, 2.0, 5, "plan")


def test_goals_are_seeded_and_the_axis_goals_are_six_quarter_turns():
    """The same seed gives the same goals; the axis goals are ±90° about X, Y and Z."""
    a = [g.orientation_xyzw for _, g in random_goals(5, seed=3)]
    assert a == [g.orientation_xyzw for _, g in random_goals(5, seed=3)]
    assert a != [g.orientation_xyzw for _, g in random_goals(5, seed=4)]
    goals = axis_goals()
    assert [n for n, _ in goals] == ["RX+90", "RX-90", "RY+90", "RY-90", "RZ+90", "RZ-90"]
    for _, g in goals:
        assert g.frame == "relative"
        assert abs(g.orientation_xyzw[3]) == pytest.approx(math.cos(math.pi / 4))


def test_summary_counts_success_against_ground_truth():
    """A goal the executor calls reached but 4° off ground truth is a failure, with its reason."""
    runs = [
        _run("a", 0.02, "succeeded", 1.0),
        _run("b", 0.02, "succeeded", 4.0),  # beyond the 3° bound
        _run("c", 0.03, "aborted", 50.0),
        _run("d", 0.03, "succeeded", 0.5, mm=3.5),  # beyond the 3 mm bound
        _run("e", 0.03, "succeeded", 0.7),
    ]
    assert [r.success for r in runs] == [True, False, False, False, True]
    text = summary(runs)
    assert "20 mm   1/2    50%" in text and "30 mm   1/3    33%" in text
    assert "all   2/5    40%" in text
    p50 = np.percentile([1.0, 4.0, 50.0, 0.5, 0.7], 50)
    assert f"{p50:.2f} / " in text.splitlines()[3]
    assert sum("failed" in line for line in text.splitlines()) == 3
