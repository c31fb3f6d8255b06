"""``rollerctl evaluate``: the lockstep matrix through the real controller and PyBullet."""

from __future__ import annotations

import json

import pytest

from rollerctl.commands.evaluate import main
from rollerctl.evaluation import (
    BOUNDS,
    Ball,
    CellResult,
    all_transitions,
    parse_motion,
    parse_transition,
    run_cell,
    run_matrix,
    table_ii_motions,
)
from rollerctl.params import NOMINAL_SPHERE

NOMINAL = ["--radius", "0.03", "--mass", "0.05", "--friction", "0.8"]


def test_evaluate_reports_the_nominal_ball_within_bounds(capsys, tmp_path):
    """Nominal ball: VVV R_Z+ and VVV→VVH within bounds in the JSON, the files written."""
    argv = [*NOMINAL, "--motions", "VVV:RZ+", "--transitions", "VVV>VVH"]
    assert main([*argv, "--json", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr()
    figures = json.loads(out.out)
    cells = {c["cell"]: c for c in figures["cells"]}
    assert set(cells) == {"VVV RZ+", "VVV>VVH"}
    rz = cells["VVV RZ+"]
    assert rz["achieved_pct"] == pytest.approx(100.0, abs=BOUNDS.achieved_pct)
    assert rz["held"] is True and rz["outside"] == []
    assert rz["position_error_mm"] < BOUNDS.position_mm
    assert rz["orientation_error_deg"] < BOUNDS.orientation_deg
    switch = cells["VVV>VVH"]
    assert 0.0 < switch["transition_s"] <= BOUNDS.transition_s
    assert switch["centre_move_mm"] < BOUNDS.centre_move_mm
    assert switch["achieved_pct"] == pytest.approx(100.0, abs=BOUNDS.achieved_pct)
    assert switch["held"] is True and switch["outside"] == []
    assert "[2/2] R30 m50 μ0.8" in out.err  # a progress line per cell
    assert json.loads((tmp_path / "evaluate.json").read_text())["cells"] == figures["cells"]
    assert (tmp_path / "evaluate.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_evaluate_prints_a_table_row_per_cell(capsys):
    """Without --json: the ball's table, one row per cell, and the count within bounds."""
    assert main([*NOMINAL, "--motions", "HHx:TX-", "--transitions", "none"]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("HHx TX-"))
    achieved = float(row.split()[2])
    assert achieved == pytest.approx(100.0, abs=BOUNDS.achieved_pct)
    assert "yes" in row.split()
    assert "R30 m50 μ0.8: 1 of 1 cells within bounds" in out


def test_a_ball_without_a_controller_is_a_reported_cell_not_a_crash():
    """A 100 mm ball: the cell says no controller, and why (the configurations it can't hold)."""
    result = run_cell(Ball(0.100, 0.05, 0.8), parse_motion("VVV:RZ+"))
    assert result.outcome.startswith("no controller: ")
    assert "VVV" in result.outcome
    assert result.outside() == [result.outcome]
    assert result.achieved_pct is None


def test_a_stall_is_a_shortfall_the_status_names():
    """HH× T_Z+ lifting a 200 g ball of 20 mm stalls near the end of its second: 86 % true.

    The cell records what ``status/controller`` said was short, and the stall is among it.
    """
    result = run_cell(Ball(0.02, 0.2, 0.5), parse_motion("HHx:TZ+"))
    assert result.achieved_pct < 100.0 - BOUNDS.said_short_pct
    assert any(said.startswith("T_Z (") for said in result.reported), result.reported
    assert not result.short_unreported()


def test_a_shortfall_the_status_never_named_is_outside_the_bounds():
    """The audit of item 5: short beyond 10 % with the axis unnamed is flagged, named is not."""
    ball = Ball(0.03, 0.05, 0.8)
    short = CellResult(ball, "HHx TZ+", "motion", achieved_pct=80.0)
    assert short.short_unreported()
    assert "short, and the status did not say so" in short.outside()
    short.reported = ["T_X (not a motion of HHx alone)"]  # another axis named
    assert short.short_unreported()
    short.reported = ["T_Z (at the workspace edge)"]
    assert not short.short_unreported()
    assert short.outside() == ["achieved 80 % (said: T_Z (at the workspace edge))"]
    switch = CellResult(ball, "HHH>VVx", "transition", achieved_pct=85.0, transition_s=1.0)
    assert switch.short_unreported()  # VV×'s motion after the switch: R_Z+
    switch.reported = ["R_Z (joint limit: roller_1)"]
    assert not switch.short_unreported()
    assert not CellResult(ball, "HHx TZ+", "motion", achieved_pct=91.0).short_unreported()
    faulted = CellResult(ball, "HHx TZ+", "motion", achieved_pct=5.0)
    faulted.statuses = ["fault: finger 1 lost the object", "solved"]
    assert not faulted.short_unreported()  # the fault said it


def test_the_estimate_states_the_orientation_error_it_cannot_see():
    """VV× R_Z at 45 mm tips the ball unseen (over 2°); the stated uncertainty covers it.

    The contacts' spin rows disagree there; at the nominal ball the error and the statement
    are both small.
    """
    tipped = run_cell(Ball(0.045, 0.05, 0.8), parse_motion("VVx:RZ+"))
    assert tipped.orientation_error_deg > BOUNDS.orientation_deg
    assert tipped.orientation_uncertainty_deg >= tipped.orientation_error_deg
    assert not tipped.beyond_stated
    assert "(stated ±" in "; ".join(tipped.outside())
    nominal = run_cell(Ball(0.03, 0.05, 0.8), parse_motion("VVV:RZ+"))
    assert nominal.orientation_error_deg < nominal.orientation_uncertainty_deg < 1.0


def test_the_estimate_states_what_a_heavy_ball_s_turn_may_slip():
    """VV× → HH× with a 200 g ball of 45 mm: the contacts' torsion slips alike, unseen.

    The estimate's turn is off by more than 2° and its rows disagree on nothing; the turn's
    drift (odometry.TURN_DRIFT) states it.
    """
    r = run_cell(Ball(0.045, 0.2, 1.0), parse_transition("VVx>HHx"))
    assert r.orientation_error_deg > BOUNDS.orientation_deg
    assert r.orientation_uncertainty_deg >= r.orientation_error_deg
    assert not r.beyond_stated


def test_workers_give_the_figures_of_one_process():
    """--jobs 2 (spawned workers) reproduces the serial figures: the lockstep is deterministic."""
    ball = Ball(NOMINAL_SPHERE.radius, NOMINAL_SPHERE.mass_kg, NOMINAL_SPHERE.friction)
    cells = [parse_motion("VVV:RZ+"), parse_motion("HHx:TX+")]
    serial = run_matrix([ball], cells, jobs=1)
    parallel = run_matrix([ball], cells, jobs=2)
    assert [r.cell for r in parallel] == [c.name for c in cells]
    for a, b in zip(serial, parallel, strict=True):
        assert a.achieved_pct == pytest.approx(b.achieved_pct, abs=1e-9)
        assert a.position_error_mm == pytest.approx(b.position_error_mm, abs=1e-9)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--motions", "VVV:TX+"], "not a Table II motion of VVV"),
        (["--transitions", "VVV>VVV"], "source and goal are the same"),
        (["--transitions", "VVV>ABC"], "unknown configuration 'ABC'"),
        (["--radius", "-0.01"], "--radius must be positive"),
        (["--motions", "none", "--transitions", "none"], "no cells"),
    ],
)
def test_bad_arguments_exit_2_with_the_reason(capsys, argv, message):
    """A motion, transition or ball that does not exist: exit 2 and say which."""
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_the_matrix_has_every_table_ii_motion_and_the_30_transitions():
    """Pure motions both signs (20), with the coupled ones 28; 30 ordered transitions."""
    assert len(table_ii_motions()) == 20
    assert len(table_ii_motions(include_coupled=True)) == 28
    pairs = {(t.source, t.goal) for t in all_transitions()}
    assert len(pairs) == 30 and all(a != b for a, b in pairs)


# The issue-9 acceptance sample: the ends and the middle of each parameter, the others
# nominal. Deselected by default (pyproject: -m "not slow"); run with `pytest -m slow`.
SAMPLE = [
    Ball(0.020, 0.050, 0.8),
    Ball(0.030, 0.050, 0.8),
    Ball(0.045, 0.050, 0.8),
    Ball(0.030, 0.020, 0.8),
    Ball(0.030, 0.200, 0.8),
    Ball(0.030, 0.050, 0.5),
    Ball(0.030, 0.050, 1.0),
]


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("ball", SAMPLE, ids=lambda b: b.label.replace("μ", "mu").replace(" ", "-"))
def test_every_cell_of_a_sample_ball_within_bounds(ball):
    """Every pure Table II motion and every transition meets the bounds (±5 %, 1 mm, 2°, held)."""
    results = run_matrix([ball], [*table_ii_motions(), *all_transitions()])
    outside = {r.cell: r.outside() for r in results if r.outside()}
    assert not outside, f"{len(outside)} of {len(results)} cells outside: {outside}"
