"""The grip: effort limits [N·m] per configuration (a proximal's current limit is its squeeze)."""

from __future__ import annotations

import numpy as np

from rollerctl.configurations import MODES

__all__ = ["GripTable"]


class GripTable:
    """Effort limits (9) per configuration; during a transition, the larger of source and goal."""

    def __init__(self, table: dict[str, np.ndarray]) -> None:
        missing = set(MODES) - set(table)
        if missing:
            raise ValueError(f"grip table lacks {sorted(missing)}")
        self.table = {k: np.asarray(v, dtype=float) for k, v in table.items()}

    @classmethod
    def uniform(cls, effort: np.ndarray) -> GripTable:
        """The same effort vector in every configuration."""
        return cls(dict.fromkeys(MODES, np.asarray(effort, dtype=float)))

    def effort(self, active: str, goal: str) -> np.ndarray:
        """Effort limits (a copy) while ``active`` is held and ``goal`` is the goal."""
        return np.maximum(self.table[active], self.table[goal])
