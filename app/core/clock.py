"""Clocks: the one place time comes from, so headless and live runs share code.

A :class:`SimClock` is advanced by the caller (headless experiments run as fast
as the CPU allows and stay deterministic); a :class:`RealClock` reads the
monotonic clock (the live service).
"""

from __future__ import annotations

import time
from typing import Protocol

__all__ = ["Clock", "SimClock", "RealClock"]


class Clock(Protocol):
    def now(self) -> float:
        """Seconds since an arbitrary fixed origin."""
        ...


class SimClock:
    """A clock that moves only when told to."""

    def __init__(self, t0_s: float = 0.0) -> None:
        self._t = float(t0_s)

    def now(self) -> float:
        return self._t

    def advance(self, dt_s: float) -> None:
        if dt_s < 0:
            raise ValueError("time cannot go backwards")
        self._t += dt_s

    def set(self, t_s: float) -> None:
        if t_s < self._t:
            raise ValueError("time cannot go backwards")
        self._t = float(t_s)


class RealClock:
    """``time.monotonic`` relative to construction."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0
