"""Ideal outcomes of GVF predictions, computed offline, and the error measure against them.

(Re-exported by :mod:`app.learning.gvf`, where they were first defined.)
"""

from __future__ import annotations

import numpy as np

__all__ = ["ideal_outcome", "nrmse"]


def ideal_outcome(signal: np.ndarray, gamma: float) -> np.ndarray:
    """The ideal GVF prediction at each step of a recorded signal, computed offline.

    ``G_t = sum_{i>=1} gamma^{i-1} (1 - gamma) s_{t+i}``: the discounted future of
    ``s`` that a GVF with cumulant ``(1 - gamma) s_{t+1}`` should predict at step
    ``t`` (Sherstan et al. 2015, "ideal outcomes", Fig. 3b and 4). It is in the
    signal's units (a constant signal has itself as ideal outcome). Beyond the
    end of the recording the signal is taken to stay at its last value, so the
    last ``~1/(1-gamma)`` steps lean on that assumption.

    Computed by the backward recursion ``G_t = (1 - gamma) s_{t+1} + gamma G_{t+1}``.
    """
    s = np.asarray(signal, dtype=np.float64)
    if s.ndim != 1:
        raise ValueError("signal must be 1-D")
    if not 0.0 <= gamma < 1.0:
        raise ValueError(f"gamma must be in [0, 1), got {gamma!r}")
    out = np.empty_like(s)
    if s.size == 0:
        return out
    g = s[-1]
    c = 1.0 - gamma
    nxt = s[1:].tolist()
    res = [0.0] * s.size
    res[-1] = g
    for t in range(s.size - 2, -1, -1):
        g = c * nxt[t] + gamma * g
        res[t] = g
    out[:] = res
    return out


def nrmse(prediction: np.ndarray, ideal: np.ndarray) -> float:
    """RMSE of ``prediction`` against ``ideal``, divided by the range of ``ideal``."""
    p = np.asarray(prediction, dtype=np.float64)
    y = np.asarray(ideal, dtype=np.float64)
    span = float(np.ptp(y)) if y.size else 0.0
    if span == 0.0:
        span = 1.0
    return float(np.sqrt(np.mean((p - y) ** 2)) / span)
