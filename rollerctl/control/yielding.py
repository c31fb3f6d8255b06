"""On a physical grasp, one finger holds the position and the opposite one squeezes.

Two current-limited fingers both pressed past saturation hold the object still whatever
their targets do, and off-centre, where their levers differ, let it drift until one reaches
its target. So a pressing finger the object moves toward (along its contact normal, for the
commanded twist) while the object moves away from an opposite finger (normals' cosine below
``opposed_cos``) yields: its preload goes, fully at ``yield_speed_m_s`` beyond a deadband,
and its effort limit rises, so that it tracks its retreating target while the opposite
finger's saturated effort squeezes. Where no motion decides it (at rest, R_Y, T_Z between
the fingers) the last choice stands, so the object stays where the yielding finger holds it.

The opposite finger of a yielding one is this tick's squeezer (:attr:`Yielding.squeezing`):
its press must be real, so its reference is brought up to its measured angle if it lags it
(:meth:`rollerctl.control.command.JointReference.lead`). A finger that held the object on its
target at rest (the last choice made it the holder) would otherwise push it along with no
press at all, and be found on its target, lost, when the motion ends.
"""

from __future__ import annotations

import numpy as np

from rollerctl.contact import RollerContacts
from rollerctl.control.settings import ControllerSettings
from rollerctl.linalg import clamp, row_dot, skew
from rollerctl.params import FINGERS

__all__ = ["Yielding", "approach_speeds_m_s", "horizontal_directions", "opposed_fingers"]


def horizontal_directions(normals_G: np.ndarray) -> np.ndarray:
    """Unit directions (K, 3) of the normals in the palm's horizontal plane (⟂ Z_G).

    Two fingers squeeze against each other when these point apart: a ball larger than the
    nominal one sits lower on HH rollers, its contact normals tilt up by 40–50° and the
    full normals are no longer opposite, while their horizontal parts still are.
    """
    flat = normals_G * np.array([1.0, 1.0, 0.0])
    norm = np.sqrt(row_dot(flat, flat))
    return flat / np.maximum(norm, 1e-9)[:, None]


def opposed_fingers(contacts: RollerContacts, opposed_cos: float) -> np.ndarray:
    """(3, 3) per pair of fingers (index finger − 1): do their contacts squeeze each other?"""
    out = np.zeros((len(FINGERS), len(FINGERS)), dtype=bool)
    idx = np.array(contacts.fingers, dtype=int) - 1
    squeeze = horizontal_directions(contacts.normal_G)
    out[idx[:, None], idx] = squeeze @ squeeze.T < opposed_cos
    return out


def approach_speeds_m_s(
    contacts: RollerContacts, twist_G: np.ndarray, centre_G: np.ndarray
) -> np.ndarray:
    """Per contact: the speed [m/s] at which the object's surface moves toward the roller.

    Along the contact normal (roller → object), for the object twist ``twist_G`` of its
    centre ``centre_G``: ``−nᵀ(v + ω × (p_obj − o))``.
    """
    v, w = twist_G[:3], twist_G[3:]
    surface = v - skew(contacts.object_point_G - centre_G) @ w  # v + ω × d
    return -row_dot(contacts.normal_G, surface)


class Yielding:
    """How much each finger yields (0 presses, 1 holds position), kept from tick to tick."""

    def __init__(self, settings: ControllerSettings) -> None:
        self.settings = settings
        self.fraction = np.zeros(len(FINGERS))
        #: (3, 3) which fingers' contacts oppose each other, at the last update.
        self.opposed = np.zeros((len(FINGERS), len(FINGERS)), dtype=bool)
        #: (3) the fingers a motion made squeeze at the last update: pressing, opposite a
        #: finger that yields.
        self.squeezing = np.zeros(len(FINGERS), dtype=bool)

    def reset(self) -> None:
        """Every finger presses."""
        self.fraction = np.zeros(len(FINGERS))
        self.opposed[:] = False
        self.squeezing[:] = False

    def update(
        self,
        contacts: RollerContacts,
        pressing: tuple[int, ...],
        twist_G: np.ndarray,
        centre_G: np.ndarray,
    ) -> np.ndarray:
        """This tick's yield fraction per finger (3) for the achieved twist (0: not pressing)."""
        s = self.settings
        rows = [k for k, i in enumerate(contacts.fingers) if i in pressing]
        idx = np.array([contacts.fingers[k] - 1 for k in rows], dtype=int)
        out = np.zeros(len(FINGERS))
        out[idx] = self.fraction[idx]  # a finger that does not press does not yield
        self.opposed = opposed_fingers(contacts, s.opposed_cos)
        self.squeezing = np.zeros(len(FINGERS), dtype=bool)
        if rows:
            speeds = approach_speeds_m_s(contacts, twist_G, centre_G)[rows]
            opposed = self.opposed[idx[:, None], idx]  # the diagonal is never opposed
            # toward finger a and away from an opposite b: min(speed_a, −speed_b), the best b
            pair = np.minimum(speeds[:, None], -speeds[None, :])
            best = np.where(opposed, pair, -np.inf).max(axis=1) - s.yield_deadband_m_s
            decisive = best.max()
            if decisive > 0.0:
                target = clamp(best / s.yield_speed_m_s, 0.0, 1.0)
                blend = min(1.0, decisive / s.yield_speed_m_s)
                out[idx] += blend * (target - out[idx])
                yields = best > 0.0
                self.squeezing[idx] = ~yields & (opposed & yields[None, :]).any(axis=1)
        self.fraction = out
        return out
