"""Rate-limited logging for fast loops (one line per key per interval, with a count).

Public API:

- :class:`RateLimitedLog`: ``log(key, level, msg, *args)`` emits at most one record per
  ``key`` per ``interval_s``; the next emitted record says how many were suppressed.
  Thread-safe. Use one per loop, e.g. for "tick overran" or "stale command" warnings.

Example::

    slow = RateLimitedLog(logging.getLogger("rollerctl.controller"), interval_s=1.0)
    if tick_s > dt:
        slow.warning("overrun", "tick took %.1f ms > %.1f ms", 1e3 * tick_s, 1e3 * dt)
"""

from __future__ import annotations

import logging
import threading
import time

__all__ = ["RateLimitedLog"]


class RateLimitedLog:
    """Log at most one line per key per ``interval_s``, counting the suppressed ones."""

    def __init__(self, logger: logging.Logger, interval_s: float = 1.0) -> None:
        self.logger = logger
        self.interval_s = interval_s
        self._lock = threading.Lock()
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def log(self, key: str, level: int, msg: str, *args: object) -> bool:
        """Log ``msg % args`` unless ``key`` was logged less than ``interval_s`` ago.

        Args:
            key: What is being rate limited (one budget per key).
            level: Logging level, e.g. ``logging.WARNING``.
            msg: Format string (``%``-style, like :mod:`logging`).
            args: Format arguments.

        Returns:
            Whether a record was emitted.
        """
        now = time.monotonic()
        with self._lock:
            last = self._last.get(key)
            if last is not None and now - last < self.interval_s:
                self._suppressed[key] = self._suppressed.get(key, 0) + 1
                return False
            self._last[key] = now
            suppressed = self._suppressed.pop(key, 0)
        if suppressed:
            msg = f"{msg} (+{suppressed} similar suppressed)"
        self.logger.log(level, msg, *args)
        return True

    def warning(self, key: str, msg: str, *args: object) -> bool:
        """:meth:`log` at WARNING level."""
        return self.log(key, logging.WARNING, msg, *args)

    def info(self, key: str, msg: str, *args: object) -> bool:
        """:meth:`log` at INFO level."""
        return self.log(key, logging.INFO, msg, *args)

    def error(self, key: str, msg: str, *args: object) -> bool:
        """:meth:`log` at ERROR level."""
        return self.log(key, logging.ERROR, msg, *args)
