"""The control loop's thread: started and stopped by the loop, and what ended it.

:class:`LoopThread` runs ``body(stop)`` (the scheduler's loop until ``stop`` is set)
on a daemon thread. When the body raises, ``on_death()`` runs first (the loop tells
the arm to hold), the exception is kept in :attr:`LoopThread.error`, and it goes on
to :func:`threading.excepthook`, where ``serve``'s supervisor names the cause in one
line and stops the service (elsewhere Python prints the traceback as usual).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

__all__ = ["LoopThread"]

log = logging.getLogger(__name__)


class LoopThread:
    """One thread running ``body(stop_event)``; :meth:`start` again after :meth:`join`."""

    def __init__(self, body: Callable[[threading.Event], None], on_death: Callable[[], None],
                 name: str = "control-loop") -> None:
        self._body = body
        self._on_death = on_death
        self._name = name
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    @property
    def running(self) -> bool:
        """The thread is running (False before :meth:`start`, after :meth:`join`, or when it died)."""
        t = self._thread
        return t is not None and t.is_alive()

    @property
    def error(self) -> BaseException | None:
        """The exception that ended the thread, if one did (None while it runs or after a
        clean stop; kept after :meth:`join`)."""
        return self._error

    @property
    def alive(self) -> bool:
        """For a supervisor: the thread runs, was never started, or was asked to stop
        (False only when it ended on its own: it died)."""
        t = self._thread
        return t is None or t.ident is None or t.is_alive() or self._stop.is_set()

    @property
    def thread(self) -> threading.Thread | None:
        """The thread (None before :meth:`start` and after :meth:`join`)."""
        return self._thread

    def start(self) -> None:
        if self.running:
            return
        self._stop.clear()
        self._error = None
        self._thread = threading.Thread(target=self._main, name=self._name, daemon=True)
        self._thread.start()

    def request_stop(self) -> None:
        """Ask the body to stop at its next step boundary (without waiting)."""
        self._stop.set()

    def join(self, timeout_s: float = 5.0) -> None:
        """Ask the body to stop and wait for the thread (at most ``timeout_s``)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
            self._thread = None

    def _main(self) -> None:
        try:
            self._body(self._stop)
        except BaseException as e:  # kept for `error`; then on to threading.excepthook
            self._error = e
            try:
                self._on_death()
            except Exception:
                log.debug("the death callback of %s failed", self._name, exc_info=True)
            raise
