"""Recent prediction error of angle GVFs, from their TD errors.

The error of a prediction made ``h`` steps ago is only known ``h`` steps later; the TD
error is known now. For an angle GVF (cumulant ``(1 - gamma) theta``) whose estimate is
off by ``e`` (``v = v* + e``) with ``e`` changing slowly between steps,

    delta_t = (1 - gamma) theta_{t+1} + gamma v(S_{t+1}) - v(S_t)  ~  -(1 - gamma) e + noise,

so ``delta_t / (1 - gamma)`` estimates the prediction error in radians (the
"surprise" of White, Modayil & Sutton 2014, in the prediction's own units). The
recent error is its exponentially weighted root mean square over ``time_constant``
steps:

    m_t = (1 - beta) m_{t-1} + beta (delta_t / (1 - gamma))^2,   beta = 1 / time_constant,
    err_t = sqrt(m_t).
"""

from __future__ import annotations

import numpy as np

__all__ = ["RecentError"]


class RecentError:
    """Exponentially weighted RMS of ``delta / (1 - gamma)`` per GVF (see module docstring)."""

    def __init__(self, gamma: np.ndarray, time_constant_steps: float = 30.0, initial_rad: float = 0.0) -> None:
        if not time_constant_steps >= 1.0:
            raise ValueError(f"time_constant_steps must be >= 1, got {time_constant_steps!r}")
        self.gamma = np.asarray(gamma, dtype=np.float64).copy()
        self.beta = 1.0 / float(time_constant_steps)
        self._inv = 1.0 / (1.0 - self.gamma)
        self._m = np.full(self.gamma.size, float(initial_rad) ** 2)

    def update(self, delta: np.ndarray) -> np.ndarray:
        e = np.asarray(delta, dtype=np.float64).reshape(-1) * self._inv
        self._m += self.beta * (e * e - self._m)
        return self.error_rad

    @property
    def error_rad(self) -> np.ndarray:
        return np.sqrt(self._m)

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"m": self._m.copy(), "beta": np.array(self.beta)}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        m = np.asarray(state["m"], dtype=np.float64)
        if m.shape != self._m.shape:
            raise ValueError("recent error: shape differs")
        self._m = m.copy()
        self.beta = float(state["beta"])
