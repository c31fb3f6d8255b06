"""Terms of the objective: one least-squares term per file, summed by the problem builder."""

from rollerctl.control.terms.approach import Approach
from rollerctl.control.terms.base import Residual, Term
from rollerctl.control.terms.drive_spin import DriveSpin
from rollerctl.control.terms.pivot_drive import PivotDrive
from rollerctl.control.terms.regularisation import Regularisation
from rollerctl.control.terms.still_joints import StillJoints
from rollerctl.control.terms.support_slip import SupportSlip
from rollerctl.control.terms.twist_tracking import TwistTracking

__all__ = [
    "Approach",
    "DriveSpin",
    "PivotDrive",
    "Regularisation",
    "Residual",
    "StillJoints",
    "SupportSlip",
    "Term",
    "TwistTracking",
]
