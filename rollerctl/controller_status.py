"""Reading ``status/controller``: active configuration, goal, QP status, transition progress.

The controller service publishes (``services/controller.py``, ``ControllerService.status``)
``detail = "<loop state>; mode <active>; goal <goal>; qp <status>"`` (further ``; ...``
parts may follow, e.g. ``limited: ...``) and the counters
``transition_progress`` (0..1, 1 when settled) and ``mode_changes``. This is the contract
that acknowledged mode changes rely on (docs/protocol.md, "Acknowledged mode changes");
:func:`parse` reads it back.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from rollerctl.messages import Status

__all__ = ["SETTLED", "ControllerStatus", "parse"]

_DETAIL = re.compile(
    r"^(?P<loop>.*?); mode (?P<active>[^;\s]+); goal (?P<goal>[^;\s]+); qp (?P<qp>[^;]*?)"
    r"\s*(?:;.*)?$"
)
SETTLED = 1.0 - 1e-3  # transition_progress at or above this: the transition is over


@dataclass(frozen=True)
class ControllerStatus:
    """One ``status/controller`` sample, read.

    Attributes:
        state: ``ok`` / ``degraded`` / ``fault``.
        loop: What the loop is doing (``running``, ``waiting for state/joints``, ...).
        active: The configuration in force (a transition's source while it runs).
        goal: The configuration asked for last.
        qp: The QP's status of the last tick (``solved`` when all is well).
        progress: Transition progress, 0..1 (1 when settled).
    """

    state: str
    loop: str
    active: str
    goal: str
    qp: str
    progress: float

    def reached(self, mode: str) -> bool:
        """Whether ``mode`` is the goal, is in force and the transition has settled."""
        return self.goal == mode and self.active == mode and self.progress >= SETTLED


def parse(status: Status) -> ControllerStatus | None:
    """Read a ``status/controller`` message; None if its detail is not the contract's."""
    match = _DETAIL.match(status.detail.removeprefix("stopped; "))
    if match is None:
        return None
    return ControllerStatus(
        state=status.state,
        loop=match["loop"],
        active=match["active"],
        goal=match["goal"],
        qp=match["qp"],
        progress=float(status.counters.get("transition_progress", 1.0)),
    )
