"""A transition between configurations, in stages: centre, turn, seat, settle.

- **centre** (:func:`~rollerctl.control.centring.needs_centring`): the centre onto fingers 1
  and 2's pivot axes, in the source configuration;
- **turn**: the pivots and the joining fingers toward the goal's targets (the layout of the
  (source, goal) pair); done when the pivots are within ``pivot_tolerance_rad`` and the
  joining fingers within ``contact_tolerance_m`` of the object, or when the joining fingers,
  within ``seat_gap_m``, stand still while asked to close (the estimate puts the object a
  fraction of a millimetre further than it is, and the model's gap never closes);
- **seat**: in the goal, the joining fingers press until their proximals rest (the model's
  gap closes before the real one where the estimate is a fraction of a millimetre off);
- **settle** (:func:`~rollerctl.control.centring.needs_settling`): the centre to the goal's
  nominal one, in the goal.

:class:`Transition` holds the stages, the running one and its timers; the controller asks it
which layout pair the running stage uses and what the centring stages command. Progress is
an equal share per stage.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rollerctl.control.centre_hold import held_axes
from rollerctl.control.centring import (
    CENTRE_CONFIGURATION,
    Centring,
    centre_error_G,
    needs_centring,
    needs_settling,
)
from rollerctl.control.settings import ControllerSettings
from rollerctl.model import PROXIMAL_IDX

__all__ = ["Transition", "TransitionProgress", "plan_stages"]


@dataclass
class TransitionProgress:
    """Progress 0..1 of the turn toward one goal; reached when both distances are small.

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


def plan_stages(source: str, goal: str, joining: tuple[int, ...], centred: bool) -> tuple[str, ...]:
    """The stages of ``source`` → ``goal``.

    Args:
        source: the active configuration.
        goal: the goal configuration (``source`` itself: a cancelled transition's return).
        joining: the fingers the transition adds (they approach the object in the turn).
        centred: whether the centre already is on the turn centre (no centre stage).
    """
    stages = ["turn"]
    if goal != source and needs_centring(source, goal) and not centred:
        stages.insert(0, "centre")
    if joining:
        stages.append("seat")
    if goal != source and needs_settling(source, goal):
        stages.append("settle")
    return tuple(stages)


