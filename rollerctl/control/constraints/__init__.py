"""Hard constraints: one family of labelled equality rows per file."""

from rollerctl.control.constraints.base import Constraint, Equality
from rollerctl.control.constraints.fixed_rates import Fixed, FixedRates, Hold
from rollerctl.control.constraints.noslip import NoSlip, gap_rate_m_s
from rollerctl.control.constraints.pivot_sync import PivotSync
from rollerctl.control.constraints.torsion import SpinFollows

__all__ = [
    "Constraint",
    "Equality",
    "Fixed",
    "FixedRates",
    "Hold",
    "NoSlip",
    "PivotSync",
    "SpinFollows",
    "gap_rate_m_s",
]
