"""Waiting in tests for something that runs in real time: poll a condition, never sleep a guess.

A test whose subject runs on the real clock (a device emulator, a backend's reader thread,
a ``serve`` process, the dashboard's update thread, a browser) waits for what it needs with
:func:`wait_until` (fails with a message that says what did not happen) or :func:`poll_until`
(returns whether it happened, for ``assert poll_until(...), details``). It returns as soon as
the condition holds, so a quiet machine is fast and a loaded one only slower, not flaky.

A loop a test could step itself does not belong here: it runs on a simulated clock
(``tests/sim_loop.py``). What remains of ``time.sleep`` in the tests is real time that is
the behaviour under test (an emulator's speed, a stale-reading timeout, a client's own send
rate, "nothing moves for 0.2 s"), each commented as such.
"""

from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["poll_until", "wait_until"]


def poll_until(predicate: Callable[[], object], timeout_s: float, every_s: float = 0.01) -> bool:
    """Whether ``predicate()`` became true within ``timeout_s`` (checked every ``every_s``,
    and once more at the deadline)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(every_s)
    return bool(predicate())


def wait_until(predicate: Callable[[], object], timeout_s: float, what: str | Callable[[], str] = "",
               every_s: float = 0.01) -> None:
    """Return once ``predicate()`` is true; AssertionError after ``timeout_s`` naming ``what``
    (a text, or a function giving one, called only on failure: the state worth seeing)."""
    if not poll_until(predicate, timeout_s, every_s):
        detail = what() if callable(what) else what
        raise AssertionError(f"not within {timeout_s:g} s: {detail or getattr(predicate, '__name__', 'condition')}")