class Transition:
    """The stages of the transition under way (none: settled), the running one, its timers.

    Args:
        settings: tolerances, centring and seating settings.
        nominal_centre_G: the centre [m] (G) of a configuration's nominal grasp of the object.
    """

    def __init__(
        self, settings: ControllerSettings, nominal_centre_G: Callable[[str], np.ndarray]
    ) -> None:
        self.settings = settings
        self.nominal_centre_G = nominal_centre_G
        self.progress = TransitionProgress(
            settings.pivot_tolerance_rad, settings.contact_tolerance_m
        )
        self.source = self.goal = ""
        #: The stages of the last transition, and the index of the one running.
        self.stages: tuple[str, ...] = ()
        self.index = 0
        #: The centring stage running, if one is.
        self.centring: Centring | None = None
        #: What did not go as planned in the last transition (empty: nothing).
        self.warning = ""
        #: Counts stage changes (a new stage entered, or settled).
        self.entered = 0
        self._joining: tuple[int, ...] = ()  # the fingers the transition adds
        self._seated_s = 0.0  # how long the joining fingers have been at rest [s]
        self._seat_s = 0.0  # time in the seat stage [s]
        self._blocked_s = 0.0  # how long the joining fingers have stood against the object

    def settle_at(self, configuration_name: str) -> None:
        """No transition: ``configuration_name`` in force."""
        self.source = self.goal = configuration_name
        self.stages, self.index, self.centring, self.warning = (), 0, None, ""
        self.entered += 1

    @property
    def stage(self) -> str:
        """The running stage ("": settled)."""
        return self.stages[self.index] if self.index < len(self.stages) else ""

    @property
    def settled(self) -> bool:
        """Every stage done."""
        return self.index >= len(self.stages)

    @property
    def pair(self) -> tuple[str, str]:
        """The (source, goal) configurations of the layout the running stage uses."""
        stage = self.stage
        if stage == "turn":
            return self.source, self.goal
        if stage == "centre":
            return self.source, self.source
        return self.goal, self.goal

    @property
    def turning_fingers_1_2(self) -> bool:
        """Fingers 1 and 2's pivots turn in the running stage (a V/P ↔ H switch)."""
        return self.stage == "turn" and self.source[:2] != self.goal[:2]

    def turn_centre_G(self) -> np.ndarray:
        """Where the centre is on fingers 1 and 2's pivot axes [m] (G), for this object."""
        return self.nominal_centre_G(CENTRE_CONFIGURATION)

    def centred(self, source: str, estimate_G: np.ndarray) -> bool:
        """Whether the centre is already on the turn centre (along ``source``'s axes)."""
        error = centre_error_G(self.turn_centre_G(), estimate_G, held_axes(source))
        return bool(np.linalg.norm(error) <= self.settings.centring_tolerance_m)

    def planned_centre_G(self, source: str, goal: str, estimate_G: np.ndarray) -> np.ndarray:
        """Where the stages of ``source`` → ``goal`` take the centre [m] (G) from ``estimate_G``."""
        planned = np.array(estimate_G, dtype=float)
        for stage in plan_stages(source, goal, (), self.centred(source, estimate_G)):
            if stage == "centre":
                planned = np.where(held_axes(source), self.turn_centre_G(), planned)
            elif stage == "settle":
                planned = np.where(held_axes(goal), self.nominal_centre_G(goal), planned)
        return planned

    def start(
        self, source: str, goal: str, joining: tuple[int, ...], estimate_G: np.ndarray
    ) -> None:
        """Toward ``goal`` from ``source``, whose layout to ``goal`` adds ``joining``."""
        self.progress.restart()
        self.source, self.goal, self._joining, self.warning = source, goal, joining, ""
        self.stages = plan_stages(source, goal, joining, self.centred(source, estimate_G))
        self.index = 0
        self._enter()

    def _enter(self) -> None:
        """Start the running stage."""
        s, stage = self.settings, self.stage
        self.entered += 1
        self.centring = None
        self._blocked_s = 0.0
        if stage == "seat":
            self._seated_s = self._seat_s = 0.0
        if stage not in ("centre", "settle"):
            return
        if stage == "centre":
            centre, axes = self.turn_centre_G(), held_axes(self.source)
        else:
            centre, axes = self.nominal_centre_G(self.goal), held_axes(self.goal)
        self.centring = Centring(
            self.goal,
            centre,
            axes,
            s.centring_gain_1_s,
            s.centring_speed_m_s,
            s.centring_tolerance_m,
            s.centring_timeout_s,
        )

    def _next(self) -> None:
        """The running stage is done: the next one, or settled."""
        self.index += 1
        if self.settled:
            self.centring = None
            self.entered += 1
        else:
            self._enter()

    def fraction(self, stage_fraction: float) -> float:
        """The whole transition's progress for the running stage's ``stage_fraction``."""
        if self.settled:
            return 1.0
        return min((self.index + stage_fraction) / len(self.stages), 0.999)

    def centre_velocity(self, estimate_G: np.ndarray, elapsed_s: float) -> np.ndarray | None:
        """The centring stage's linear velocity [m/s] (3, G); None outside centring stages.

        A centring stage whose centre is reached (or that times out: the warning says how
        far short) hands over to the next stage, at once.
        """
        while (centring := self.centring) is not None:
            velocity, ready = centring.update(estimate_G, elapsed_s)
            if not ready:
                return velocity
            if centring.distance_m > centring.tolerance_m:
                self.warning = (
                    f"{self.source}→{self.goal}: {self.stage} stopped "
                    f"{1e3 * centring.distance_m:.1f} mm short after {centring.elapsed_s:.1f} s"
                )
            self._next()
            elapsed_s = 0.0  # the next stage starts now
        return None

    def advance(
        self,
        pivot_error_rad: float,
        approach_gap_m: float,
        theta_dot: np.ndarray,
        q_dot: np.ndarray,
        elapsed_s: float,
    ) -> float:
        """The whole transition's progress (0..1; 1 when settled) after this tick.

        Args:
            pivot_error_rad: the largest pivot error of this tick's layout.
            approach_gap_m: the largest gap of a joining finger.
            theta_dot: measured joint rates [rad/s] (9).
            q_dot: the commanded joint rates [rad/s] (9).
            elapsed_s: time since the last tick [s].
        """
        stage = self.stage
        if stage == "seat":
            stage_fraction = self._seat(theta_dot, elapsed_s)
            done = stage_fraction >= 1.0
        elif stage in ("centre", "settle"):
            stage_fraction, done = self.centring.fraction, False
        elif stage == "turn":
            stage_fraction, done = self.progress.update(pivot_error_rad, approach_gap_m)
            near = (
                pivot_error_rad <= self.settings.pivot_tolerance_rad
                and approach_gap_m <= self.settings.seat_gap_m
            )
            if near and self._blocked(theta_dot, q_dot, elapsed_s):
                done = True
        else:
            return 1.0
        if done:
            self._next()
            return self.fraction(0.0)
        return self.fraction(stage_fraction)

    def _joining_proximals(self) -> np.ndarray:
        return PROXIMAL_IDX[[i - 1 for i in self._joining]]

    def _blocked(self, theta_dot: np.ndarray, q_dot: np.ndarray, elapsed_s: float) -> bool:
        """Whether the joining fingers have stood still while commanded to close.

        A proximal asked to close at more than five times its measured rate for
        ``seat_time_s`` is against the object.
        """
        if not self._joining:
            return False
        j = self._joining_proximals()
        asked = np.abs(q_dot[j])
        stopped = (asked > 1e-3) & (np.abs(theta_dot[j]) < 0.2 * asked)
        self._blocked_s = self._blocked_s + elapsed_s if stopped.all() else 0.0
        return self._blocked_s >= self.settings.seat_time_s

    def _seat(self, theta_dot: np.ndarray, elapsed_s: float) -> float:
        """The seat stage's fraction: the joining proximals at rest for ``seat_time_s``."""
        s = self.settings
        self._seat_s += elapsed_s
        speed = np.abs(theta_dot[self._joining_proximals()])
        self._seated_s = self._seated_s + elapsed_s if speed.max() < s.seat_speed_rad_s else 0.0
        if self._seat_s >= s.seat_timeout_s:
            return 1.0
        return min(self._seated_s / s.seat_time_s, 1.0)
