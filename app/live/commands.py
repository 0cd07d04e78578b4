"""Work sent to the loop thread: functions run between two steps, results in Futures.

Other threads (API handlers, dashboard callbacks) never touch the session; they
:meth:`CommandQueue.submit` a function, and the loop runs every queued function
(:meth:`CommandQueue.run_pending`) before its next step. A settings change made
this way lands at a step boundary, atomically.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

__all__ = ["CommandQueue"]


class CommandQueue:
    """A thread-safe FIFO of ``(function, Future)`` pairs."""

    def __init__(self) -> None:
        self._items: deque[tuple[Callable[[], Any], Future[Any]]] = deque()
        self._lock = threading.Lock()

    def submit(self, fn: Callable[[], Any]) -> Future[Any]:
        """Queue ``fn``; its result (or exception) arrives in the returned Future."""
        fut: Future[Any] = Future()
        with self._lock:
            self._items.append((fn, fut))
        return fut

    def run_pending(self) -> None:
        """Run everything queued, in order, on the calling thread."""
        while True:
            with self._lock:
                if not self._items:
                    return
                fn, fut = self._items.popleft()
            if fut.set_running_or_notify_cancel():
                try:
                    fut.set_result(fn())
                except BaseException as e:  # delivered to the caller
                    fut.set_exception(e)
