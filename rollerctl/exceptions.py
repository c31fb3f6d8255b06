"""One exception base class; subclasses carry the data a caller needs to act on."""

from __future__ import annotations

__all__ = [
    "ContactError",
    "MissingOptionalDependency",
    "NoContactSolution",
    "NoDisplay",
    "NoGrasp",
    "NoPlan",
    "PlanningError",
    "RollerctlError",
    "SolverError",
    "UnknownConfiguration",
    "UnsupportedGoal",
    "UsageError",
    "ValidationError",
]


class RollerctlError(Exception):
    """Base class of every error rollerctl raises on purpose."""


class UsageError(RollerctlError):
    """A user error (a bad flag, endpoint or file): one line on stderr and exit code 2."""


class MissingOptionalDependency(RollerctlError):
    """An optional heavy dependency is not installed; the message says how to install it."""


class ContactError(RollerctlError):
    """A contact could not be computed or solved (no solution, degenerate geometry)."""


class NoContactSolution(ContactError):
    """The joint angles that put a roller on the object could not be found."""

    def __init__(self, finger: int, residual: float, detail: str = "") -> None:
        self.finger = finger
        self.residual = residual
        super().__init__(
            f"finger {finger}: no joint angles put the roller on the object "
            f"(residual {residual:.3g} m){': ' + detail if detail else ''}"
        )


class NoGrasp(ContactError):
    """An object that some configurations cannot hold; ``failures`` says why, per name."""

    def __init__(self, radius_m: float, failures: dict[str, str]) -> None:
        self.radius_m = radius_m
        self.failures = failures
        reasons = "; ".join(f"{name}: {why}" for name, why in failures.items())
        super().__init__(
            f"no grasp of a sphere of radius {radius_m * 1e3:g} mm in "
            f"{', '.join(failures)} ({reasons})"
        )


class UnknownConfiguration(RollerctlError):
    """A configuration name that is not one of Table II's."""

    def __init__(self, name: str, known: tuple[str, ...]) -> None:
        self.name = name
        self.known = known
        super().__init__(f"unknown configuration {name!r}; expected one of {', '.join(known)}")


class SolverError(RollerctlError):
    """The per-tick QP failed; ``status`` is the solver's own status string."""

    def __init__(self, status: str, iterations: int = 0) -> None:
        self.status = status
        self.iterations = iterations
        super().__init__(f"QP solve failed: {status} after {iterations} iterations")


class ValidationError(RollerctlError):
    """A wire payload did not parse or validate; ``reason`` is a short counter key."""

    def __init__(self, reason: str, detail: str = "") -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason}: {detail}" if detail else reason)


class NoDisplay(RollerctlError):
    """A GUI was asked for where there is no display to open it on."""


class PlanningError(RollerctlError):
    """A plan could not be made or its model not built."""


class NoPlan(PlanningError):
    """No sequence of allowed segments reaches the goal; ``closest_rad`` says how close."""

    def __init__(self, start: str, final: str, closest_rad: float, detail: str = "") -> None:
        self.start = start
        self.final = final
        self.closest_rad = closest_rad
        super().__init__(
            f"no plan from {start} to the goal ending in {final} "
            f"(closest {closest_rad * 57.29577951308232:.1f}° off){': ' + detail if detail else ''}"
        )


class UnsupportedGoal(PlanningError):
    """A goal the planner cannot pursue for this object (a face of a sphere, say)."""
