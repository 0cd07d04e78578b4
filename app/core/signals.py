"""Types shared by the learning and control layers (neither imports the other).

:class:`AssistSignals` is what the assistance learner (:mod:`app.learning.assist_learner`)
hands the assistance strategies (:mod:`app.control.assist`) at each step.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["AssistSignals"]


class AssistSignals(NamedTuple):
    """The learned inputs of an assistance strategy at one step."""

    horizons_steps: tuple[int, ...]
    prediction_rad: np.ndarray
    """Bank predictions, shape ``(n_joints, n_horizons)``."""
    return_sd_rad: np.ndarray
    """Standard deviation of each bank GVF's return, ``sqrt(J)``, same shape."""
    recent_error_rad: np.ndarray
    """Recent RMS prediction error of each bank GVF, same shape."""
    visit_count: float
    """Mean visit count of the state's tiles (the finer counting coder)."""
    rest_rad: np.ndarray | None = None
    """Where each joint will next come to rest (:mod:`app.learning.rest`; None: not learned)."""
    rest_sd_rad: np.ndarray | None = None
    """Spread of that prediction per joint."""
    rest_direct: float = 0.0
    """Chance that the user gets to that rest with few toggles (a direct stretch, not a staircase)."""
    rest_count: float = 0.0
    """How often the rest predictor has learned from states like this one (mean tile count)."""
    arm: int = -1
    """The ingredient the learned arbiter chose for this stretch (:mod:`app.learning.arbiter`; -1: none)."""
