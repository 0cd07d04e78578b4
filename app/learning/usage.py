"""Predictions of each joint's upcoming use: the GVFs behind adaptive switching.

Pilarski et al. (2012) and Edwards et al. (2016) learned, with general value
functions, which joint a user will want next and offered it first. Here one GVF per
controlled joint ``j`` predicts the discounted share of the next few seconds during
which the user drives it:

    c^j_{t+1} = (1 - gamma) * 1[joint j driven at step t],
    P^j_t     = w_j^T x_t  ~  E[ sum_k gamma^k c^j_{t+k+1} ]  in [0, 1],

with ``gamma = 1 - 1 / horizon_steps`` (a horizon of a few seconds), learned by True
Online TD(lambda) (van Seijen & Sutton 2014; :class:`~app.learning.gvf.TrueOnlineTD`).
"Driven" is the attended joint while the user's signal is outside the deadband: the
joint the user chose, not where automation moved the others.

The state ``x_t`` (:class:`UsageConfig`) is the usage learner's own: a tile coding of
the normalised angles and their decaying traces like the paper's features, but with
tiles of a quarter of the range instead of the whole range, and each tile conjoined
with the joint attended at ``t`` (a second copy of the tiles per attended joint, next
to the shared copy). Why not the session's features (the first version did): with
tiles as wide as the range, a prediction is a smooth function of the state and cannot
tell a bend from the diagonal just left, and it does not know which joint is being
driven, so "use of B" right after driving A and right after driving C look alike.
In ``corridor3`` (seed 0, 30 + 50 circuits) the first offered joint was the one the
user took in 87% of switches with the session's features; the measurements of the
choice are in ``docs/tasks.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.learning.features import FeatureConfig, FeatureVector
from app.learning.gvf import TrueOnlineTD, gamma_for_horizon

__all__ = ["UsagePredictor", "UsageConfig", "DEFAULT_HORIZON_S", "DEFAULT_USAGE"]

DEFAULT_HORIZON_S = 1.5
"""Horizon of the usage predictions (45 steps at 30 Hz): about one joint's move plus the
switch before it. Longer horizons let the joint after next outweigh the next one: in a
pilot (seed 1, 10 + 10 circuits, ``--assist none``, the session's features) toggles per
assisted circuit were corridor3 48.5 / 51.1 / 53.9 at 1 / 1.5 / 3 s and pick_and_place
12.2 / 14.2 at 1.5 / 3 s."""


@dataclass(frozen=True)
class UsageConfig:
    """The usage learner's state representation and horizon (see the module docstring)."""

    horizon_s: float = DEFAULT_HORIZON_S
    """``1 / (1 - gamma)`` in seconds."""
    n_tilings: int = 32
    """Tilings of the angles and traces (active tiles per copy)."""
    width: float = 0.25
    """Tile width in normalised units (the session's features: 1)."""
    memory_size: int = 4096
    """Hash memory of one copy of the tiles."""
    by_attended: bool = True
    """Conjoin the tiles with the attended joint (a copy per joint besides the shared one)."""
    by_previous: bool = False
    """Conjoin them also with the joint driven before the one driven last (a copy per
    joint, and one for none yet): a staircase's "back to the joint before"."""
    seed: int = 1
    """Hash salt (another than the session's features)."""

    def __post_init__(self) -> None:
        if not self.horizon_s > 0.0:
            raise ValueError(f"horizon_s must be > 0, got {self.horizon_s!r}")
        if self.n_tilings < 1 or self.memory_size < 1 or not self.width > 0.0:
            raise ValueError("n_tilings and memory_size must be >= 1 and width > 0")

    def features(self) -> FeatureConfig:
        return FeatureConfig(n_tilings=self.n_tilings, memory_size=self.memory_size, width=self.width,
                             seed=self.seed)


DEFAULT_USAGE = UsageConfig()


class UsagePredictor:
    """One GVF per joint predicting its upcoming use (see the module docstring).

    Args:
        lo_rad, hi_rad: the controlled joints' effective ranges (the features' normalisation).
        alpha: step size before the division by the number of active features.
        lam: trace decay lambda.
        rate_hz: control rate (the horizon in steps).
        config: the representation and horizon.
    """

    def __init__(self, lo_rad: np.ndarray, hi_rad: np.ndarray, *, alpha: float, lam: float, rate_hz: float,
                 config: UsageConfig = DEFAULT_USAGE) -> None:
        self.config = config
        self.features = FeatureVector(lo_rad, hi_rad, config.features())
        self.n_joints = self.features.n_joints
        f = self.features.n_features
        self._copy = f
        n = self.n_joints
        copies = 1 + (n if config.by_attended else 0) + (n + 1 if config.by_previous else 0)
        self.n_features = f * copies
        self.n_active_nominal = self.features.n_active_nominal * (
            1 + int(config.by_attended) + int(config.by_previous))
        self._last_driven = -1
        self._before = -1
        """The joint driven last, and the one driven before it (-1: none yet)."""
        self.gamma = gamma_for_horizon(max(1.0, config.horizon_s * rate_hz))
        # Weights start at 0: no joint is predicted to be used (ties: the cyclic order).
        self.td = TrueOnlineTD(self.n_features, self.n_joints, alpha / self.n_active_nominal, lam, self.gamma)
        self._cumulant = np.zeros(self.n_joints)
        self._prev: np.ndarray | None = None
        self.predictions = np.zeros(self.n_joints)
        """The last predictions ``P_t`` (one per joint)."""

    def state(self, angles_rad: np.ndarray, attended: int) -> np.ndarray:
        """Advance the features' traces and return ``x_t``'s active indices (sorted, unique)."""
        tiles = self.features(angles_rad)
        cfg, f, n = self.config, self._copy, self.n_joints
        if not (cfg.by_attended or cfg.by_previous):
            return tiles
        # The shared copy, then the attended joint's copy, then the previous joint's: disjoint
        # ranges in increasing order, so the result is sorted and unique.
        parts = [tiles]
        if cfg.by_attended:
            parts.append(tiles + f * (1 + int(attended)))
        if cfg.by_previous:
            parts.append(tiles + f * ((1 + n if cfg.by_attended else 1) + 1 + self._before))
        return np.concatenate(parts)

    def step(self, angles_rad: np.ndarray, attended: int, driven_prev: int, learning: bool) -> np.ndarray:
        """Learn the transition from the previous state to this one (cumulant: the joint
        driven at the previous step, ``-1`` none) and predict from this one."""
        if driven_prev >= 0 and driven_prev != self._last_driven:
            self._before, self._last_driven = self._last_driven, driven_prev
        x = self.state(angles_rad, attended)
        if learning and self._prev is not None:
            c = self._cumulant
            c.fill(0.0)
            if 0 <= driven_prev < self.n_joints:
                c[driven_prev] = 1.0 - self.gamma
            self.predictions = self.td.update(self._prev, c, x, assume_unique=True).copy()
        else:
            self.predictions = self.td.predict(x, assume_unique=True).copy()
        self._prev = x
        return self.predictions

    def set_learner(self, alpha: float, lam: float) -> None:
        self.td.set_params(alpha=alpha / self.n_active_nominal, lam=lam)

    def break_stream(self) -> None:
        """Learn no transition from the last state to the next (a fault's gap, a backend
        swap): the next step starts a new stream. The traces are kept, as the session's are."""
        self._prev = None

    def reset_traces(self) -> None:
        """Forget the eligibility traces and the previous state (the next step starts a stream)."""
        self.td.reset_traces()
        self._prev = None

    def state_dict(self) -> dict[str, np.ndarray]:
        """The learner's arrays, the features' traces, the joints driven last and the last
        state (a resumed session continues exactly where this one was)."""
        out = self.td.state_dict()
        tr = self.features.traces
        if tr is not None:
            out["feature_traces"] = tr
        out["driven"] = np.array([self._last_driven, self._before], dtype=np.int64)
        out["prev_state"] = np.zeros(0, dtype=np.int64) if self._prev is None else np.asarray(self._prev, dtype=np.int64)
        return out

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` output (ValueError, nothing changed, if it does not fit)."""
        tr = state.get("feature_traces")
        if tr is not None:
            tr = np.asarray(tr, dtype=np.float64)
            if tr.shape != (self.n_joints,) or not np.all(np.isfinite(tr)):
                raise ValueError(f"feature_traces must be {self.n_joints} finite numbers")
        driven = np.asarray(state.get("driven", [-1, -1]))
        if driven.shape != (2,) or driven.dtype.kind not in "iu" or not np.all((-1 <= driven) & (driven < self.n_joints)):
            raise ValueError(f"driven must be two joint indices in [-1, {self.n_joints})")
        prev = np.asarray(state.get("prev_state", np.zeros(0, dtype=np.int64)))
        if prev.ndim != 1 or (prev.size and (prev.dtype.kind not in "iu" or int(prev.min()) < 0
                                             or int(prev.max()) >= self.n_features or np.any(np.diff(prev) <= 0))):
            raise ValueError(f"prev_state must be sorted distinct feature indices in [0, {self.n_features})")
        self.td.load_state_dict({k: v for k, v in state.items() if k not in ("feature_traces", "driven", "prev_state")})
        self.features.traces = tr
        self._last_driven, self._before = int(driven[0]), int(driven[1])
        self._prev = prev.astype(np.int64) if prev.size else None
