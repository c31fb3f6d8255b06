"""Which ``cmd/joints`` a joint executor obeys: the one rule of the sim and the bridge.

A command is *accepted* (it is executed and it feeds the 0.1 s watchdog) only if:

1. it is **complete**: it names every joint the executor drives (all nine). A partial or
   empty command is rejected as ``incomplete``: a joint a command leaves out has no defined
   target, and an empty command must not keep the watchdog fed;
2. it comes from the **owner**, the one commanding session (``owner`` = the Zenoh id of the
   publishing session, carried in the sample's source info, see ``docs/protocol.md``). A
   command without a source id is rejected as ``anonymous``. The first sender of a complete
   command becomes the owner; any other sender is rejected as ``foreign`` until the owner's
   liveliness token ``{p}/alive/controller`` goes (or, if no such token is up, until the
   owner has been silent longer than the command timeout). Each change of owner is logged.
   This is the owner rule of :class:`rollerctl.transport.owner.SessionOwner`, which the
   controller applies to ``state/joints`` too.

Rejects are counted in the executor's :class:`rollerctl.messages.RejectCounter` (status
counters ``rejected_incomplete``, ``rejected_foreign``, ``rejected_anonymous``) and logged
at its limited rate. On watchdog expiry (no accepted command for the timeout) both
executors stop the rollers and hold the joints.

Public API: :class:`CommandGate` (``check`` for :class:`rollerctl.transport.Latest`,
``on_owner_token`` for a liveliness subscriber on ``{p}/alive/controller``), the owner
fields ``owner`` and ``owner_changes``.
"""

from __future__ import annotations

from collections.abc import Iterable

import zenoh

from rollerctl.messages import JointCommand
from rollerctl.transport.owner import SessionOwner

__all__ = ["OWNER_COMPONENT", "CommandGate"]

#: The component whose liveliness token marks a commanding session alive.
OWNER_COMPONENT = "controller"


class CommandGate:
    """Completeness and ownership of joint commands (thread-safe; Zenoh callbacks).

    Args:
        joints: The joints the executor drives; a command must name every one.
        timeout_s: The executor's command timeout [s]: an owner silent this long, with no
            ``alive/controller`` token up, may be replaced.
        component: Who applies the gate (``sim``, ``bridge``), for the log.
    """

    def __init__(self, joints: Iterable[str], timeout_s: float, component: str) -> None:
        self.joints = frozenset(joints)
        self.timeout_s = float(timeout_s)
        self.component = component
        self.ownership = SessionOwner("cmd/joints", (OWNER_COMPONENT,), timeout_s, component)

    @property
    def owner(self) -> str:
        """Zenoh id of the commanding session ("" when none)."""
        return self.ownership.owner

    @property
    def owner_changes(self) -> int:
        """How many times a session became the owner."""
        return self.ownership.owner_changes

    def check(self, command: JointCommand, sender: str, now_s: float) -> tuple[str, str] | None:
        """Decide on one decoded command received at ``now_s`` (monotonic).

        Returns:
            None if accepted, else ``(reason, detail)`` for the reject counter.
        """
        missing = self.joints.difference(command.name)
        if missing:
            return "incomplete", f"{len(missing)} of {len(self.joints)} joints missing"
        return self.ownership.admit(sender, now_s)

    def on_owner_token(self, sample: zenoh.Sample) -> None:
        """Liveliness callback for ``{p}/alive/controller``: a DELETE releases the owner."""
        self.ownership.on_token(sample)

    def token_changed(self, up: bool) -> None:
        """The ``alive/controller`` token appeared (``up``) or went (the owner is released)."""
        self.ownership.token_changed(OWNER_COMPONENT, up)
