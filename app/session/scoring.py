"""The angles a task is scored on: what the arm did, not what its sensor said.

Waypoints reached and held, barriers touched and walls hit are facts about the
arm (the paper counted the rod touching the wall), so they are judged on the
arm's true position where the backend knows it: the simulator puts the angles
before sensor noise in :attr:`ArmReading.true_angles_rad`. A real arm knows only
its reading, so it is scored on the reading filtered by a running median over
the last ``window`` readings (5 at 30 Hz: 0.17 s, a lag of 2 samples): a one-
or two-sample spike or a tick of quantisation flicker on a wall line is not a
contact, a real excursion still is (it lasts far longer than 2 samples). The
controller and the learner still get the raw reading: only the scoring is
filtered.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from app.arms.base import ArmReading

__all__ = ["ScoringAngles"]


class ScoringAngles:
    """Per step: the task joints' angles to score (module docstring)."""

    def __init__(self, used: slice | np.ndarray, window: int = 5) -> None:
        if window < 1:
            raise ValueError("window must be >= 1")
        self.used = used
        self.window = int(window)
        self._recent: deque[list[float]] = deque(maxlen=self.window)
        self.last: np.ndarray | None = None
        """The angles scored at the last step (None before the first)."""

    def __call__(self, reading: ArmReading, q_rad: np.ndarray) -> np.ndarray:
        """The scored angles for this step: the truth, else the median-filtered reading."""
        truth = reading.true_angles_rad
        if truth is not None:
            self.last = out = truth[self.used]
            return out
        recent = self._recent
        recent.append(q_rad.tolist())
        if len(recent) == 1:
            self.last = q_rad
            return q_rad
        cols = zip(*recent, strict=True)
        self.last = out = np.array([_median(list(c)) for c in cols])
        return out

    def reset(self) -> None:
        """Forget the filter's history (after a gap in the readings)."""
        self._recent.clear()


def _median(xs: list[float]) -> float:
    xs.sort()
    n = len(xs)
    m = n // 2
    return xs[m] if n % 2 else 0.5 * (xs[m - 1] + xs[m])
