"""Everything the assistance strategies learn next to the paper's GVFs.

One :class:`AssistLearner` per session, advanced on the same transitions as the
session's own GVFs (``phi_{t-1} -> phi_t``, the paper's features):

* a :class:`~app.learning.bank.GVFBank`: every joint at several horizons;
* a :class:`~app.learning.variance.ReturnVariance` of every bank GVF (its cumulant is
  the bank's squared TD error): how uncertain the future is from here;
* a :class:`~app.learning.visits.VisitCounter` over a finer tiling of the same inputs:
  how familiar this state is;
* a :class:`~app.learning.surprise.RecentError` of every bank GVF: how wrong the
  predictions have been lately;
* a :class:`~app.learning.rest.RestPredictor`: where the arm will next come to rest,
  how many toggles the user makes until then, and how sure that is;
* an :class:`~app.learning.arbiter.IngredientArbiter`: which assistance ingredient to use
  for the stretch in progress, learned from the toggles (only while an arbitrating
  strategy is in control: given an :class:`~app.learning.arbiter.ArbiterPolicy`).

:meth:`AssistLearner.step` returns them as :class:`AssistSignals`, the confidence
inputs of :mod:`app.control.assist`. Pure numpy, no I/O; checkpointable.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from app.core.signals import AssistSignals
from app.learning.arbiter import ArbiterPolicy, IngredientArbiter
from app.learning.bank import DEFAULT_HORIZONS_STEPS, GVFBank
from app.learning.rest import RestPredictor
from app.learning.surprise import RecentError
from app.learning.variance import ReturnVariance
from app.learning.visits import VisitCounter

__all__ = ["AssistLearnerConfig", "AssistLearner", "AssistSignals"]


@dataclass(frozen=True)
class AssistLearnerConfig:
    horizons_steps: tuple[int, ...] = DEFAULT_HORIZONS_STEPS
    """Horizons of the GVF bank, in steps (ascending)."""
    variance_lambda: float = 0.95
    """Trace decay of the variance learner (the paper's lambda)."""
    visit_tilings: int = 8
    """Tilings of the visit-counting coder."""
    visit_width: float = 0.25
    """Tile width of the visit-counting coder (normalised units; the paper's features use 1)."""
    visit_decay: float = 1.0
    """Per-step decay of the visit counts (1: plain counts)."""
    error_time_constant_steps: float = 30.0
    """Averaging time of the recent prediction error (30 steps = 1 s at 30 Hz)."""
    rest_dwell_steps: int = 60
    """Steps at rest in a row that count as a dwell for the rest predictor (2 s at 30 Hz:
    longer than the pause around a toggle, shorter than a waypoint's or barrier's hold)."""
    rest_tilings: int = 16
    """Tilings of the rest predictor's coder."""
    rest_width: float = 0.25
    """Tile width of the rest predictor's coder (normalised units)."""
    rest_alpha: float = 0.2
    """Step size of the rest predictor (divided by its tilings)."""
    rest_few_toggles: int = 2
    """A stretch with at most this many toggles to the rest is direct (rest predictor)."""

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["horizons_steps"] = list(self.horizons_steps)
        return d


class AssistLearner:
    """Bank + return variance + visits + recent error (see module docstring)."""

    def __init__(self, n_features: int, lo_rad: np.ndarray, *, alpha: float, lam: float, n_active: int,
                 config: AssistLearnerConfig = AssistLearnerConfig()) -> None:
        self.config = config
        self.bank = GVFBank(n_features, lo_rad, config.horizons_steps, alpha, lam, n_active)
        self.variance = ReturnVariance(n_features, self.bank.gamma, alpha, config.variance_lambda)
        n_j = self.bank.n_joints
        self.visits = VisitCounter(2 * n_j, n_tilings=config.visit_tilings, width=config.visit_width,
                                   decay=config.visit_decay)
        self.error = RecentError(self.bank.gamma, config.error_time_constant_steps)
        self.rest = RestPredictor(n_j, dwell_steps=config.rest_dwell_steps, n_tilings=config.rest_tilings,
                                  width=config.rest_width, alpha=config.rest_alpha,
                                  few_toggles=config.rest_few_toggles)
        self.arbiter = IngredientArbiter(n_j, dwell_steps=config.rest_dwell_steps)
        self.signals = AssistSignals(self.bank.horizons_steps, self.bank.predictions.copy(),
                                     np.zeros(self.bank.shape), np.zeros(self.bank.shape), 0.0)

    def step(self, prev_active: np.ndarray | None, active: np.ndarray, angles_rad: np.ndarray,
             visit_inputs: np.ndarray, *, learning: bool = True, moved: bool = True,
             toggled: bool = False, attended: int = 0, signal: float = 0.0,
             sent_rad_s: np.ndarray | None = None, policy: ArbiterPolicy | None = None) -> AssistSignals:
        """Learn ``prev_active -> active`` (angles at the new step) and return the signals.

        ``visit_inputs`` are the counting coder's inputs in [0, 1] (normalised angles and
        traces). ``moved``: the last command moved a joint (False: the arm rested);
        ``toggled``: the user toggled at the last step (both for the rest predictor).
        ``attended``, ``signal``, ``sent_rad_s``: the last step's attended joint, the user's
        signal and the command sent; ``policy``: the arbitrating strategy's (None: the
        arbiter is idle). Without a previous step or with learning off, nothing is learned.
        """
        vis = self.visits.active(visit_inputs)
        x01 = visit_inputs[: self.bank.n_joints]
        self.rest.step(self.rest.features(x01), angles_rad, x01, moved=moved, toggled=toggled,
                       learning=learning and prev_active is not None)
        rest_tiles = self.rest.features(x01)  # the dwells may just have moved on
        rest_rad, rest_direct, rest_sd, rest_count = self.rest.predict(rest_tiles)
        arm = self.arbiter.step(self.rest.dwells, moved=moved, toggled=toggled, attended=attended, signal=signal,
                                sent_rad_s=np.zeros(self.bank.n_joints) if sent_rad_s is None else sent_rad_s,
                                policy=policy, learning=learning and prev_active is not None)
        shape = self.bank.shape
        if learning and prev_active is not None:
            p = self.bank.update(prev_active, angles_rad, active)
            d = self.bank.td.delta
            var = self.variance.update(prev_active, d, active)
            err = self.error.update(d)
            self.visits.update(vis)
        else:
            p = self.bank.predict(active)
            var = self.variance.predict(active)
            err = self.error.error_rad
        self.signals = AssistSignals(self.bank.horizons_steps, p, np.sqrt(var).reshape(shape),
                                     err.reshape(shape), self.visits.mean_count(vis), rest_rad, rest_sd,
                                     rest_direct, rest_count, arm)
        return self.signals

    def state_dict(self) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for prefix, part in (("bank", self.bank), ("variance", self.variance), ("visits", self.visits),
                             ("error", self.error), ("rest", self.rest), ("arbiter", self.arbiter)):
            out.update({f"{prefix}_{k}": v for k, v in part.state_dict().items()})
        return out

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        for prefix, part in (("bank", self.bank), ("variance", self.variance), ("visits", self.visits),
                             ("error", self.error), ("rest", self.rest), ("arbiter", self.arbiter)):
            sub = {k[len(prefix) + 1:]: v for k, v in state.items() if k.startswith(prefix + "_")}
            if prefix in ("rest", "arbiter") and not sub:
                continue  # a checkpoint from before the rest predictor / the arbiter: it starts fresh
            part.load_state_dict(sub)
