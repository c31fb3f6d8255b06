"""Swap the prototype kernels (rollerctl.control.kernels) into the product's path, and back."""

from __future__ import annotations

from rollerctl import odometry
from rollerctl.contact import Sphere
from rollerctl.control import context

ORIGINAL = (
    Sphere.contacts_with_rollers,
    context.ContactRows.__dict__["of"],
    odometry.twist_from_joint_rates,
)


def install() -> None:
    """The sphere contacts, the contact rows and the estimate's least squares compiled."""
    from rollerctl.control import kernels

    def contacts(self, pose, centres, axes, radius_m, length_m, fingers):
        return kernels.sphere_contacts(
            pose.translation, centres, axes, radius_m, length_m, self.radius_m, fingers
        )

    def rows(cls, contacts, rollers, centre_G):
        return kernels.contact_rows(contacts, rollers.centres_G, rollers.jacobians, centre_G)

    Sphere.contacts_with_rollers = contacts
    context.ContactRows.of = classmethod(rows)
    odometry.twist_from_joint_rates = kernels.twist_from_joint_rates


def uninstall() -> None:
    """The NumPy path again."""
    contacts, rows, twist = ORIGINAL
    Sphere.contacts_with_rollers = contacts
    context.ContactRows.of = rows
    odometry.twist_from_joint_rates = twist
