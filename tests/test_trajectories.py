"""The controller's closed loops replay the recorded trajectories (same backend: within 1e-9)."""

from __future__ import annotations

import numpy as np
import pytest
from trajectories import DATA, EVERY, LOCKSTEP, kinematic, lockstep, transitions

from rollerctl.configurations import MODES

RECORDED = np.load(DATA)


@pytest.mark.parametrize("mode", MODES)
def test_kinematic_loop_replays_the_recording(model, mode):
    """Commands, efforts, twist and estimate of a 300-tick motion equal the recorded ones."""
    np.testing.assert_allclose(kinematic(model, mode)[::EVERY], RECORDED[f"kin_{mode}"], atol=1e-9)


def test_transitions_replay_the_recording(model):
    """Eight transitions in a row: commands and progress equal the recorded ones."""
    np.testing.assert_allclose(transitions(model)[::EVERY], RECORDED["transitions"], atol=1e-9)


@pytest.mark.parametrize("mode", list(LOCKSTEP))
def test_lockstep_replays_the_recording(mode):
    """PyBullet in lockstep: ground truth, estimate and the QP's twist equal the recorded ones."""
    got = lockstep(mode, LOCKSTEP[mode])[::EVERY]
    np.testing.assert_allclose(got, RECORDED[f"lock_{mode}"], atol=1e-9)
