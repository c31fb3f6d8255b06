"""systemd integration of the services: ``READY=1`` once, ``WATCHDOG=1`` from the loop.

The units in ``deploy/systemd`` are ``Type=notify`` with ``WatchdogSec``: a service that
stops looping is restarted. Outside systemd (no ``NOTIFY_SOCKET``) every call is a no-op.
"""

from __future__ import annotations

import math

import sdnotify

__all__ = ["WATCHDOG_PERIOD_S", "SystemdNotifier"]

WATCHDOG_PERIOD_S = 0.1  # [s] WATCHDOG=1 at most this often (WatchdogSec is in seconds)


class SystemdNotifier:
    """Rate-limited, non-blocking sd_notify for a service loop."""

    def __init__(self, period_s: float = WATCHDOG_PERIOD_S) -> None:
        self._notifier = sdnotify.SystemdNotifier()
        if self._notifier.socket is not None:  # a slow reader must never block the loop
            self._notifier.socket.setblocking(False)
        self.period_s = period_s
        self._last_s = -math.inf

    def ready(self) -> None:
        """Tell systemd the service is up."""
        self._notifier.notify("READY=1")

    def kick(self, now_s: float) -> None:
        """Feed the watchdog (at most once per period); call it from the loop."""
        if now_s - self._last_s >= self.period_s:
            self._notifier.notify("WATCHDOG=1")
            self._last_s = now_s

    def stopping(self) -> None:
        """Tell systemd the service is shutting down."""
        self._notifier.notify("STOPPING=1")
