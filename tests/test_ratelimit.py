"""Rate-limited logging: one record per key per interval, suppressed ones counted."""

from __future__ import annotations

import logging

import pytest

from rollerctl.ratelimit import RateLimitedLog


def test_burst_logs_once_per_key_and_reports_suppressed(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """A burst emits one line per key; after the interval, the count of suppressed shows."""
    limited = RateLimitedLog(logging.getLogger("test.rl"), interval_s=3600.0)
    with caplog.at_level(logging.INFO, logger="test.rl"):
        emitted = [limited.warning("overrun", "tick %d", i) for i in range(100)]
        assert limited.info("stale", "stale twist")
        limited.interval_s = 0.0  # the interval has elapsed
        assert limited.warning("overrun", "tick %d", 100)
    assert emitted.count(True) == 1
    messages = [r.getMessage() for r in caplog.records]
    assert messages == ["tick 0", "stale twist", "tick 100 (+99 similar suppressed)"]
