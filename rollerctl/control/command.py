"""From the QP's joint rates to the joint command: integrated references, preload, limits.

Position targets integrate the commanded rates (the reference), so that a finger that must
yield gets a target behind it (re-anchoring on the measured angle every tick would leave two
current-limited fingers pressing against each other, the object held still). The reference
stays within ``reference_band_rad`` of the measurement, so that a blocked joint cannot wind
it up. A pressing finger's target is pushed a preload into the object (its current limit,
the grip, then sets the squeeze); a joining finger tracks its reference exactly, so that it
meets the object with its reference on the contact.
"""

from __future__ import annotations

import numpy as np

from rollerctl.control.interface import Command
from rollerctl.linalg import clamp
from rollerctl.model import PROXIMAL_IDX

__all__ = ["JointReference", "joint_command"]


class JointReference:
    """The integrated joint reference [rad] (9), started from the measurement."""

    def __init__(self, band_rad: float) -> None:
        self.band_rad = band_rad
        self.value_rad: np.ndarray | None = None

    def reset(self) -> None:
        """Start again from the next measurement."""
        self.value_rad = None

    def advance(
        self, theta_rad: np.ndarray, rate_rad_s: np.ndarray, elapsed_s: float
    ) -> np.ndarray:
        """Integrate ``rate_rad_s`` over ``elapsed_s``, within the band around ``theta_rad``."""
        start = theta_rad if self.value_rad is None else self.value_rad
        self.value_rad = clamp(
            start + rate_rad_s * elapsed_s, theta_rad - self.band_rad, theta_rad + self.band_rad
        )
        return self.value_rad

    def lead(
        self,
        fingers: np.ndarray,
        theta_rad: np.ndarray,
        closing: np.ndarray,
        rate_rad_s: np.ndarray,
        elapsed_s: float,
    ) -> None:
        """Bring the proximal references of ``fingers`` (3, bool) up to their measurement.

        A reference behind the measured angle (plus this tick's motion) toward the object
        (``closing``, +1 / −1 per finger) is moved onto it; one ahead (a finger blocked by
        the object, pressing) stays. The preload then lies past the angle the finger is at.
        """
        j = PROXIMAL_IDX
        here = theta_rad[j] + rate_rad_s[j] * elapsed_s
        behind = fingers & (closing * (self.value_rad[j] - here) < 0.0)
        self.value_rad[j] = np.where(behind, here, self.value_rad[j])

    def reanchor(
        self,
        fraction: np.ndarray,
        theta_rad: np.ndarray,
        rate_rad_s: np.ndarray,
        elapsed_s: float,
    ) -> None:
        """Move the proximals' references ``fraction`` (3) of the way to the measurement.

        A finger that starts to yield holds where it is: its reference, which led it while
        it pushed, is brought back onto the measured angle (plus this tick's motion).
        """
        j = PROXIMAL_IDX
        here = theta_rad[j] + rate_rad_s[j] * elapsed_s
        self.value_rad[j] += fraction * (here - self.value_rad[j])


def joint_command(
    reference_rad: np.ndarray,
    rate_rad_s: np.ndarray,
    preload_rad: np.ndarray,
    closing: np.ndarray,
    effort: np.ndarray,
    lower_rad: np.ndarray,
    upper_rad: np.ndarray,
) -> Command:
    """The command: the reference with each proximal's preload toward the object, in limits.

    Args:
        reference_rad: the integrated reference (9).
        rate_rad_s: the commanded joint rates (9).
        preload_rad: each proximal's preload (3, ≥ 0).
        closing: +1 / −1 per finger: the proximal direction that closes on the object.
        effort: effort limits (9) [N·m].
        lower_rad: joint position limits (9).
        upper_rad: joint position limits (9).
    """
    position = reference_rad.copy()
    position[PROXIMAL_IDX] += preload_rad * closing
    return Command(clamp(position, lower_rad, upper_rad), rate_rad_s.copy(), effort)
