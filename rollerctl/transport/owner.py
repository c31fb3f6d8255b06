"""The one session a receiver follows on a key: its owner, by source info and liveliness.

Two keys have an owner (``docs/protocol.md``): ``cmd/joints`` at the sim and the bridge
(the commanding session, token ``alive/controller``: :mod:`rollerctl.command_gate`) and
``state/joints`` at the controller (the session that owns the hand's hardware side, token
``alive/sim`` or ``alive/bridge``). One rule for both, written here:

- a sample is identified by the Zenoh id of its publishing session, from its *source info*
  (:func:`rollerctl.transport.sender_of`); a sample without one is ``anonymous``;
- the first identified sender becomes the owner (logged, at INFO for the first one of the
  process, a warning after; counted in ``owner_changes``);
- any other sender is ``foreign`` while an owner token is up, or, with none up, while the
  owner has been heard within ``timeout_s``;
- when an owner token goes (a liveliness DELETE), the owner is released (logged) and the
  next sender becomes the owner — not the released session itself on its last samples,
  still on the way after its token's DELETE (a replaced sim's did, and the controller took
  it back and refused the new sim for good): within ``timeout_s`` of its last admitted
  sample, or until a token comes up again, they are ``departed``.

The verdicts are ``(reason, detail)`` pairs for a :class:`rollerctl.messages.RejectCounter`
(counted and logged at its limited rate by :class:`rollerctl.transport.Latest`). Source
info is not authentication: a subscriber can copy the owner's id into its own samples; on a
network with untrusted clients the hub's access control (``deploy/zenoh/hub-lan.json5``)
is what stops them.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Iterable

import zenoh

from rollerctl.transport.keys import Keys

__all__ = ["SessionOwner"]

log = logging.getLogger("rollerctl.transport.owner")


class SessionOwner:
    """Which session a receiver follows on one key (thread-safe; Zenoh callbacks).

    Args:
        what: The key it applies to, for the log (``cmd/joints``, ``state/joints``).
        components: The components whose liveliness token marks an owner alive
            (``("controller",)``; ``("sim", "bridge")``).
        timeout_s: With no owner token up, an owner silent this long [s] may be replaced.
        receiver: Who applies it (``sim``, ``bridge``, ``controller``), for the log.
    """

    def __init__(
        self, what: str, components: Iterable[str], timeout_s: float, receiver: str
    ) -> None:
        self.what = what
        self.components = tuple(components)
        self.timeout_s = float(timeout_s)
        self.receiver = receiver
        self.owner = ""
        self.owner_changes = 0
        self._tokens_up: set[str] = set()
        self._departed = ""  # the owner its token's going released (see admit)
        self._last_admitted_s = -math.inf
        self._lock = threading.Lock()

    def admit(self, sender: str, now_s: float) -> tuple[str, str] | None:
        """Decide on one sample from ``sender`` (a Zenoh id, "" if none) at ``now_s`` [s].

        Returns:
            None if it comes from the owner (or makes its sender the owner), else
            ``(reason, detail)``: ``anonymous``, ``foreign`` or ``departed``.
        """
        if not sender:
            return "anonymous", "no source id on the sample"
        with self._lock:
            if sender == self._departed:
                if now_s - self._last_admitted_s <= self.timeout_s:  # still on the way
                    return "departed", f"from {sender[:8]}…, whose token went"
                self._departed = ""
            if sender != self.owner:
                silent = now_s - self._last_admitted_s > self.timeout_s
                if self.owner and (self._tokens_up or not silent):
                    return "foreign", f"from {sender[:8]}…, owner is {self.owner[:8]}…"
                self._change_owner(sender, "took over" if self.owner else "first sample")
            self._last_admitted_s = now_s
        return None

    def check(self, _msg: object, sender: str, now_s: float) -> tuple[str, str] | None:
        """:meth:`admit` as a :data:`rollerctl.transport.Check` (the message is not read)."""
        return self.admit(sender, now_s)

    def on_token(self, sample: zenoh.Sample) -> None:
        """Liveliness callback for ``{p}/alive/{component}``: a DELETE releases the owner."""
        self.token_changed(Keys.component_of(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

    def token_changed(self, component: str, up: bool) -> None:
        """``component``'s token appeared (``up``) or went (the owner is released)."""
        with self._lock:
            if up:
                self._tokens_up.add(component)
                self._departed = ""
                return
            self._tokens_up.discard(component)
            if self.owner:
                self._departed = self.owner
                self._change_owner("", f"its {component} token went")

    def _change_owner(self, sender: str, why: str) -> None:
        first = not self.owner and self.owner_changes == 0  # a normal start: not a warning
        log.log(
            logging.INFO if first else logging.WARNING,
            "%s: owner of %s %s -> %s (%s)",
            self.receiver,
            self.what,
            self.owner[:8] or "none",
            sender[:8] or "none",
            why,
        )
        self.owner = sender
        if sender:
            self.owner_changes += 1
