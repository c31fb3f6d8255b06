"""Every key expression of the wire protocol, under one prefix."""

from __future__ import annotations

__all__ = ["DEFAULT_PREFIX", "Keys"]

DEFAULT_PREFIX = "rollerctl/hand0"
_KEY_FORBIDDEN = frozenset("*$#?@ ")


class Keys:
    """Every key expression of the protocol, under one prefix."""

    def __init__(self, prefix: str = DEFAULT_PREFIX) -> None:
        prefix = prefix.strip("/")
        if not prefix or _KEY_FORBIDDEN.intersection(prefix) or "//" in prefix:
            raise ValueError(f"invalid key prefix {prefix!r}: no wildcards, spaces or '//'")
        self.prefix = prefix
        self.cmd_twist = f"{prefix}/cmd/twist"
        self.cmd_mode = f"{prefix}/cmd/mode"
        self.cmd_grasp = f"{prefix}/cmd/grasp"
        self.cmd_joints = f"{prefix}/cmd/joints"
        self.state_joints = f"{prefix}/state/joints"
        self.state_object = f"{prefix}/state/object"
        self.sim_object = f"{prefix}/sim/object"
        self.state_object_measured = f"{prefix}/state/object_measured"
        self.state_grasp = f"{prefix}/state/grasp"
        self.cmd_goal = f"{prefix}/cmd/goal"
        self.cmd_goal_cancel = f"{prefix}/cmd/goal_cancel"
        self.state_goal = f"{prefix}/state/goal"
        self.status_all = f"{prefix}/status/*"
        self.alive_all = f"{prefix}/alive/*"

    def status(self, component: str) -> str:
        """Status key of one component."""
        return f"{self.prefix}/status/{component}"

    def alive(self, component: str) -> str:
        """Liveliness token key of one component."""
        return f"{self.prefix}/alive/{component}"

    @staticmethod
    def component_of(key: str) -> str:
        """Last chunk of a ``status/...`` or ``alive/...`` key: the component name."""
        return str(key).rsplit("/", 1)[-1]

    def __repr__(self) -> str:
        return f"Keys({self.prefix!r})"
