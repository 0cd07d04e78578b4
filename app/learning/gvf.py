"""General value functions learned by True Online TD(lambda), and ideal outcomes.

A general value function (GVF; Sutton et al. 2011) predicts the discounted sum
of a signal ("cumulant") ``c``:  ``G_t = sum_{i>=1} gamma^{i-1} c_{t+i}``. For a
joint-angle prediction the cumulant is ``c_{t+1} = (1 - gamma) theta_{t+1}``, so
``G_t`` is an exponentially weighted average of future angles, looking about
``1 / (1 - gamma)`` steps ahead (Sherstan et al. 2015, sec. II).

Learning uses True Online TD(lambda) (van Seijen & Sutton 2014), the paper's
eqs. 2-4, for all GVFs at once (one weight column per GVF, one shared binary
feature vector ``phi``):

    delta_t = c_{t+1} + gamma w_t^T phi_{t+1} - w_{t-1}^T phi_t                  (2)
    e_t     = gamma lambda e_{t-1} + alpha phi_t
              - alpha gamma lambda [e_{t-1}^T phi_t] phi_t                        (3)
    w_{t+1} = w_t + delta_t e_t + alpha [w_{t-1}^T phi_t - w_t^T phi_t] phi_t    (4)

and the prediction is ``P_{t+1} = w_{t+1}^T phi_{t+1}``.

Implementation notes (numpy only, no I/O):

* ``phi`` is binary and given by its active indices, so ``w^T phi`` is a sum of
  rows and the ``phi`` terms of (3)-(4) touch only active rows.
* The decay ``gamma lambda e`` of (3) would be a dense pass over the whole trace
  every step. The trace is kept as ``e = scale E`` with a per-GVF scale, so
  decaying is ``scale *= gamma lambda`` (O(n_gvfs)).
* The ``delta_t e_t`` term of (4) would be the other dense pass. The weights
  are kept as ``w = W + acc E`` with a per-GVF accumulator: adding
  ``delta_t e_t = (delta_t scale) E`` is ``acc += delta_t scale``, and a trace
  increment ``E[phi_t] += inc`` is matched by ``W[phi_t] -= acc inc`` so that
  ``w`` does not move. A step then touches only the active columns: two gathers
  and one scatter of ``(2 n_gvfs, n_active)``, whatever ``n_features``.
* Before the scale falls below ``1e-3`` (every ~67 steps at the paper's
  gamma lambda = 0.9025) it is *folded*: ``W += acc E``, ``E *= scale``,
  ``acc = 0``, ``scale = 1`` (a few dense passes, amortised) and trace entries
  below ``1e-30`` are zeroed, so traces never decay into subnormal floats
  (measured: decaying a 32 x 2049 trace whose entries had become subnormal took
  702 us instead of 42 us, 17x slower).
  Bounding the scale keeps ``W`` and ``E`` within ~1e3 of ``w`` and ``e``:
  rounding stays near 1e-13 of the weights.
* With a few GVFs (the paper's two) numpy's per-call cost dominates the
  per-GVF arithmetic, so steps without a fold do it on plain floats; the
  array path does the same operations for many GVFs and on fold steps.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TrueOnlineTD", "ideal_outcome", "nrmse", "gamma_for_horizon"]

_FOLD_BELOW = 1e-3
"""Fold the trace scale into the stored trace before it falls below this: keeps
``W`` and ``E`` within ~1e3 of ``w`` and ``e``, so rounding stays ~1e-13."""
_ZERO_BELOW = 1e-30
_FEW_GVFS = 4
"""Up to this many GVFs, a step's per-GVF arithmetic runs on plain floats."""


def gamma_for_horizon(steps: float) -> float:
    """``gamma = 1 - 1 / steps``: the discount that looks ``steps`` ahead in expectation."""
    if not steps >= 1:
        raise ValueError(f"horizon must be >= 1 step, got {steps!r}")
    return 1.0 - 1.0 / steps


