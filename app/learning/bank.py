"""A bank of joint-angle GVFs at several horizons sharing one feature vector.

Multi-timescale nexting (Modayil, White & Sutton 2014; Sherstan et al. 2015, sec. V-A):
for every controlled joint ``j`` and every horizon ``h`` (in steps) one GVF with

    gamma_h = 1 - 1 / h,      c_{t+1} = (1 - gamma_h) theta_{j, t+1},

so its return ``G_t = sum_{i>=1} gamma_h^{i-1} c_{t+i}`` is an exponentially weighted
average of the joint's future angles about ``h`` steps ahead. All ``n_joints x
n_horizons`` GVFs are columns of one :class:`~app.learning.gvf.TrueOnlineTD`
(eqs. 2-4 of the paper), learned from the same binary features as the session's own
GVFs; column ``j * n_horizons + i`` is joint ``j`` at horizon ``horizons[i]``.

Only the learner's public interface is used (constructor, ``update``, ``predict``,
``delta``, ``state_dict``/``load_state_dict``), so its internals may change freely.
"""

from __future__ import annotations

import numpy as np

from app.learning.gvf import TrueOnlineTD, gamma_for_horizon

__all__ = ["GVFBank", "DEFAULT_HORIZONS_STEPS"]

DEFAULT_HORIZONS_STEPS: tuple[int, ...] = (5, 10, 20, 40, 80, 120)
"""From 1/6 s to 4 s at 30 Hz: the paper's 20 steps and its 120-step (4 s) example."""


class GVFBank:
    """``n_joints x n_horizons`` angle predictions learned together.

    Args:
        n_features: length of the shared binary feature vector.
        lo_rad: each joint's lowest angle; the weights start at ``lo / n_active``
            (the paper's initialisation: every prediction starts at the minimum angle).
        horizons_steps: the horizons ``h`` (>= 1 step), ascending.
        alpha: step size per step (already divided by the number of active features).
        lam: trace decay lambda.
        n_active: active features per step (for the initial weights).
    """

    def __init__(self, n_features: int, lo_rad: np.ndarray, horizons_steps: tuple[int, ...],
                 alpha: float, lam: float, n_active: int) -> None:
        h = tuple(int(x) for x in horizons_steps)
        if not h or any(x < 1 for x in h) or list(h) != sorted(set(h)):
            raise ValueError(f"horizons must be distinct, ascending and >= 1 step, got {horizons_steps!r}")
        self.horizons_steps = h
        self.lo_rad = np.asarray(lo_rad, dtype=np.float64).copy()
        self.n_joints = int(self.lo_rad.size)
        self.n_horizons = len(h)
        g = np.array([gamma_for_horizon(x) for x in h])
        self.gamma = np.tile(g, self.n_joints)
        """Discount of each column (joint-major)."""
        self._one_minus_gamma = 1.0 - self.gamma
        w0 = np.tile(np.repeat(self.lo_rad / n_active, self.n_horizons), (n_features, 1))
        self.td = TrueOnlineTD(n_features, self.n_joints * self.n_horizons, alpha, lam, self.gamma, w0)
        self.predictions = np.repeat(self.lo_rad, self.n_horizons).reshape(self.n_joints, self.n_horizons)
        """The latest predictions, shape ``(n_joints, n_horizons)``."""

    @property
    def shape(self) -> tuple[int, int]:
        return (self.n_joints, self.n_horizons)

    def cumulant(self, angles_rad: np.ndarray) -> np.ndarray:
        """``(1 - gamma) theta`` for every column."""
        return self._one_minus_gamma * np.repeat(np.asarray(angles_rad, dtype=np.float64), self.n_horizons)

    def update(self, active: np.ndarray, angles_next_rad: np.ndarray, active_next: np.ndarray) -> np.ndarray:
        """Learn ``phi_t -> phi_{t+1}`` with the angles at ``t+1``; the new predictions."""
        p = self.td.update(active, self.cumulant(angles_next_rad), active_next, assume_unique=True)
        self.predictions = p.reshape(self.shape)
        return self.predictions

    def predict(self, active: np.ndarray) -> np.ndarray:
        """Predictions at ``phi`` without learning, shape ``(n_joints, n_horizons)``."""
        self.predictions = self.td.predict(active, assume_unique=True).reshape(self.shape)
        return self.predictions

    @property
    def delta(self) -> np.ndarray:
        """TD errors of the last update (eq. 2), shape ``(n_joints, n_horizons)``."""
        return np.asarray(self.td.delta).reshape(self.shape)

    def state_dict(self) -> dict[str, np.ndarray]:
        return {**self.td.state_dict(), "horizons_steps": np.array(self.horizons_steps),
                "predictions": self.predictions.copy()}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        if tuple(int(x) for x in state["horizons_steps"]) != self.horizons_steps:
            raise ValueError(f"bank horizons {state['horizons_steps'].tolist()} != {list(self.horizons_steps)}")
        self.td.load_state_dict({k: v for k, v in state.items() if k not in ("horizons_steps", "predictions")})
        self.predictions = np.asarray(state["predictions"], dtype=np.float64).reshape(self.shape).copy()
