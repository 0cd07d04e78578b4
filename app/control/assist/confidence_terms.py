"""Confidence in [0, 1] from the learned terms (Sherstan et al. 2015, sec. V-B).

Each term is 1 when the prediction can be trusted and falls towards 0 when not:

* return spread: ``c_sd = 1 / (1 + (sd / sd_scale)^2)``, ``sd`` the learned standard
  deviation of the return (:mod:`app.learning.variance`): the future from here is
  uncertain (a corner, a waypoint where the next leg may go either way);
* familiarity: ``c_n = 1 - exp(-nbar / n0)``, ``nbar`` the mean visit count of the
  state's tiles (:mod:`app.learning.visits`): 0 in a state never seen;
* recent accuracy: ``c_e = 1 / (1 + (err / err_scale)^2)``, ``err`` the recent RMS
  prediction error (:mod:`app.learning.surprise`).

A scale of 0 switches its term off (the term is 1). The confidence is the product:
any one reason to distrust is enough to fall back to TPC (Dragan & Srinivasa 2013:
arbitration follows the robot's confidence).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["spread_term", "familiarity_term", "error_term", "with_threshold"]


def spread_term(sd_rad: np.ndarray | float, sd_scale_rad: float) -> np.ndarray:
    sd = np.asarray(sd_rad, dtype=np.float64)
    if sd_scale_rad <= 0.0:
        return np.ones_like(sd)
    return 1.0 / (1.0 + (sd / sd_scale_rad) ** 2)


def familiarity_term(visit_count: float, n0: float) -> float:
    if n0 <= 0.0:
        return 1.0
    return 1.0 - math.exp(-max(visit_count, 0.0) / n0)


def error_term(err_rad: np.ndarray | float, err_scale_rad: float) -> np.ndarray:
    e = np.asarray(err_rad, dtype=np.float64)
    if err_scale_rad <= 0.0:
        return np.ones_like(e)
    return 1.0 / (1.0 + (e / err_scale_rad) ** 2)


def with_threshold(c: np.ndarray, threshold: float) -> np.ndarray:
    """Below ``threshold`` no assistance; above it the confidence rescaled to [0, 1]."""
    if threshold <= 0.0:
        return c
    return np.clip((c - threshold) / (1.0 - threshold), 0.0, 1.0)
