"""How late the arm follows the user's commands, learned as a person learns it.

A person who starts a movement sees the arm begin to move a moment later. On a
laggy arm (a servo bus, a controller loop: the ``mx`` arm profile's 40 ms) that
moment is longer, and the arm also runs on after they stop: a user who stops
when they believe the arm is at the wall's margin overshoots by
``speed * u * lag``, a few mrad, the width of the margin. People using such a
device learn its lag and fold it into their control: they lead their stops and
close the error more gently (McRuer's crossover model: the operator adapts gain
and lead to the delay of the whole loop, not only their own).

:class:`ArmLagLearner` learns that lag from what the user can observe, the arm
they see and the commands they gave, nothing else. At each *onset* (a deliberate
signal on a joint after at least ``rest_s`` with no signal on any joint) it notes
the command's time ``t0``; the first seen sample (by the time it shows the arm
at) in which that joint has moved gives the onset's lag
``round((t_seen - t0) / dt)`` ticks. An onset with no motion within
``max_lag_s`` (a joint at its limit) teaches nothing. The lag of the arm is the
median of the last ``window`` onsets' lags minus the lag of a responsive arm
through the loop, ``base_ticks`` (one tick for the command to act, one for it to
be read: what the user's forward model and gain were calibrated on), never
below zero; before ``min_onsets`` onsets it is zero. On the ``ideal`` arm it is
exactly zero, so the user there is unchanged bit for bit.

The user extrapolates their own commands over this lag too (the efference copy
covers the commands the arm has not shown yet) and sets their closing time on
their delay plus this lag (:mod:`app.inputs.user.motor`).
"""

from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["ArmLagLearner"]


class ArmLagLearner:
    """Learns the arm's lag (beyond a responsive arm's) from movement onsets (module docstring)."""

    __slots__ = ("dt_s", "rest_s", "max_lag_s", "base_ticks", "min_onsets", "lag_s", "_lags", "_last_active_s",
                 "waiting_since_s", "_pending_j", "_ref")

    def __init__(self, dt_s: float, *, rest_s: float = 0.2, max_lag_s: float = 0.5, base_ticks: int = 2,
                 window: int = 9, min_onsets: int = 3) -> None:
        self.dt_s = dt_s
        self.rest_s = rest_s
        self.max_lag_s = max_lag_s
        self.base_ticks = base_ticks
        self.min_onsets = min_onsets
        self.lag_s = 0.0
        """The learned lag of the arm beyond a responsive arm's (s; a whole number of ticks)."""
        self._lags: deque[int] = deque(maxlen=window)
        self._last_active_s = -1e9
        self.waiting_since_s = -1.0
        """The time of the onset waiting to be seen (< 0: none; nothing to observe)."""
        self._pending_j = 0
        self._ref: float | None = None

    @property
    def onsets(self) -> int:
        """How many onsets the estimate rests on (at most ``window``)."""
        return len(self._lags)

    def command(self, t_s: float, joint: int, u: float, deliberate: bool) -> None:
        """The signal the user gave at ``t_s`` on ``joint`` (``deliberate``: a movement
        they meant, not a slip)."""
        if u == 0.0:
            return
        if deliberate and self.waiting_since_s < 0.0 and t_s - self._last_active_s >= self.rest_s - 1e-9:
            self.waiting_since_s = t_s
            self._pending_j = joint
            self._ref = None
        self._last_active_s = t_s

    def observe(self, seen_t_s: float, angles_rad: np.ndarray) -> None:
        """The sample the user sees now, showing the arm at ``seen_t_s``."""
        t0 = self.waiting_since_s
        if t0 < 0.0:
            return
        q = float(angles_rad[self._pending_j])
        if seen_t_s <= t0 + 1e-9:
            self._ref = q  # the arm as it was when the command was given
            return
        if self._ref is None:
            self.waiting_since_s = -1.0  # the user saw nothing from before the onset: no measurement
            return
        if q != self._ref:
            self.waiting_since_s = -1.0
            self._lags.append(round((seen_t_s - t0) / self.dt_s))
            if len(self._lags) >= self.min_onsets:
                ticks = sorted(self._lags)[len(self._lags) // 2] - self.base_ticks
                self.lag_s = ticks * self.dt_s if ticks > 0 else 0.0
        elif seen_t_s - t0 > self.max_lag_s:
            self.waiting_since_s = -1.0
