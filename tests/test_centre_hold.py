"""The centre hold: at rest, its correction returns the estimate to where the hand stopped."""

from __future__ import annotations

import numpy as np
import pytest

from rollerctl.control.centre_hold import CentreHold, held_axes

ALL = np.array([True, True, True])


def test_the_first_call_starts_the_reference_at_the_estimate():
    hold = CentreHold(gain_1_s=5.0, band_m=0.002, speed_m_s=0.003)
    assert not hold.correction(np.array([0.01, 0.0, 0.1]), ALL).any()
    np.testing.assert_allclose(hold.reference_G, [0.01, 0.0, 0.1])


def test_a_drift_is_pushed_back_and_a_reset_forgets_the_reference():
    hold = CentreHold(gain_1_s=5.0, band_m=0.002, speed_m_s=0.003)
    p = np.array([0.0, 0.0, 0.1])
    hold.correction(p, ALL)
    drifted = p + np.array([0.0002, 0.0, -0.0001])  # 0.2 mm along +X, 0.1 mm along -Z
    np.testing.assert_allclose(hold.correction(drifted, ALL), [-1e-3, 0.0, 5e-4])
    hold.reset()  # a motion was commanded: where it stops is the new reference
    assert not hold.correction(drifted, ALL).any()


def test_only_the_held_axes_are_corrected_and_the_correction_is_bounded():
    hold = CentreHold(gain_1_s=5.0, band_m=0.002, speed_m_s=0.003)
    hold.correction(np.zeros(3), ALL)
    far = np.array([0.01, 0.01, 0.01])  # beyond the band: the reference follows to 2 mm
    fix = hold.correction(far, np.array([True, False, False]))
    np.testing.assert_allclose(fix, [-0.003, 0.0, 0.0])  # 5/s × 2 mm = 10 mm/s, capped
    np.testing.assert_allclose(hold.reference_G, far - 0.002)


@pytest.mark.parametrize(
    ("configuration", "axes"),
    [("HHx", "XZ"), ("VVV", "Y"), ("VVH", "Y"), ("VVx", "Y"), ("HHH", "Z"), ("PPx", "")],
)
def test_the_held_axes_are_table_ii_s_pure_translations(configuration, axes):
    mask = held_axes(configuration)
    assert "".join(a for a, m in zip("XYZ", mask, strict=True) if m) == axes
