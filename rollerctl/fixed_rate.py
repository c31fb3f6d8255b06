"""A fixed-rate schedule for the services' loops: no drift, no burst after a stall.

``loop_rate_limiters.RateLimiter`` (pink's dependency) restarts its period from the moment
its sleep returns, so every sleep's overshoot (a median 106 µs on this machine under load)
adds to the period: asked for 500 Hz it ran at 388 Hz, this schedule at 499.9 Hz in the same
minute. It keeps absolute due times, and restarts them from now only after a stall longer
than a period, which it counts.
"""

from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["FixedRate"]


class FixedRate:
    """Ticks every ``period_s`` on ``clock``; :meth:`wait` blocks until the next one is due.

    Attributes:
        period_s: the period [s].
        late: ticks that started after their due time (the work before them overran).
        missed: ticks more than a period late; the schedule restarted from them.
    """

    def __init__(
        self,
        period_s: float,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], object] = time.sleep,
    ) -> None:
        """``sleep(seconds)``: how to wait (e.g. a stop event's ``wait``, to wake on stop)."""
        if not period_s > 0.0:
            raise ValueError(f"period_s must be positive, not {period_s!r}")
        self.period_s = period_s
        self.clock, self.sleep = clock, sleep
        self.late = 0
        self.missed = 0
        self._due_s = clock()

    def wait(self) -> float:
        """Sleep until the next tick is due; return the time it starts [s] (on ``clock``)."""
        now = self.clock()
        if now < self._due_s:
            self.sleep(self._due_s - now)
            now = self.clock()
        elif now > self._due_s:
            self.late += 1
            if now - self._due_s > self.period_s:
                self.missed += 1
                self._due_s = now  # no burst of ticks to catch up
        self._due_s += self.period_s
        return now
