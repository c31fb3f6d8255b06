"""The prototype compiled kernels give the NumPy path's contacts and rows (numba: optional)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from trajectories import DATA, EVERY, kinematic

from rollerctl.configurations import MODES, nominal_grasp
from rollerctl.contact import Sphere
from rollerctl.control import context as context_mod
from rollerctl.control.context import ContactRows
from rollerctl.exceptions import ContactError
from rollerctl.params import FINGERS

ck = pytest.importorskip("rollerctl.control.contact_kernel", exc_type=ImportError)


def _rollers(model, mode: str, offset_m: np.ndarray):
    g = nominal_grasp(mode, 0.02, model)
    model.update(g.q)
    return model.roller_kinematics(), g.object_position_G + offset_m


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize(
    "offset_mm", [(0.0, 0.0, 0.0), (0.4, -0.3, 0.2), (14.0, 0.0, 0.0), (0.0, 14.0, 0.0)]
)
def test_kernels_equal_the_numpy_path(model, mode, offset_mm):
    """Side, rim and end-cap contacts (14 mm off, an unused finger's roller is passed its end)."""
    rollers, centre = _rollers(model, mode, 1e-3 * np.array(offset_mm))
    p, sphere = model.params, Sphere(0.02)
    pose = pin.SE3(np.eye(3), centre)
    want = sphere.contacts_with_rollers(
        pose, rollers.centres_G, rollers.axes_G, p.roller_radius, p.roller_length, FINGERS
    )
    got = ck.sphere_contacts(
        centre, rollers.centres_G, rollers.axes_G, p.roller_radius, p.roller_length, 0.02, FINGERS
    )
    for field in ("point_G", "object_point_G", "normal_G", "gap_m", "axial_m"):
        np.testing.assert_allclose(getattr(got, field), getattr(want, field), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(got.on_side, want.on_side)
    rows = ck.contact_rows(want, rollers.centres_G, rollers.jacobians, centre)
    expected = ContactRows.of(want, rollers, centre).block
    np.testing.assert_allclose(rows.block, expected, rtol=0, atol=1e-14)


def test_kernel_refuses_a_centre_on_a_roller_axis(model):
    rollers, _ = _rollers(model, "VVV", np.zeros(3))
    p = model.params
    with pytest.raises(ContactError, match="finger 2"):
        ck.sphere_contacts(
            rollers.centres_G[1] + 0.001 * rollers.axes_G[1],
            rollers.centres_G,
            rollers.axes_G,
            p.roller_radius,
            p.roller_length,
            0.02,
            FINGERS,
        )


def test_kinematic_loop_with_the_kernels_replays_the_recording(model, monkeypatch):
    """The controller with both kernels in its path gives the recorded trajectory (1e-9)."""

    def contacts(self, pose, centres, axes, radius, length, fingers):
        return ck.sphere_contacts(
            pose.translation, centres, axes, radius, length, self.radius_m, fingers
        )

    def rows(cls, contacts, rollers, centre):
        return ck.contact_rows(contacts, rollers.centres_G, rollers.jacobians, centre)

    monkeypatch.setattr(Sphere, "contacts_with_rollers", contacts)
    monkeypatch.setattr(context_mod.ContactRows, "of", classmethod(rows))
    recorded = np.load(DATA)
    for mode in ("VVV", "HHx", "VVH"):
        got = kinematic(model, mode)[::EVERY]
        np.testing.assert_allclose(got, recorded[f"kin_{mode}"], atol=1e-9)
