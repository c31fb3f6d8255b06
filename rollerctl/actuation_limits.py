"""Actuation limits that whoever drives a motor (sim, bridge) applies, whatever it is told.

Independent of the controller: a forged or buggy ``cmd/joints`` that passes validation is
still bounded here.

- **Grip ceiling**: a proximal's effort (its current limit, i.e. the grip) is clamped to
  ``[0, grip_effort_max_nm]``, a configured ceiling below the motor's stall torque
  (``deploy/bridge.toml`` ``bridge.grip_effort_max_nm``, ``rollerctl sim
  --grip-effort-max``). The default :data:`DEFAULT_GRIP_EFFORT_MAX_NM` is five times the
  controller's grip for the nominal objects (0.1 N·m, ``docs/controller.md``) and above the
  sim's initial squeeze (0.3 N·m); at the 4.1 N·m stall torque a "crush" command (proximals
  to +60°) ejected the nominal ball at 10 m/s.
- **Slew limit**: a position target moves toward the commanded one at most at the joint's
  velocity limit (:func:`rollerctl.params.limits_of`): a target that jumps across the range
  is followed at the speed the motor is rated for, never as a step.

Public API: :func:`clamp_effort`, :class:`SlewLimiter`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from rollerctl.params import limits_of

__all__ = ["DEFAULT_GRIP_EFFORT_MAX_NM", "SlewLimiter", "clamp_effort"]

#: Default grip ceiling [N·m]: 5x the controller's 0.1 N·m grip, 12 % of the XM430 stall.
DEFAULT_GRIP_EFFORT_MAX_NM = 0.5


def clamp_effort(name: str, effort: float, grip_effort_max_nm: float) -> float:
    """Effort magnitude a joint may be given [N·m].

    Args:
        name: Wire joint name.
        effort: Commanded effort [N·m] (its sign is ignored).
        grip_effort_max_nm: Grip ceiling of the proximal joints [N·m].

    Returns:
        ``|effort|`` clamped to the actuator limit and, for a proximal, to the ceiling.
    """
    ceiling = limits_of(name).effort
    if name.startswith("proximal"):
        ceiling = min(ceiling, grip_effort_max_nm)
    return min(ceiling, abs(effort))


class SlewLimiter:
    """Position targets that follow the commanded ones at most at each joint's speed limit.

    ``goal`` is what was commanded; ``target`` what is sent to the motor now. Each
    :meth:`advance` moves every target toward its goal by at most ``v_max·dt``.

    Args:
        names: The position-controlled joints (wire names).
        velocity_limits_rad_s: Per-joint speed limit; default the URDF's (``limits_of``).
    """

    def __init__(
        self,
        names: Iterable[str],
        velocity_limits_rad_s: Mapping[str, float] | None = None,
    ) -> None:
        self.names = tuple(names)
        self.v_max_rad_s = {
            n: (velocity_limits_rad_s or {}).get(n, limits_of(n).velocity_rad_s) for n in self.names
        }
        self.target_rad: dict[str, float] = {}
        self.goal_rad: dict[str, float] = {}

    def reset(self, positions_rad: Mapping[str, float]) -> None:
        """Targets and goals at these positions (a hold, a start): no motion pending."""
        for name, q in positions_rad.items():
            if name in self.v_max_rad_s and math.isfinite(q):
                self.target_rad[name] = self.goal_rad[name] = float(q)

    def seed(self, positions_rad: Mapping[str, float]) -> None:
        """Start the joints that have no target yet at these (measured) positions."""
        self.reset({n: q for n, q in positions_rad.items() if n not in self.target_rad})

    def stop(self) -> None:
        """Cancel pending motion: every goal becomes the present target (a hold)."""
        self.goal_rad.update(self.target_rad)

    def command(self, goals_rad: Mapping[str, float]) -> None:
        """New goals; a joint without a target yet starts at its goal (no reference)."""
        for name, q in goals_rad.items():
            if name in self.v_max_rad_s and math.isfinite(q):
                self.goal_rad[name] = float(q)
                self.target_rad.setdefault(name, float(q))

    def advance(self, dt_s: float) -> bool:
        """Move every target toward its goal by at most ``v_max·dt_s``; True if one moved."""
        moved = False
        for name, goal in self.goal_rad.items():
            target = self.target_rad[name]
            if target == goal:
                continue
            step = self.v_max_rad_s[name] * max(0.0, dt_s)
            self.target_rad[name] = (
                min(goal, target + step) if goal > target else max(goal, target - step)
            )
            moved = True
        return moved

    @property
    def settled(self) -> bool:
        """Every target is at its goal."""
        return all(self.target_rad[n] == g for n, g in self.goal_rad.items())
