"""Absolute-deadline scheduling of the control loop, and its timing statistics.

Tick ``n`` is due at ``t0 + n * period``. A tick that starts late runs at once and
the next deadline stays on the grid; a tick that runs past the next deadline skips
the deadlines it missed instead of running them in a burst to catch up (a burst
would send the arm several commands computed from nearly the same reading).
:func:`next_deadline` is that rule as a pure function; :class:`Scheduler` runs it
on a clock with a sleep function (both injected, so tests drive it with a fake
clock and no thread).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from app.core.clock import Clock

__all__ = ["next_deadline", "LoopTiming", "TickStats", "Scheduler"]


def next_deadline(now_s: float, period_s: float, last_s: float) -> tuple[float, int]:
    """The deadline after ``last_s`` on the grid of step ``period_s``, given that it is ``now_s``.

    Normally ``last_s + period_s``. When ``now_s`` is already past that (the tick that
    was due at ``last_s`` overran), the missed deadlines are skipped: the result is the
    first grid point at or after ``now_s``, ``last_s + (1 + m) * period_s`` with
    ``m = ceil((now_s - last_s - period_s) / period_s)``. Returns ``(deadline_s, m)``.
    """
    nxt = last_s + period_s
    if now_s > nxt:
        missed = math.ceil((now_s - nxt) / period_s)
        return nxt + missed * period_s, missed
    return nxt, 0


@dataclass(frozen=True)
class LoopTiming:
    rate_hz: float
    ticks: int
    period_mean_ms: float
    period_std_ms: float
    lateness_mean_ms: float
    lateness_p99_ms: float
    lateness_max_ms: float
    overruns: int
    """Deadlines skipped because a tick ran past the next one."""
    step_cost_mean_ms: float
    step_cost_p99_ms: float
    window: int
    """How many recent ticks the statistics cover."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class TickStats:
    """Periods, lateness and cost of the last ``window`` ticks, and counters."""

    def __init__(self, window: int = 3000) -> None:
        self.periods_s: deque[float] = deque(maxlen=window)
        self.lateness_s: deque[float] = deque(maxlen=window)
        self.costs_s: deque[float] = deque(maxlen=window)
        self.ticks = 0
        self.overruns = 0
        self._last_tick_s: float | None = None
        self._cached: LoopTiming | None = None
        self._cached_at = 0

    def started(self, now_s: float, late_s: float) -> None:
        """A tick starts at ``now_s``, ``late_s`` after its deadline."""
        self.ticks += 1
        if self._last_tick_s is not None:
            self.periods_s.append(now_s - self._last_tick_s)
        self._last_tick_s = now_s
        self.lateness_s.append(max(0.0, late_s))

    def timing(self, rate_hz: float) -> LoopTiming:
        """Statistics over the window (milliseconds)."""
        per = np.array(self.periods_s) * 1e3 if self.periods_s else np.zeros(1)
        late = np.array(self.lateness_s) * 1e3 if self.lateness_s else np.zeros(1)
        cost = np.array(self.costs_s) * 1e3 if self.costs_s else np.zeros(1)
        return LoopTiming(
            rate_hz=rate_hz, ticks=self.ticks,
            period_mean_ms=float(per.mean()), period_std_ms=float(per.std()),
            lateness_mean_ms=float(late.mean()), lateness_p99_ms=float(np.percentile(late, 99)),
            lateness_max_ms=float(late.max()), overruns=self.overruns,
            step_cost_mean_ms=float(cost.mean()), step_cost_p99_ms=float(np.percentile(cost, 99)),
            window=len(self.periods_s),
        )

    def timing_cached(self, rate_hz: float) -> LoopTiming:
        """:meth:`timing`, refreshed every 10 ticks (percentiles over 3000 ticks cost ~0.2 ms)."""
        if self._cached is None or self.ticks - self._cached_at >= 10:
            self._cached = self.timing(rate_hz)
            self._cached_at = self.ticks
        return self._cached


class Scheduler:
    """Runs ``tick(hold)`` on the deadline grid until ``stop`` is set.

    ``period_s()`` is read after every tick, so a rate change applies from the next
    deadline. After ``overrun_hold_ticks`` overrunning ticks in a row, ticks are run
    with ``hold=True`` (the arm holds: commands computed that late are not trusted)
    and ``on_hold(now_s, n)`` is called once, until a tick is on time again.
    """

    def __init__(self, clock: Clock, sleep: Callable[[float], None], period_s: Callable[[], float], *,
                 overrun_hold_ticks: int = 5, on_hold: Callable[[float, int], None] | None = None) -> None:
        self.clock = clock
        self.sleep = sleep
        self.period_s = period_s
        self.overrun_hold_ticks = overrun_hold_ticks
        self.on_hold = on_hold
        self.stats = TickStats()
        self.late_run = 0
        """Consecutive ticks that overran the next deadline."""

    def run(self, tick: Callable[[bool], Any], stop: threading.Event) -> None:
        clock, stats = self.clock, self.stats
        deadline = clock.now()
        while not stop.is_set():
            now = clock.now()
            if now < deadline:
                self.sleep(deadline - now)
                now = clock.now()
            stats.started(now, now - deadline)
            t0 = time.perf_counter()
            tick(self.late_run >= self.overrun_hold_ticks)
            stats.costs_s.append(time.perf_counter() - t0)
            after = clock.now()
            deadline, missed = next_deadline(after, self.period_s(), deadline)
            if missed:
                stats.overruns += missed
                self.late_run += 1
                if self.late_run == self.overrun_hold_ticks and self.on_hold is not None:
                    self.on_hold(after, self.late_run)
            else:
                self.late_run = 0
