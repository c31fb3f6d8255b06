"""Reachable-twist analysis: the model's Table II, cell by cell, against the docs."""

import json
import subprocess
import sys

import numpy as np
import pytest

from rollerctl.analysis import (
    AXES,
    EXPECTED_DIFFERENCES,
    PAPER_TABLE_II,
    classify,
    dof_table,
    paper_kind,
    variants,
)
from rollerctl.configurations import MODES
from rollerctl.model import HandModel

# The documented expectation (docs/kinematics.md): the paper's Table II, except the cells
# listed in EXPECTED_DIFFERENCES, with the kind the model derives for them under the
# controller's contact roles.
EXPECTED: dict[str, dict[str, str]] = {
    name: {axis: paper_kind(name, axis) for axis in AXES} for name in MODES
}
EXPECTED["VVV"] |= {"TX": "coupled", "RY": "coupled"}  # finger 3, a support, spins
EXPECTED["HHH"] |= {"TX": "pure", "RY": "pure"}
EXPECTED["VVH"] |= {"TX": "coupled", "TY": "coupled", "RY": "coupled", "RZ": "coupled"}


@pytest.fixture(scope="module")
def table():
    return dof_table(HandModel())


@pytest.mark.parametrize("name", MODES)
@pytest.mark.parametrize("axis", AXES)
def test_cell_matches_documented_expectation(table, name, axis):
    """Each of the 36 cells has the kind docs/kinematics.md states."""
    assert table[name][axis].kind == EXPECTED[name][axis]


def test_differences_are_exactly_the_documented_ones(table):
    """Every cell that differs from the paper is explained, and every explanation is used."""
    differing = {(n, a) for n in MODES for a in AXES if table[n][a].kind != paper_kind(n, a)}
    assert differing == set(EXPECTED_DIFFERENCES)


def test_couplings_name_the_papers_subscripts(table):
    """Where the paper marks a coupling, the model's coupled axes include the subscript."""
    for name, row in PAPER_TABLE_II.items():
        for axis, entry in row.items():
            if entry.startswith("coupled:"):
                assert entry.split(":")[1] in table[name][axis].coupled_with, (name, axis)


def test_the_controller_roles_give_vvv_its_ty_and_the_variants_explain_the_rest(table):
    """VVV T_Y is pure with the controller's support (none with soft fingers everywhere)."""
    assert table["VVV"]["TY"].kind == "pure" and table["VVV"]["RZ"].kind == "pure"
    v = variants(HandModel())
    assert v["VVV, soft fingers"]["TY"].kind == "none"
    for name in ("VVV", "HHH"):  # the support's spin is what makes T_X / R_Y reachable
        assert v[f"{name}, soft fingers"]["TX"].kind == "none"
    for axis in ("TX", "RY", "RZ"):  # VVH's point contacts are what let the ball spin
        assert v["VVH, soft fingers"][axis].kind == "none"
    assert v["VVH, ball on the X axis"]["TY"].kind == "pure"


def test_classify_distinguishes_pure_coupled_none():
    """A subspace spanned by TX and RY+TZ: TX pure, RY and TZ coupled, the rest none."""
    basis = np.zeros((6, 2))
    basis[0, 0] = 1.0
    basis[2, 1] = basis[4, 1] = 1.0 / np.sqrt(2.0)
    res = classify(basis)
    assert res["TX"].kind == "pure"
    assert res["RY"].kind == "coupled" and res["RY"].coupled_with == ("TZ",)
    assert res["TY"].kind == res["RX"].kind == res["RZ"].kind == "none"


def test_cli_json_has_exactly_the_six_configs_and_axes():
    """`rollerctl analyze dof --json` prints the six configurations × six axes, as computed."""
    out = subprocess.run(
        [sys.executable, "-m", "rollerctl.cli", "analyze", "dof", "--json"],
        check=True,
        capture_output=True,
        text=True,
        timeout=60,
    ).stdout
    data = json.loads(out)
    assert set(data["configs"]) == set(MODES)
    for name in MODES:
        assert list(data["configs"][name]) == list(AXES)
        assert data["configs"][name] == EXPECTED[name]


def test_cli_table_marks_every_difference():
    """The plain table marks the differing cells with * and explains each."""
    out = subprocess.run(
        [sys.executable, "-m", "rollerctl.cli", "analyze", "dof"],
        check=True,
        capture_output=True,
        text=True,
        timeout=60,
    ).stdout
    assert out.count("*") >= 2 * len(EXPECTED_DIFFERENCES)
    assert all(f"{name} {axis}:" in out for name, axis in EXPECTED_DIFFERENCES)