class TrueOnlineTD:
    """True Online TD(lambda) for ``n_gvfs`` GVFs sharing binary features.

    Args:
        n_features: length of the feature vector.
        n_gvfs: number of predictions learned together.
        alpha: step size per step (the paper: ``0.3 / n_active``).
        lam: trace decay lambda in [0, 1].
        gamma: discount in [0, 1), a float or one per GVF.
        w0: initial weights, shape ``(n_features, n_gvfs)`` (the paper: the
            joint's minimum angle divided by the number of active features).
    """

    def __init__(
        self,
        n_features: int,
        n_gvfs: int,
        alpha: float,
        lam: float,
        gamma: float | np.ndarray,
        w0: np.ndarray | None = None,
    ) -> None:
        self.n_features = int(n_features)
        self.n_gvfs = int(n_gvfs)
        self.alpha = float(alpha)
        self.lam = float(lam)
        self.gamma = np.broadcast_to(np.asarray(gamma, dtype=np.float64), (self.n_gvfs,)).copy()
        self._check()
        g = self.n_gvfs
        # One (2 n_gvfs, n_features) array: rows [0, g) the base weights W, rows
        # [g, 2g) the scaled trace E, so one gather reads both on the active
        # features. Stored GVF-major: numpy's loops run along the long feature axis.
        self._m = np.zeros((2 * g, self.n_features))
        self._W = self._m[:g]
        self._E = self._m[g:]
        if w0 is not None:
            self._W[...] = np.asarray(w0, dtype=np.float64).reshape(self.n_features, g).T
        self._acc = np.zeros(g)
        self._scale = np.ones(g)
        self._ones = np.ones(self.n_features)
        self._since_fold = 0
        self._schedule()
        self.v_old: np.ndarray | None = None
        self.delta = np.zeros(g)
        """TD error of the last update (eq. 2), one per GVF."""

    def _schedule(self) -> None:
        """Precompute gamma*lambda and how many decays the scale may take before a fold."""
        self._gl = self.gamma * self.lam
        self._gl_f = self._gl.tolist()
        self._gamma_f = self.gamma.tolist()
        g = float(self._gl.min())
        # The largest k with g**k >= _FOLD_BELOW (0 when g == 0: fold every step).
        self._fold_every = 0 if g <= 0.0 else int(np.log(_FOLD_BELOW) / np.log(g))

    def _check(self) -> None:
        if not (self.alpha > 0 and np.isfinite(self.alpha)):
            raise ValueError(f"alpha must be a positive finite number, got {self.alpha!r}")
        if not 0.0 <= self.lam <= 1.0:
            raise ValueError(f"lambda must be in [0, 1], got {self.lam!r}")
        if not np.all((self.gamma >= 0.0) & (self.gamma < 1.0)):
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma.tolist()!r}")

    def set_params(
        self, *, alpha: float | None = None, lam: float | None = None,
        gamma: float | np.ndarray | None = None,
    ) -> None:
        """Change step size, lambda or gamma between steps (validated; all or nothing)."""
        old = (self.alpha, self.lam, self.gamma.copy())
        try:
            if alpha is not None:
                self.alpha = float(alpha)
            if lam is not None:
                self.lam = float(lam)
            if gamma is not None:
                self.gamma = np.broadcast_to(np.asarray(gamma, dtype=np.float64), (self.n_gvfs,)).copy()
            self._check()
        except ValueError:
            self.alpha, self.lam, self.gamma = old
            raise
        self._fold()  # the fold schedule depends on gamma * lambda
        self._schedule()

    @property
    def w(self) -> np.ndarray:
        """The weights ``w_t``, shape ``(n_features, n_gvfs)``: a writable view, valid
        until the next :meth:`update` (reading it adds the deferred ``delta e`` terms
        into ``W``: one dense pass)."""
        self._materialize()
        return self._W.T

    @property
    def e(self) -> np.ndarray:
        """The eligibility trace ``e_t`` of eq. 3, shape ``(n_features, n_gvfs)`` (a copy)."""
        return (self._E * self._scale[:, None]).T

    def reset_traces(self) -> None:
        """Zero the traces and forget ``w_{t-1}^T phi_t`` (start of a new stream)."""
        self._materialize()
        self._E.fill(0.0)
        self._scale.fill(1.0)
        self._since_fold = 0
        self.v_old = None

    def predict(self, active: np.ndarray, *, assume_unique: bool = False) -> np.ndarray:
        """``w^T phi`` for the binary ``phi`` whose ones are at ``active`` (duplicates count once)."""
        if not assume_unique:
            active = np.unique(active)
        g = self.n_gvfs
        s = np.dot(self._m.take(active, axis=1), self._ones[: active.size])
        return s[:g] + self._acc * s[g:]

    def update(
        self,
        active: np.ndarray,
        cumulant: np.ndarray,
        active_next: np.ndarray,
        *,
        assume_unique: bool = False,
    ) -> np.ndarray:
        """One step of eqs. 2-4 from ``phi_t`` to ``phi_{t+1}``.

        Args:
            active: indices of the ones of ``phi_t`` (a set: duplicates count once).
            cumulant: ``c_{t+1}``, shape ``(n_gvfs,)``.
            active_next: indices of the ones of ``phi_{t+1}``.
            assume_unique: skip de-duplication when the caller guarantees it.

        Returns:
            The predictions ``P_{t+1} = w_{t+1}^T phi_{t+1}``, shape ``(n_gvfs,)``.

        Raises:
            ValueError: ``cumulant`` is not one value per GVF (numpy would broadcast a
                single value to all of them); nothing is changed.
        """
        if cumulant.shape != (self.n_gvfs,):
            raise ValueError(f"cumulant of shape {cumulant.shape} for {self.n_gvfs} GVFs")
        if not assume_unique:
            active = np.unique(active)
            active_next = np.unique(active_next)
        if self.n_gvfs <= _FEW_GVFS and self._since_fold < self._fold_every:
            return self._update_few(active, cumulant, active_next)
        m, g, ones = self._m, self.n_gvfs, self._ones
        acc = self._acc

        m_a = m.take(active, axis=1)  # W and E on phi_t, (2g, n_active)
        s = np.dot(m_a, ones[: m_a.shape[1]])  # row sums (a dot beats add.reduce here)
        s_next = s if active_next is active else np.dot(m.take(active_next, axis=1), ones[: active_next.size])
        e_phi = s[g:]  # E^T phi_t (times scale: e_{t-1}^T phi_t)
        v = s[:g] + acc * e_phi  # w_t^T phi_t
        v_next = s_next[:g] + acc * s_next[g:]  # w_t^T phi_{t+1}
        v_old = v if self.v_old is None else self.v_old  # w_{t-1}^T phi_t
        delta = cumulant + self.gamma * v_next - v_old  # (2)

        # (3) e_t = gl e_{t-1} + alpha (1 - gl e_{t-1}^T phi_t) phi_t. The decay goes
        # into the scale, unless the scale would fall below _FOLD_BELOW: then fold.
        gl = self._gl
        e_phi = e_phi * self._scale
        if self._since_fold < self._fold_every:
            self._scale *= gl
            self._since_fold += 1
        else:
            self._fold(decay=gl)
            m_a = m.take(active, axis=1)
        scale = self._scale
        inc = self.alpha * (1.0 - gl * e_phi) / scale  # E[phi_t] += inc
        # (4) w_{t+1} = w_t + delta e_t + alpha (v_old - v) phi_t. The phi term goes
        # into W; so does -acc * inc, which keeps w = W + acc E unchanged by the trace
        # increment; delta e_t = (delta scale) E is deferred into acc.
        col = np.concatenate((self.alpha * (v_old - v) - acc * inc, inc))
        m[:, active] = m_a + col[:, None]
        acc += delta * scale

        self.v_old = v_next
        self.delta = delta
        s = np.dot(m.take(active_next, axis=1), ones[: active_next.size])
        return s[:g] + acc * s[g:]

    def _update_few(self, active: np.ndarray, cumulant: np.ndarray, active_next: np.ndarray) -> np.ndarray:
        """:meth:`update` for a few GVFs on a step without a fold: the same equations,
        with the per-GVF arithmetic on plain floats (numpy's per-call cost dominates
        at this size; the results are the same IEEE operations)."""
        m, g, ones = self._m, self.n_gvfs, self._ones
        m_a = m.take(active, axis=1)
        s = np.dot(m_a, ones[: m_a.shape[1]]).tolist()
        # The same features again (the arm at rest: the feature cache hands back the
        # same array) need no second gather.
        sn = s if active_next is active else np.dot(m.take(active_next, axis=1), ones[: active_next.size]).tolist()
        acc, scale = self._acc.tolist(), self._scale.tolist()
        v_olds = None if self.v_old is None else self.v_old.tolist()
        alpha = self.alpha
        col_w, col_e, v_nexts, deltas, new_acc, new_scale = [], [], [], [], [], []
        for j, (c, gam, gl) in enumerate(zip(cumulant.tolist(), self._gamma_f, self._gl_f, strict=True)):
            a = acc[j]
            v = s[j] + a * s[g + j]  # w_t^T phi_t
            v_next = sn[j] + a * sn[g + j]  # w_t^T phi_{t+1}
            v_old = v if v_olds is None else v_olds[j]
            delta = c + gam * v_next - v_old  # (2)
            e_phi = s[g + j] * scale[j]
            sc = scale[j] * gl
            inc = alpha * (1.0 - gl * e_phi) / sc  # (3)
            col_w.append(alpha * (v_old - v) - a * inc)  # (4), phi term and compensation
            col_e.append(inc)
            new_acc.append(a + delta * sc)  # (4), delta e_t
            new_scale.append(sc)
            v_nexts.append(v_next)
            deltas.append(delta)
        self._since_fold += 1
        m[:, active] = m_a + np.array(col_w + col_e)[:, None]
        self._acc[:] = new_acc
        self._scale[:] = new_scale
        self.v_old = np.array(v_nexts)
        self.delta = np.array(deltas)
        p = np.dot(m.take(active_next, axis=1), ones[: active_next.size]).tolist()
        return np.array([p[j] + new_acc[j] * p[g + j] for j in range(g)])

    def _materialize(self) -> None:
        """Fold the deferred ``delta e`` terms into the weights: ``W += acc E``, ``acc = 0``."""
        if self._acc.any():
            self._W += self._acc[:, None] * self._E
            self._acc.fill(0.0)

    def _fold(self, decay: np.ndarray | None = None) -> None:
        """Materialise the weights, fold the scale (times ``decay``) into the stored
        trace and zero entries too small to matter (never subnormal)."""
        self._materialize()
        f = self._scale if decay is None else self._scale * decay
        e = self._E
        e *= f[:, None]
        e[np.abs(e) < _ZERO_BELOW] = 0.0
        self._scale.fill(1.0)
        self._since_fold = 0

    # -- checkpoint support -------------------------------------------------
    def state_dict(self) -> dict[str, np.ndarray]:
        """Arrays that fully determine future updates (for checkpoints).

        Folds first, so this learner continues from exactly the state a learner
        loaded from the result starts in (a resumed run repeats it bit for bit).
        """
        self._fold()
        return {
            "w": self.w.copy(),  # (n_features, n_gvfs)
            "e": self.e,
            "gamma": self.gamma.copy(),
            "alpha": np.array(self.alpha),
            "lam": np.array(self.lam),
            "v_old": np.full(self.n_gvfs, np.nan) if self.v_old is None else self.v_old.copy(),
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` output; shapes must match."""
        w = np.asarray(state["w"], dtype=np.float64)
        if w.shape != (self.n_features, self.n_gvfs):
            raise ValueError(f"weights of shape {w.shape} do not fit a learner of shape "
                             f"{(self.n_features, self.n_gvfs)}")
        self.set_params(alpha=float(state["alpha"]), lam=float(state["lam"]), gamma=state["gamma"])
        self._W[...] = w.T
        self._acc.fill(0.0)
        self._E[...] = np.asarray(state["e"], dtype=np.float64).T
        self._scale.fill(1.0)
        self._since_fold = 0
        v_old = np.asarray(state["v_old"], dtype=np.float64)
        self.v_old = None if np.isnan(v_old).any() else v_old.copy()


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
