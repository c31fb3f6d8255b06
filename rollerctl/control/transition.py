"""A transition's progress: how far the pivots and the joining fingers are from the goal."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["TransitionProgress"]


@dataclass
class TransitionProgress:
    """Progress 0..1 of the transition toward one goal; reached when both distances are small.

    The distances are the largest pivot error [rad] and the largest gap of a joining finger
    [m]; progress is measured against the largest of each seen since the goal was set.
    """

    pivot_tolerance_rad: float
    contact_tolerance_m: float
    span_rad: float = 0.0
    span_m: float = 0.0

    def restart(self) -> None:
        """A new goal: forget the spans."""
        self.span_rad = self.span_m = 0.0

    def update(self, pivot_error_rad: float, approach_gap_m: float) -> tuple[float, bool]:
        """(progress, reached) for this tick's distances."""
        self.span_rad = max(self.span_rad, pivot_error_rad)
        self.span_m = max(self.span_m, approach_gap_m)
        reached = (
            pivot_error_rad <= self.pivot_tolerance_rad
            and approach_gap_m <= self.contact_tolerance_m
        )
        if reached:
            return 1.0, True
        progress = min(
            1.0 if self.span_rad <= 0 else 1.0 - pivot_error_rad / self.span_rad,
            1.0 if self.span_m <= 0 else 1.0 - approach_gap_m / self.span_m,
        )
        return min(max(progress, 0.0), 0.999), False
