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

Rejects are counted in the executor's :class:`rollerctl.messages.RejectCounter` (status
counters ``rejected_incomplete``, ``rejected_foreign``, ``rejected_anonymous``) and logged
at its limited rate. On watchdog expiry (no accepted command for the timeout) both
executors stop the rollers and hold the joints.

Public API: :class:`CommandGate` (``check`` for :class:`rollerctl.transport.Latest`,
``on_owner_token`` for a liveliness subscriber on ``{p}/alive/controller``), the owner
fields ``owner`` and ``owner_changes``.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Iterable

import zenoh

from rollerctl.messages import JointCommand

__all__ = ["OWNER_COMPONENT", "CommandGate"]

log = logging.getLogger("rollerctl.command_gate")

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
        self.owner = ""
        self.owner_changes = 0
        self._token_up = False
        self._last_accepted_s = -math.inf
        self._lock = threading.Lock()

    def check(self, command: JointCommand, sender: str, now_s: float) -> tuple[str, str] | None:
        """Decide on one decoded command received at ``now_s`` (monotonic).

        Returns:
            None if accepted, else ``(reason, detail)`` for the reject counter.
        """
        missing = self.joints.difference(command.name)
        if missing:
            return "incomplete", f"{len(missing)} of {len(self.joints)} joints missing"
        if not sender:
            return "anonymous", "no source id on the sample"
        with self._lock:
            if sender != self.owner:
                silent = now_s - self._last_accepted_s > self.timeout_s
                if self.owner and (self._token_up or not silent):
                    return "foreign", f"from {sender[:8]}…, owner is {self.owner[:8]}…"
                self._change_owner(sender, "first command" if not self.owner else "took over")
            self._last_accepted_s = now_s
        return None

    def on_owner_token(self, sample: zenoh.Sample) -> None:
        """Liveliness callback for ``{p}/alive/controller``: a DELETE releases the owner."""
        self.token_changed(sample.kind == zenoh.SampleKind.PUT)

    def token_changed(self, up: bool) -> None:
        """The ``alive/controller`` token appeared (``up``) or went (the owner is released)."""
        with self._lock:
            self._token_up = up
            if not up and self.owner:
                self._change_owner("", f"its {OWNER_COMPONENT} token went")

    def _change_owner(self, sender: str, why: str) -> None:
        first = not self.owner and self.owner_changes == 0  # a normal start: not a warning
        log.log(
            logging.INFO if first else logging.WARNING,
            "%s: owner of cmd/joints %s -> %s (%s)",
            self.component,
            self.owner[:8] or "none",
            sender[:8] or "none",
            why,
        )
        self.owner = sender
        if sender:
            self.owner_changes += 1
