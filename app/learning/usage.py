"""Predictions of each joint's upcoming use: the GVFs behind adaptive switching.

Pilarski et al. (2012) and Edwards et al. (2016) learned, with general value
functions, which joint a user will want next and offered it first. Here one GVF per
controlled joint ``j`` predicts the discounted share of the next few seconds during
which the user drives it:

    c^j_{t+1} = (1 - gamma) * 1[joint j driven at step t],
    P^j_t     = w_j^T phi_t  ~  E[ sum_k gamma^k c^j_{t+k+1} ]  in [0, 1],

with ``gamma = 1 - 1 / horizon_steps`` (a horizon of a few seconds), learned by True
Online TD(lambda) (van Seijen & Sutton 2014; :class:`~app.learning.gvf.TrueOnlineTD`)
on the session's own feature vector (the paper's tile coding of angles and traces), so
it costs one more small set of GVFs sharing the active features. "Driven" is the
attended joint while the user's signal is outside the deadband: the joint the user
chose, not where automation moved the others.
"""

from __future__ import annotations

import numpy as np

from app.learning.gvf import TrueOnlineTD, gamma_for_horizon

__all__ = ["UsagePredictor", "DEFAULT_HORIZON_S"]

DEFAULT_HORIZON_S = 1.5
"""Horizon of the usage predictions (45 steps at 30 Hz): about one joint's move plus the
switch before it. Longer horizons let the joint after next outweigh the next one: in a
pilot (seed 1, 10 + 10 circuits, ``--assist none``) toggles per assisted circuit were
corridor3 48.5 / 51.1 / 53.9 at 1 / 1.5 / 3 s and pick_and_place 12.2 / 14.2 at 1.5 / 3 s."""


class UsagePredictor:
    """One GVF per joint predicting its upcoming use (see the module docstring).

    Args:
        n_features: length of the session's feature vector.
        n_joints: number of controlled joints.
        alpha: step size per step (already divided by the number of active features).
        lam: trace decay lambda.
        horizon_steps: ``1 / (1 - gamma)``.
    """

    def __init__(self, n_features: int, n_joints: int, *, alpha: float, lam: float, horizon_steps: float) -> None:
        self.n_joints = int(n_joints)
        self.gamma = gamma_for_horizon(horizon_steps)
        # Weights start at 0: no joint is predicted to be used (ties: the cyclic order).
        self.td = TrueOnlineTD(n_features, self.n_joints, alpha, lam, self.gamma)
        self._cumulant = np.zeros(self.n_joints)
        self.predictions = np.zeros(self.n_joints)
        """The last predictions ``P_t`` (one per joint)."""

    def step(self, prev_active: np.ndarray | None, active: np.ndarray, driven_prev: int, learning: bool) -> np.ndarray:
        """Learn the transition ``prev_active -> active`` whose cumulant is the joint
        driven at the previous step (``-1``: none) and predict from ``active``."""
        if learning and prev_active is not None:
            c = self._cumulant
            c.fill(0.0)
            if 0 <= driven_prev < self.n_joints:
                c[driven_prev] = 1.0 - self.gamma
            self.predictions = self.td.update(prev_active, c, active, assume_unique=True).copy()
        else:
            self.predictions = self.td.predict(active, assume_unique=True).copy()
        return self.predictions

    def set_learner(self, alpha: float, lam: float) -> None:
        self.td.set_params(alpha=alpha, lam=lam)

    def reset_traces(self) -> None:
        self.td.reset_traces()

    def state_dict(self) -> dict[str, np.ndarray]:
        return self.td.state_dict()

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        self.td.load_state_dict(state)
