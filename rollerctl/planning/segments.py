"""What a plan is made of: transitions to a configuration and motions along one of its axes."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["AXES_G", "Centre", "Motion", "Plan", "Segment", "Transition"]

#: Unit vectors of the rotation axes a motion may turn about, in the palm frame G.
AXES_G: dict[str, np.ndarray] = {
    "RX": np.array([1.0, 0.0, 0.0]),
    "RY": np.array([0.0, 1.0, 0.0]),
    "RZ": np.array([0.0, 0.0, 1.0]),
}


@dataclass(frozen=True)
class Transition:
    """Switch the hand to configuration ``to`` (zero twist until it is in force)."""

    to: str

    def describe(self) -> str:
        """One-line text of the segment."""
        return f"→ {self.to}"


@dataclass(frozen=True)
class Motion:
    """Turn the object by ``amount_rad`` about ``axis`` (of G, through its centre).

    Attributes:
        configuration: the configuration the motion runs in (the one in force).
        axis: ``"RX"``, ``"RY"`` or ``"RZ"`` (:data:`AXES_G`).
        amount_rad: signed angle [rad], right-handed about the axis.
    """

    configuration: str
    axis: str
    amount_rad: float

    @property
    def axis_G(self) -> np.ndarray:
        """Unit vector of the axis in G."""
        return AXES_G[self.axis]

    def describe(self) -> str:
        """One-line text of the segment."""
        return f"{self.configuration} {self.axis} {math.degrees(self.amount_rad):+.1f}°"


@dataclass(frozen=True)
class Centre:
    """Move the object's centre to ``position_G`` along the configuration's pure translations.

    Attributes:
        configuration: the configuration the move runs in (the one in force).
        position_G: where the centre goes [m] (G); only the axes ``configuration``
            translates purely (Table II) are moved, the others are where they are.
    """

    configuration: str
    position_G: tuple[float, float, float]

    def describe(self) -> str:
        """One-line text of the segment."""
        mm = ", ".join(f"{1e3 * v:+.1f}" for v in self.position_G)
        return f"{self.configuration} centre → ({mm}) mm"


Segment = Transition | Motion | Centre


@dataclass(frozen=True)
class Plan:
    """Segments in order, with the model's prediction of their time and of the result.

    Attributes:
        segments: what to run, in order.
        start_configuration: the configuration in force when the plan starts.
        predicted_time_s: the sum of the segments' predicted durations [s].
        predicted_error_rad: angle between the model's final orientation and the goal [rad].
        planning_time_s: wall time the search took [s].
    """

    segments: tuple[Segment, ...]
    start_configuration: str
    predicted_time_s: float
    predicted_error_rad: float
    planning_time_s: float = 0.0

    @property
    def final_configuration(self) -> str:
        """The configuration in force after the last segment."""
        out = self.start_configuration
        for s in self.segments:
            if isinstance(s, Transition):
                out = s.to
        return out

    def describe(self) -> str:
        """The segments in one line, with the predicted time."""
        body = ", ".join(s.describe() for s in self.segments) or "(nothing to do)"
        return f"{body}  [{self.predicted_time_s:.1f} s]"
