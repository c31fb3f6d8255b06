"""Centre hold: at rest, the estimated centre is brought back to where the hand stopped.

The twist is a velocity command, and the QP realises it open loop: nothing brings the
object back when it moves on its own. At rest between two current-limited fingers it does:
both are pressed past saturation, the object stands in a neutral equilibrium, and off
centre, where the fingers' levers differ, it drifts (1.8 mm in 10 s after a V → H
transition, faster with the latency of processes) until one finger reaches its target and
the grasp is judged lost. The contact fit measures the centre from the joints
(:mod:`rollerctl.estimation`), so at rest the translation is closed on it: the desired
twist gains ``gain · (reference − estimate)`` along the configuration's pure translation
axes of Table II (the others it cannot realise without trading another axis).

The reference is the estimate when the hand came to rest, kept within ``band_m`` of the
current estimate (a blocked correction cannot wind it up); the correction is bounded by
``speed_m_s``. While a motion is commanded or a transition runs, the QP and the yielding
policy (:mod:`rollerctl.control.yielding`) decide, and the reference restarts.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from rollerctl.configurations import PAPER_TABLE_II, TWIST_AXES
from rollerctl.linalg import clamp

__all__ = ["CentreHold", "held_axes"]


@cache
def held_axes(configuration: str) -> np.ndarray:
    """Mask (3, read-only) of the linear axes X, Y, Z that ``configuration`` translates purely.

    Read every tick: built once per configuration.
    """
    axes = PAPER_TABLE_II[configuration]
    mask = np.array([axes.get(TWIST_AXES[k]) == "pure" for k in range(3)])
    mask.flags.writeable = False
    return mask


class CentreHold:
    """Where the object's centre [m] (in G) is held at rest, and the correction toward it."""

    def __init__(self, gain_1_s: float, band_m: float, speed_m_s: float) -> None:
        self.gain_1_s = gain_1_s
        self.band_m = band_m
        self.speed_m_s = speed_m_s
        self.reference_G: np.ndarray | None = None

    def reset(self) -> None:
        """Not at rest: the next call starts the reference at its estimate."""
        self.reference_G = None

    def correction(self, estimate_G: np.ndarray, axes: np.ndarray) -> np.ndarray:
        """The linear velocity [m/s] (3, in G) to command on ``axes`` at rest.

        Args:
            estimate_G: the estimated centre [m].
            axes: mask (3) of the axes held.
        """
        if self.reference_G is None or self.gain_1_s <= 0.0:
            self.reference_G = estimate_G.copy()
            return np.zeros(3)
        self.reference_G = clamp(
            self.reference_G, estimate_G - self.band_m, estimate_G + self.band_m
        )
        error = np.where(axes, self.reference_G - estimate_G, 0.0)
        return clamp(self.gain_1_s * error, -self.speed_m_s, self.speed_m_s)
