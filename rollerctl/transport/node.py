"""A service process: its session, liveliness token, status publication and signals."""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Callable, Iterable
from types import FrameType
from typing import Any

import zenoh

from rollerctl.exceptions import RollerctlError
from rollerctl.messages import STAMP_WINDOWS, RejectCounter, Status
from rollerctl.transport.config import SessionConfig, open_session
from rollerctl.transport.keys import DEFAULT_PREFIX, Keys
from rollerctl.transport.liveliness import wait_alive
from rollerctl.transport.pubsub import Check, Latest, M, MessagePublisher

__all__ = ["STATUS_PERIOD_S", "Node", "StatusProvider"]

log = logging.getLogger("rollerctl.transport")

STATUS_PERIOD_S = 0.5  # [s] status publication period (~2 Hz)


StatusProvider = Callable[[], Status]


class Node:
    """A service process on Zenoh: session, liveliness, status, signals, orderly close.

    On ``__enter__``: opens the session, declares the liveliness token
    ``{p}/alive/{component}``, starts the status thread (``{p}/status/{component}`` every
    ``status_period_s``, from ``status_provider()`` or a plain ``ok``; the node's reject
    counts are merged into the counters as ``rejected_<reason>``), and, from the main
    thread, installs SIGTERM/SIGINT handlers that set :attr:`stop` (a second signal
    raises ``KeyboardInterrupt``). On ``__exit__``: stops the status thread, publishes a
    last status (``detail="stopped"``), undeclares subscribers, publishers and the token,
    closes the session and restores the signal handlers.

    Attributes:
        component: Component name (``controller``, ``sim``, ``bridge``, ...).
        keys: The :class:`Keys` of the prefix.
        session: The open session (inside the ``with`` block).
        stop: Set when the process should exit.
        rejects: The node's :class:`RejectCounter`, shared by :meth:`latest`.
    """

    def __init__(
        self,
        component: str,
        config: SessionConfig,
        prefix: str = DEFAULT_PREFIX,
        status_provider: StatusProvider | None = None,
        status_period_s: float = STATUS_PERIOD_S,
        install_signal_handlers: bool = True,
    ) -> None:
        Status(component=component, state="ok")  # validates the name
        self.component = component
        self.keys = Keys(prefix)
        self.config = config
        self.status_provider = status_provider
        self.status_period_s = status_period_s
        self.stop = threading.Event()
        self.rejects = RejectCounter(logging.getLogger(f"rollerctl.{component}.rejects"))
        self.session: zenoh.Session | None = None
        self._install_signals = install_signal_handlers
        self._token: zenoh.LivelinessToken | None = None
        self._declared: list[Any] = []
        self._status_pub: MessagePublisher | None = None
        self._status_thread: threading.Thread | None = None
        self._previous_handlers: dict[int, Any] = {}

    # -- lifecycle

    def __enter__(self) -> Node:
        self.session = open_session(self.config)
        try:
            self._token = self.session.liveliness().declare_token(self.keys.alive(self.component))
            self._status_pub = MessagePublisher(self.session, self.keys.status(self.component))
            if self._install_signals and threading.current_thread() is threading.main_thread():
                for signum in (signal.SIGTERM, signal.SIGINT):
                    self._previous_handlers[signum] = signal.signal(signum, self._on_signal)
            self._status_thread = threading.Thread(
                target=self._status_loop, name=f"{self.component}-status", daemon=True
            )
            self._status_thread.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the status thread, undeclare everything, close the session (idempotent)."""
        self.stop.set()
        if self._status_thread is not None:
            self._status_thread.join(timeout=2.0)
            self._status_thread = None
            self._publish_status(final=True)
        for entity in reversed(self._declared):
            _quietly(entity.undeclare)
        self._declared.clear()
        if self._status_pub is not None:
            _quietly(self._status_pub.undeclare)
            self._status_pub = None
        if self._token is not None:
            _quietly(self._token.undeclare)
            self._token = None
        if self.session is not None:
            _quietly(self.session.close)
            self.session = None
        for signum, handler in self._previous_handlers.items():
            signal.signal(signum, handler)
        self._previous_handlers.clear()

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        if self.stop.is_set():
            raise KeyboardInterrupt
        log.info("%s: signal %d, stopping", self.component, signum)
        self.stop.set()

    def request_stop(self) -> None:
        """Ask the node's loops to exit (same as SIGTERM)."""
        self.stop.set()

    # -- helpers

    def _session(self) -> zenoh.Session:
        if self.session is None:
            raise RollerctlError(f"node {self.component!r} is not open (use `with Node(...)`)")
        return self.session

    def publisher(self, key: str, **options: Any) -> MessagePublisher:
        """Declare a typed publisher, undeclared when the node closes."""
        pub = MessagePublisher(self._session(), key, **options)
        self._declared.append(pub)
        return pub

    def latest(self, key: str, msg_type: type[M], check: Check[M] | None = None) -> Latest[M]:
        """Subscribe to ``key``, keeping the latest valid ``msg_type`` (rejects counted).

        ``check`` defaults to :data:`rollerctl.messages.STAMP_WINDOWS` for the type (a
        :class:`Twist` outside its stamp window is rejected as ``stale``/``future``).
        """
        if check is None:
            check = STAMP_WINDOWS.get(msg_type)
        latest = Latest(msg_type, self.rejects, source=key, check=check)
        self._declared.append(self._session().declare_subscriber(key, latest))
        return latest

    def watch_alive(
        self, component: str, callback: Callable[[zenoh.Sample], None]
    ) -> zenoh.Subscriber:
        """Liveliness subscriber on ``{p}/alive/{component}`` (history: a token up now is seen)."""
        sub = (
            self._session()
            .liveliness()
            .declare_subscriber(self.keys.alive(component), callback, history=True)
        )
        self._declared.append(sub)
        return sub

    def subscribe(self, key: str, callback: Callable[[zenoh.Sample], None]) -> zenoh.Subscriber:
        """Declare a raw subscriber (the callback must not block)."""
        sub = self._session().declare_subscriber(key, callback)
        self._declared.append(sub)
        return sub

    def wait_alive(self, components: Iterable[str], timeout_s: float) -> None:
        """:func:`wait_alive` on this node's session and prefix (raises NotAliveError)."""
        wait_alive(self._session(), self.keys, components, timeout_s)

    def status_message(
        self, state: str = "ok", detail: str = "", counters: dict[str, float] | None = None
    ) -> Status:
        """A :class:`Status` of this component, stamped now (for status providers)."""
        return Status(
            component=self.component, state=state, detail=detail, counters=dict(counters or {})
        )

    # -- status

    def _current_status(self) -> Status:
        if self.status_provider is None:
            status = self.status_message()
        else:
            try:
                status = self.status_provider()
            except Exception as error:
                status = self.status_message("fault", f"status provider failed: {error!r}")
        for reason, count in self.rejects.counts().items():
            status.counters.setdefault(f"rejected_{reason}", count)
        return status

    def _publish_status(self, final: bool = False) -> None:
        if self._status_pub is None:
            return
        status = self._current_status()
        if final:
            status.detail = "stopped" if not status.detail else f"stopped; {status.detail}"
        try:
            self._status_pub.put(status)
        except Exception as error:
            log.warning("%s: status publish failed: %r", self.component, error)

    def _status_loop(self) -> None:
        while True:
            self._publish_status()
            if self.stop.wait(self.status_period_s):
                return


def _quietly(action: Callable[[], object]) -> None:
    try:
        action()
    except Exception as error:
        log.debug("ignored while closing: %r", error)
