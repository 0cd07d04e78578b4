"""The variance of a GVF's return, learned online by a second TD learner.

Sherstan, Bennett, Young, Ashley, White, White & Sutton (2018), "Directly estimating
the variance of the lambda-return using temporal-difference methods": for a value
learner with TD error

    delta_t = c_{t+1} + gamma v(S_{t+1}) - v(S_t),

the return's deviation telescopes, for any ``v``,

    G_t^lambda - v(S_t) = sum_{k>=0} (gamma lambda)^k delta_{t+k},

and when ``v`` is the true value the ``delta``'s are uncorrelated (martingale
differences), so the variance of the return obeys a Bellman equation of its own:

    J(s) = Var[G_t^lambda | S_t = s] = E[ delta_t^2 + (gamma lambda)^2 J(S_{t+1}) | S_t = s ].

So ``J`` is itself a GVF: cumulant ``cbar_{t+1} = delta_t^2``, discount
``gammabar = (gamma lambda)^2``. We estimate the variance of the Monte Carlo return
(``lambda = 1`` in the target, "where will the joint really be"): ``gammabar = gamma^2``;
``target_lambda`` changes that. The second learner is True Online TD(lambda_v) on the
same features. Estimates are clipped at 0 when read (a linear estimate can dip below).

For a joint-angle GVF the return is in radians, so ``sqrt(J)`` is a standard deviation
in radians of where the joint will be around the GVF's horizon.
"""

from __future__ import annotations

import numpy as np

from app.learning.gvf import TrueOnlineTD

__all__ = ["ReturnVariance"]


class ReturnVariance:
    """``Var[G | s]`` for each of ``n`` GVFs with discounts ``gamma`` (see module docstring).

    Args:
        n_features: length of the shared binary feature vector.
        gamma: the discounts of the GVFs whose return variance is learned.
        alpha: step size per step (already divided by the number of active features).
        lam: trace decay of the variance learner itself.
        target_lambda: the lambda of the return whose variance is estimated (1: Monte Carlo).
    """

    def __init__(self, n_features: int, gamma: np.ndarray, alpha: float, lam: float,
                 target_lambda: float = 1.0) -> None:
        if not 0.0 <= target_lambda <= 1.0:
            raise ValueError(f"target_lambda must be in [0, 1], got {target_lambda!r}")
        self.gamma = np.asarray(gamma, dtype=np.float64).copy()
        self.target_lambda = float(target_lambda)
        self.gamma_bar = (self.gamma * self.target_lambda) ** 2
        self.td = TrueOnlineTD(n_features, self.gamma.size, alpha, lam, self.gamma_bar)
        self.variance = np.zeros(self.gamma.size)
        """The latest estimates (clipped at 0), rad^2 for angle GVFs."""

    def update(self, active: np.ndarray, delta: np.ndarray, active_next: np.ndarray) -> np.ndarray:
        """Learn from the first learner's TD error of the transition ``phi_t -> phi_{t+1}``."""
        d = np.asarray(delta, dtype=np.float64).reshape(-1)
        j = self.td.update(active, d * d, active_next, assume_unique=True)
        self.variance = np.maximum(j, 0.0)
        return self.variance

    def predict(self, active: np.ndarray) -> np.ndarray:
        self.variance = np.maximum(self.td.predict(active, assume_unique=True), 0.0)
        return self.variance

    def state_dict(self) -> dict[str, np.ndarray]:
        return {**self.td.state_dict(), "target_lambda": np.array(self.target_lambda),
                "variance": self.variance.copy()}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        if float(state["target_lambda"]) != self.target_lambda:
            raise ValueError("variance learner: target_lambda differs")
        self.td.load_state_dict({k: v for k, v in state.items() if k not in ("target_lambda", "variance")})
        self.variance = np.asarray(state["variance"], dtype=np.float64).copy()
