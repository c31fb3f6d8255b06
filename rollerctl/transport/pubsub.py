"""Typed publish and subscribe: encode on put, decode, check and keep the latest on receive.

A subscriber callback never blocks the Zenoh thread: :class:`Latest` decodes into one
message type and keeps the latest valid sample with its local receive time
(``time.monotonic()``); anything that does not decode or pass its check is counted in a
:class:`rollerctl.messages.RejectCounter` under its reason and logged at a limited rate.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any, Generic, TypeVar

import msgspec
import zenoh

from rollerctl.exceptions import ValidationError
from rollerctl.messages import RejectCounter, decode, encode

__all__ = [
    "Check",
    "Latest",
    "LatestByKey",
    "MessagePublisher",
    "publish",
    "sender_of",
    "subscribe_latest",
]

log = logging.getLogger("rollerctl.transport")

M = TypeVar("M", bound=msgspec.Struct)
#: A receive-side check of a decoded message: ``check(msg, sender, receive_time_s)`` returns
#: None to keep it, or ``(reason, detail)`` to reject it (counted in the RejectCounter).
Check = Callable[[M, str, float], "tuple[str, str] | None"]


def publish(session: zenoh.Session, key: str, msg: msgspec.Struct) -> None:
    """Encode ``msg`` and put it on ``key`` (encoding ``application/json``)."""
    session.put(key, encode(msg), encoding=zenoh.Encoding.APPLICATION_JSON)


class MessagePublisher:
    """A declared publisher that sends typed messages."""

    def __init__(self, session: zenoh.Session, key: str, **options: Any) -> None:
        self.key = key
        self._publisher = session.declare_publisher(
            key, encoding=zenoh.Encoding.APPLICATION_JSON, **options
        )
        self._source_id = self._publisher.id
        self._sequence = 0

    def put(self, msg: msgspec.Struct) -> None:
        """Encode and send one message, with this publisher's source info (see sender_of)."""
        self._sequence += 1
        self._publisher.put(
            encode(msg), source_info=zenoh.SourceInfo(self._source_id, self._sequence)
        )

    @property
    def matching(self) -> bool:
        """Whether at least one subscriber currently matches this key."""
        status = self._publisher.matching_status
        return bool(getattr(status, "matching", status))

    def wait_matching(self, timeout_s: float, poll_s: float = 0.02) -> bool:
        """Wait until a subscriber matches; returns whether one did within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while not self.matching:
            if time.monotonic() >= deadline:
                return False
            time.sleep(poll_s)
        return True

    def undeclare(self) -> None:
        """Undeclare the publisher."""
        self._publisher.undeclare()


def sender_of(sample: zenoh.Sample) -> str:
    """Zenoh id of the session that published ``sample`` ("" when it carries no source info).

    :class:`MessagePublisher` attaches its source info (publisher id and sequence number) to
    every put; the sim and the bridge identify the owner of ``cmd/joints`` by it.
    """
    info = sample.source_info
    if info is None or info.source_id is None:
        return ""
    return str(info.source_id.zid)


def _decode_sample(
    sample: zenoh.Sample, msg_type: type[M], rejects: RejectCounter, source: str = ""
) -> tuple[str, M] | None:
    """``(key, message)`` of a PUT sample, or None (a DELETE, or a counted reject)."""
    if sample.kind != zenoh.SampleKind.PUT:
        return None
    key = str(sample.key_expr)
    try:
        return key, decode(msg_type, sample.payload.to_bytes())
    except ValidationError as error:
        rejects.reject_error(error, source or key)
    except Exception as error:  # decode() wraps its own; this is the last line of defence
        rejects.reject("decode_error", repr(error)[:200], source or key)
    return None


class Latest(Generic[M]):
    """Subscriber callback keeping the latest valid message of one type.

    Pass the instance as the handler of ``session.declare_subscriber``. The callback only
    decodes, applies the optional ``check`` (e.g. :class:`StampWindow`, the sim's and the
    bridge's :class:`rollerctl.command_gate.CommandGate`) and swaps a reference under a
    lock: it never blocks the Zenoh thread. Nothing in it can raise into Zenoh: every
    exception while decoding or checking is a counted reject (``decode_error``,
    ``check_error``).

    Attributes:
        received: Valid samples received so far.
        rejected: Invalid samples so far (also counted by reason in ``rejects``).
    """

    def __init__(
        self,
        msg_type: type[M],
        rejects: RejectCounter | None = None,
        source: str = "",
        check: Check[M] | None = None,
    ) -> None:
        self.msg_type = msg_type
        self.rejects = rejects if rejects is not None else RejectCounter()
        self.source = source
        self.check = check
        self.received = 0
        self.rejected = 0
        self._lock = threading.Lock()
        self._new = threading.Condition(self._lock)
        self._msg: M | None = None
        self._time_s = 0.0
        self._key = ""

    def __call__(self, sample: zenoh.Sample) -> None:
        """Zenoh callback: decode, keep if valid, count if not."""
        decoded = _decode_sample(sample, self.msg_type, self.rejects, self.source)
        if decoded is None:
            if sample.kind == zenoh.SampleKind.PUT:
                with self._lock:
                    self.rejected += 1
            return
        key, msg = decoded
        now = time.monotonic()
        if self.check is not None and self._refused(self.check, msg, sample, now, key):
            return
        with self._lock:
            self._msg, self._time_s, self._key = msg, now, key
            self.received += 1
            self._new.notify_all()

    def _refused(
        self, check: Check[M], msg: M, sample: zenoh.Sample, now_s: float, key: str
    ) -> bool:
        """Apply ``check``; a refusal (or a check that raises) is counted under its reason."""
        try:
            verdict = check(msg, sender_of(sample), now_s)
        except Exception as error:
            verdict = ("check_error", repr(error)[:200])
        if verdict is None:
            return False
        self.rejects.reject(verdict[0], verdict[1], self.source or key)
        with self._lock:
            self.rejected += 1
        return True

    def get(self) -> M | None:
        """The latest valid message, or None if none has arrived."""
        with self._lock:
            return self._msg

    def get_with_time(self) -> tuple[M | None, float]:
        """The latest message and its local receive time [s] (``time.monotonic()``)."""
        with self._lock:
            return self._msg, self._time_s

    def age_s(self, now_s: float | None = None) -> float:
        """Seconds since the latest valid message arrived (``inf`` if none)."""
        with self._lock:
            if self._msg is None:
                return float("inf")
            t = self._time_s
        return (time.monotonic() if now_s is None else now_s) - t

    def get_fresh(self, max_age_s: float, now_s: float | None = None) -> M | None:
        """The latest message if it arrived at most ``max_age_s`` ago, else None (stale)."""
        with self._lock:
            msg, t = self._msg, self._time_s
        if msg is None:
            return None
        now = time.monotonic() if now_s is None else now_s
        return msg if now - t <= max_age_s else None

    def wait(self, timeout_s: float, newer_than: int = 0) -> M | None:
        """Block (not in a Zenoh callback!) until ``received > newer_than``, or timeout.

        Args:
            timeout_s: Maximum wait [s].
            newer_than: Value of ``received`` to exceed; 0 waits for the first message.

        Returns:
            The latest message, or None on timeout.
        """
        with self._new:
            self._new.wait_for(lambda: self.received > newer_than, timeout=timeout_s)
            return self._msg if self.received > newer_than else None


class LatestByKey(Generic[M]):
    """Latest valid message per key expression (use with wildcard keys, e.g. statuses)."""

    def __init__(self, msg_type: type[M], rejects: RejectCounter | None = None) -> None:
        self.msg_type = msg_type
        self.rejects = rejects if rejects is not None else RejectCounter()
        self._lock = threading.Lock()
        self._latest: dict[str, tuple[M, float]] = {}

    def __call__(self, sample: zenoh.Sample) -> None:
        """Zenoh callback: decode, keep per key if valid, count if not."""
        decoded = _decode_sample(sample, self.msg_type, self.rejects)
        if decoded is None:
            return
        key, msg = decoded
        now = time.monotonic()
        with self._lock:
            self._latest[key] = (msg, now)

    def snapshot(self) -> dict[str, tuple[M, float]]:
        """Copy of ``{key: (message, receive time [s, monotonic])}``."""
        with self._lock:
            return dict(self._latest)


def subscribe_latest(
    session: zenoh.Session,
    key: str,
    msg_type: type[M],
    rejects: RejectCounter | None = None,
) -> tuple[Latest[M], zenoh.Subscriber]:
    """Declare a subscriber on ``key`` that keeps the latest valid ``msg_type``.

    Returns:
        The :class:`Latest` holder and the subscriber (keep it; undeclare it to stop).
    """
    latest = Latest(msg_type, rejects, source=key)
    return latest, session.declare_subscriber(key, latest)
