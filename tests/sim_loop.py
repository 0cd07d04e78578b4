"""Stepping a :class:`ControlLoop` on a simulated clock from a test (no loop thread).

The loop is built with a :class:`SimClock` and a sleep that advances it; :class:`Stepper`
runs the loop's own scheduler for a given number of ticks. Time on the loop's clock
passes only when the test says so, so deadman timeouts, holds and step counts are exact
and nothing waits on a real 30 Hz thread. Requests that send work to the loop
(``loop.call``) run it at once, between two of the test's steps, as the loop thread
would between two of its own. Used by ``tests/api`` and ``tests/security``.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from app.core.clock import SimClock
from app.live.loop import ControlLoop, LoopConfig


def sim_loop(config: LoopConfig | None = None) -> tuple[ControlLoop, SimClock]:
    """A loop on a fresh simulated clock (not started: step it with :class:`Stepper`)."""
    clock = SimClock()
    return ControlLoop(config, clock=clock, sleep=clock.advance), clock


class Stepper:
    """Runs the loop's scheduler on its simulated clock for a given number of ticks."""

    def __init__(self, loop: ControlLoop, clock: SimClock) -> None:
        self.loop = loop
        self.clock = clock

    @property
    def dt_s(self) -> float:
        return 1.0 / self.loop.session.control.rate_hz

    def __call__(self, n: int = 1) -> None:
        """``n`` ticks, one period apart (then the clock is at the next deadline)."""
        if n <= 0:
            return
        stop = threading.Event()
        done = [0]

        def tick(hold: bool) -> None:
            self.loop.tick(hold=hold)
            done[0] += 1
            if done[0] >= n:
                stop.set()

        self.loop.scheduler.run(tick, stop)
        self.clock.advance(self.dt_s)  # the ticks took no simulated time: on to the next deadline

    def seconds(self, s: float) -> None:
        """Ticks for ``s`` seconds of the loop's clock."""
        self(round(s / self.dt_s))

    def until(self, predicate: Callable[[], Any], max_s: float = 10.0) -> Any:
        """Step one tick at a time until ``predicate()`` is truthy (checked before each
        tick); fail after ``max_s`` seconds of the loop's clock."""
        for _ in range(round(max_s / self.dt_s) + 1):
            v = predicate()
            if v:
                return v
            self(1)
        raise AssertionError(f"condition not met within {max_s} s of loop time")
