"""Grasp health from the joints alone: is each finger on the object, slipping, or has it lost it?

- **In contact**: a pressing finger is blocked by the object short of its target. Its
  proximal target lies a preload past the contact (:mod:`rollerctl.control.command`), so the
  measured angle stays about that preload behind it, and the current limit holds it there.
- **Lost**: the finger reaches its target, because nothing stops it any more. A pressing
  finger whose press (target − measured, toward the object) stays below
  ``loss_press_fraction`` of the press it should have for ``loss_time_s`` has lost the
  object — unless a finger opposite it is still blocked by the object. Two saturated
  fingers leave the object in a neutral equilibrium, and it drifts until one of them stands
  on its target: that one then holds the position, stiffly, and the opposite one's press
  says the object is still between them (one side holds the position, the other the force,
  :mod:`rollerctl.control.yielding`). An object gone from between them lets both close.
  Nor has a finger on its target whose measured effort pushes toward the object, unsaturated
  (within ``loaded_effort_fraction`` of its limit): it holds the position against fingers
  that press from elsewhere (HHH with a light ball at μ 0.5: finger 3's seat pushes the ball
  0.9 mm, fingers 1 and 2 stop it, and finger 3 stands on its target at 60–90 % of its
  limit, 8–25 % while the ball is lowered), while a finger that closed on nothing stands
  there at −4 to −9 % (its links' weight opens it), and one that chases an object pushed away from
  it lags its moving target at its limit (VVV's support under a 0.49 m/s T_Y). Without a
  measured effort (a device that reports none) only the opposite pair tells.
  While a finger yields or a transition runs, no finger is judged: the yielding one has no
  press to lose, the opposite one pushes the object along and may run onto its own target
  while still on it, and turning pivots make the targets lead or lag.
  A finger that closes through where the object is has lost it too, whatever runs: its
  contact gap at the estimate (fitted to the measured contacts) below ``-compression_m``
  (a squeezed contact is compressed a fraction of a millimetre; more is the finger inside
  the object) for ``loss_time_s``. The fit keeps the gaps consistent while the object is
  there (−0.42 mm at the deepest over the 30 transitions at 20, 30 and 45 mm); the fingers
  of a dropped object close on nothing, across where it was (−2.7 mm 40 ms after a ball
  slid out of VVH → VVV). It needs contacts that leave the centre no room: two V rollers
  closing on nothing can only be fitted along the line between them. Two H rollers fit a
  sphere above or below them wherever they are, and three contacts fit one anywhere: a
  ball gone from those mid-switch is found by the press once the switch ends.
- **Slipping**: the measured joint rates disagree with the estimated object twist at the
  contact (the no-slip residual of the estimate's rows) by more than ``slip_speed_m_s`` for
  ``slip_time_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rollerctl.control.settings import ControllerSettings
from rollerctl.params import FINGERS

__all__ = ["IN_CONTACT", "LOST", "NOT_PRESSING", "SLIPPING", "GraspHealth", "GraspMonitor"]

IN_CONTACT, SLIPPING, LOST, NOT_PRESSING = "in_contact", "slipping", "lost", "not_pressing"


@dataclass(frozen=True)
class GraspHealth:
    """Per finger: its state (1..3), its press [rad] and its contact's slip speed [m/s] (3)."""

    states: dict[int, str]
    press_rad: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    slip_m_s: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    reason: str = ""

    @property
    def lost(self) -> tuple[int, ...]:
        """Fingers that lost the object."""
        return tuple(i for i, s in self.states.items() if s == LOST)

    @property
    def nominal(self) -> bool:
        """No finger lost or slipping."""
        return not self.reason


class GraspMonitor:
    """Judges each finger every tick from the last command, the measurement and the estimate."""

    def __init__(self, settings: ControllerSettings) -> None:
        self.settings = settings
        self._low_s = np.zeros(len(FINGERS))  # how long each finger's press has been low
        self._through_s = np.zeros(len(FINGERS))  # ... its contact inside the object
        self._slip_s = np.zeros(len(FINGERS))

    def reset(self) -> None:
        """Forget the timers."""
        self._low_s[:] = 0.0
        self._through_s[:] = 0.0
        self._slip_s[:] = 0.0

    def update(
        self,
        press_rad: np.ndarray,
        expected_press_rad: np.ndarray,
        slip_m_s: np.ndarray,
        elapsed_s: float,
        opposed: np.ndarray | None = None,
        gap_m: np.ndarray | None = None,
        loaded: np.ndarray | None = None,
    ) -> GraspHealth:
        """This tick's health.

        Args:
            press_rad: per finger (3), the last command's proximal target past the measured
                angle, toward the object [rad] (NaN: the finger is not on the object).
            expected_press_rad: the press each finger was commanded (0: not pressing).
            slip_m_s: per finger (3), the no-slip residual speed of its contact (NaN: none).
            elapsed_s: time since the last update [s].
            opposed: (3, 3) per pair of fingers, whether their contacts oppose each other
                (None: no pair does).
            gap_m: per finger (3), a pressing finger's contact gap at the estimate [m]
                (NaN: not pressing; None: none known).
            loaded: per finger (3), whether its measured effort pushes toward the object
                (None: not measured).
        """
        s = self.settings
        judged = expected_press_rad > 0.25 * s.preload_rad
        low = judged & (press_rad < s.loss_press_fraction * expected_press_rad)
        if opposed is not None:  # a finger on its target, the object against an opposite one
            blocked = judged & ~low
            low &= ~(opposed & blocked[None, :]).any(axis=1)
        if loaded is not None:
            low &= ~loaded
        self._low_s = np.where(low, self._low_s + elapsed_s, 0.0)
        inside = np.zeros(len(FINGERS), dtype=bool) if gap_m is None else gap_m < -s.compression_m
        self._through_s = np.where(inside, self._through_s + elapsed_s, 0.0)
        slipping = slip_m_s > s.slip_speed_m_s  # NaN (no contact) compares False
        self._slip_s = np.where(slipping, self._slip_s + elapsed_s, 0.0)
        through = self._through_s >= s.loss_time_s
        lost = (self._low_s >= s.loss_time_s) | through
        slips = self._slip_s >= s.slip_time_s
        if not (lost.any() or slips.any()):  # the common case
            states = {
                i: IN_CONTACT if j else NOT_PRESSING for i, j in zip(FINGERS, judged, strict=True)
            }
            return GraspHealth(states, press_rad, slip_m_s)
        states: dict[int, str] = {}
        reasons: list[str] = []
        for k, i in enumerate(FINGERS):
            if through[k]:
                states[i] = LOST
                reasons.append(
                    f"finger {i} lost the object (closed {1e3 * -gap_m[k]:.1f} mm into where it "
                    "is: nothing there)"
                )
            elif lost[k]:
                states[i] = LOST
                reasons.append(
                    f"finger {i} lost the object (reached its target: press "
                    f"{np.degrees(press_rad[k]):.2f}° of {np.degrees(expected_press_rad[k]):.2f}°)"
                )
            elif slips[k]:
                states[i] = SLIPPING
                reasons.append(f"finger {i} slipping ({1e3 * slip_m_s[k]:.1f} mm/s)")
            elif judged[k]:
                states[i] = IN_CONTACT
            else:
                states[i] = NOT_PRESSING
        return GraspHealth(states, press_rad, slip_m_s, "; ".join(reasons))
