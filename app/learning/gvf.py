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

Implementation notes (no I/O; numpy, plus numba kernels where installed):

* ``phi`` is binary and given by its active indices, so ``w^T phi`` is a sum of
  rows and the ``phi`` terms of (3)-(4) touch only active rows.
* The decay ``gamma lambda e`` of (3) would be a dense pass over the whole trace
  every step. The trace is kept as ``e = scale E`` with a per-GVF scale, so
  decaying is ``scale *= gamma lambda`` (O(n_gvfs)).
* The ``delta_t e_t`` term of (4) would be the other dense pass. The weights
  are kept as ``w = W + acc E`` with a per-GVF accumulator: adding
  ``delta_t e_t = (delta_t scale) E`` is ``acc += delta_t scale``, and a trace
  increment ``E[phi_t] += inc`` is matched by ``W[phi_t] -= acc inc`` so that
  ``w`` does not move. A step then touches only the active rows, whatever
  ``n_features``.
* Layout: one ``(n_features, 2 n_gvfs)`` row-major array ``[W | E]``
  (:mod:`app.learning._totd_layout`). The rows of the active features are
  contiguous, so a step is a gather of the active rows, a little per-GVF
  arithmetic and a read-modify-write of the same rows: the memory traffic a
  step cannot avoid. (The earlier GVF-major layout read scattered columns: 6-26x
  that floor at 600-6,000 GVFs.) The prediction ``w_{t+1}^T phi_{t+1}`` comes
  from the sums already gathered plus the step's column times the overlap
  ``|phi_t & phi_{t+1}|``, not from a third pass.
* Before the scale falls below ``1e-3`` (every ~67 steps at the paper's
  gamma lambda = 0.9025) it is *folded*: ``W += acc E``, ``E *= scale``,
  ``acc = 0``, ``scale = 1``, and trace entries below ``1e-30`` are zeroed, so
  traces never decay into subnormal floats (measured: decaying a 32 x 2049
  trace whose entries had become subnormal took 702 us instead of 42 us, 17x).
  A fold visits only the features whose trace may
  be nonzero (marked when active, unmarked when their trace is all zero), so a
  larger feature memory costs nothing per step. Bounding the scale keeps ``W``
  and ``E`` within ~1e3 of ``w`` and ``e``: rounding stays near 1e-13 of the weights.
* Backends: ``"numba"`` runs a step as one compiled kernel
  (:mod:`app.learning._totd_numba`); ``"numpy"`` does the same operations with
  preallocated buffers and ``out=`` arguments (and, for a few GVFs, the per-GVF
  arithmetic on plain floats). ``"auto"`` (the default) takes numba when it is
  installed and numpy otherwise; the environment variable
  ``DPCC_LEARNER_BACKEND=numpy|numba`` overrides ``"auto"``. Both paths share
  one state, so the backend can be switched between steps; they agree to
  rounding (tested against each other and against the dense equations).
"""

from __future__ import annotations

import os
import warnings
from types import ModuleType
from typing import Literal

import numpy as np

from app.learning import _totd_numpy
from app.learning._totd_layout import (
    ACC,
    DELTA,
    FOLD_EVERY,
    GAMMA,
    GL,
    HAS_V_OLD,
    N_INTS,
    N_VEC_ROWS,
    SCALE,
    SINCE_FOLD,
    V_OLD,
)
from app.learning.outcomes import ideal_outcome, nrmse

__all__ = ["TrueOnlineTD", "ideal_outcome", "nrmse", "gamma_for_horizon", "Backend", "numba_available"]

Backend = Literal["auto", "numpy", "numba"]
_FOLD_BELOW = 1e-3
"""Fold the trace scale into the stored trace before it falls below this: keeps
``W`` and ``E`` within ~1e3 of ``w`` and ``e``, so rounding stays ~1e-13."""
_FEW_GVFS = 4
"""Up to this many GVFs, the numpy path does a step's per-GVF arithmetic on plain floats."""
_ENV_BACKEND = "DPCC_LEARNER_BACKEND"
_numba_module: ModuleType | None | bool = False  # False: not tried yet


def _numba_kernels() -> ModuleType | None:
    """The compiled kernels, or None when numba is not installed (imported once)."""
    global _numba_module
    if _numba_module is False:
        try:
            from app.learning import _totd_numba
            from app.learning._numba_startup import without_scipy_linalg

            try:  # once per process: the first step must not stall
                with without_scipy_linalg():  # (0.15 s less startup; see that module)
                    _totd_numba.warm_up()
            except Exception:
                _totd_numba.warm_up()  # as numba would on its own
        except ImportError:
            _numba_module = None
        except Exception as e:  # numba present but unable to compile here: numpy it is
            warnings.warn(f"numba kernels unavailable ({type(e).__name__}: {e}); using numpy",
                          RuntimeWarning, stacklevel=2)
            _numba_module = None
        else:
            _numba_module = _totd_numba
    return _numba_module  # type: ignore[return-value]


def numba_available() -> bool:
    """True when the compiled kernels can be used (numba installed)."""
    return _numba_kernels() is not None


def resolve_backend(backend: str = "auto") -> Literal["numpy", "numba"]:
    """``"auto"`` -> ``$DPCC_LEARNER_BACKEND`` if set, else numba when installed, else numpy.
    Asking for ``"numba"`` explicitly without numba installed is an error."""
    if backend == "auto":
        backend = os.environ.get(_ENV_BACKEND, "auto").strip().lower() or "auto"
        if backend == "auto":
            return "numba" if numba_available() else "numpy"
    if backend == "numpy":
        return "numpy"
    if backend == "numba":
        if not numba_available():
            raise ImportError("learner backend 'numba' asked for, but numba is not installed or cannot "
                              "compile here (pip install numba, or use backend='numpy')")
        return "numba"
    raise ValueError(f"unknown learner backend {backend!r}; known: auto, numpy, numba")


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
        backend: ``"auto"`` (numba if installed, else numpy; see the module
            docstring), ``"numpy"`` or ``"numba"``.
    """

    def __init__(
        self,
        n_features: int,
        n_gvfs: int,
        alpha: float,
        lam: float,
        gamma: float | np.ndarray,
        w0: np.ndarray | None = None,
        *,
        backend: Backend = "auto",
    ) -> None:
        self.n_features = int(n_features)
        self.n_gvfs = int(n_gvfs)
        self.alpha = float(alpha)
        self.lam = float(lam)
        self.gamma = np.broadcast_to(np.asarray(gamma, dtype=np.float64), (self.n_gvfs,)).copy()
        self._check()
        g = self.n_gvfs
        self._m = np.zeros((self.n_features, 2 * g))  # [W | E], see _totd_layout
        if w0 is not None:
            self._m[:, :g] = np.asarray(w0, dtype=np.float64).reshape(self.n_features, g)
        self._vec = np.zeros((N_VEC_ROWS, g))
        self._vec[SCALE] = 1.0
        self._ints = np.zeros(N_INTS, dtype=np.int64)
        self._marks = np.zeros((2, self.n_features), dtype=np.uint8)
        self._rows = np.empty((0, 2 * g))
        """Gather buffer of the numpy path (grown to the largest active set seen)."""
        self.backend = backend
        self._schedule()

    @property
    def backend(self) -> Literal["numpy", "numba"]:
        """The path the steps take; may be switched between steps (the state is shared)."""
        return self._backend

    @backend.setter
    def backend(self, value: str) -> None:
        self._backend = resolve_backend(value)
        self._nb = _numba_kernels() if self._backend == "numba" else None

    def _schedule(self) -> None:
        """Precompute gamma*lambda and how many decays the scale may take before a fold."""
        gl = self.gamma * self.lam
        self._vec[GAMMA] = self.gamma
        self._vec[GL] = gl
        g = float(gl.min())
        # The largest k with g**k >= _FOLD_BELOW (0 when g == 0: fold every step).
        self._ints[FOLD_EVERY] = 0 if g <= 0.0 else int(np.log(_FOLD_BELOW) / np.log(g))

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
        into ``W``: one pass over the features with a live trace)."""
        self._materialize()
        return self._m[:, : self.n_gvfs]

    @property
    def e(self) -> np.ndarray:
        """The eligibility trace ``e_t`` of eq. 3, shape ``(n_features, n_gvfs)`` (a copy)."""
        return self._m[:, self.n_gvfs :] * self._vec[SCALE]

    @property
    def delta(self) -> np.ndarray:
        """TD error of the last update (eq. 2), one per GVF (a copy)."""
        return self._vec[DELTA].copy()

    @delta.setter
    def delta(self, value: np.ndarray) -> None:
        """Set the last TD error (a learner cloned from a checkpoint reports its source's)."""
        v = np.asarray(value, dtype=np.float64)
        if v.shape != (self.n_gvfs,):
            raise ValueError(f"delta of shape {v.shape}, expected ({self.n_gvfs},)")
        self._vec[DELTA] = v

    @property
    def v_old(self) -> np.ndarray | None:
        """``w_{t-1}^T phi_t`` for the next update (None at the start of a stream; a copy)."""
        return self._vec[V_OLD].copy() if self._ints[HAS_V_OLD] else None

    def reset_traces(self) -> None:
        """Zero the traces and forget ``w_{t-1}^T phi_t`` (start of a new stream)."""
        self._materialize()
        self._m[:, self.n_gvfs :] = 0.0
        self._marks[0].fill(0)
        self._vec[SCALE] = 1.0
        self._ints[SINCE_FOLD] = 0
        self._ints[HAS_V_OLD] = 0

    def _rows_for(self, n: int) -> np.ndarray:
        if self._rows.shape[0] < n:
            self._rows = np.empty((max(n, 2 * self._rows.shape[0]), 2 * self.n_gvfs))
        return self._rows

    def predict(self, active: np.ndarray, *, assume_unique: bool = False,
                out: np.ndarray | None = None) -> np.ndarray:
        """``w^T phi`` for the binary ``phi`` whose ones are at ``active`` (duplicates count once)."""
        active = np.unique(active) if not assume_unique else active
        if out is None:
            out = np.empty(self.n_gvfs)
        if self._nb is not None:
            self._nb.predict(self._m, self._vec, active, out)
        else:
            _totd_numpy.predict(self._m, self._vec, active, out, self._rows_for(active.shape[0]))
        return out

    def update(
        self,
        active: np.ndarray,
        cumulant: np.ndarray,
        active_next: np.ndarray,
        *,
        assume_unique: bool = False,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """One step of eqs. 2-4 from ``phi_t`` to ``phi_{t+1}``.

        Args:
            active: indices of the ones of ``phi_t`` (a set: duplicates count once),
                each in ``[0, n_features)``.
            cumulant: ``c_{t+1}``, shape ``(n_gvfs,)``.
            active_next: indices of the ones of ``phi_{t+1}``.
            assume_unique: skip de-duplication when the caller guarantees it.
            out: where to write the predictions (a new array if None).

        Returns:
            The predictions ``P_{t+1} = w_{t+1}^T phi_{t+1}``, shape ``(n_gvfs,)``.
        """
        same = active_next is active  # the arm at rest: the feature cache hands back the same array
        if not assume_unique:
            active = np.unique(active)
            active_next = active if same else np.unique(active_next)
        c = np.asarray(cumulant, dtype=np.float64)
        if out is None:
            out = np.empty(self.n_gvfs)
        nb = self._nb
        if nb is not None:
            nb.step(self._m, self._vec, self._ints, self._marks, active, active_next, c,
                    self.alpha, same, out)
            return out
        if c.shape != (self.n_gvfs,):
            raise ValueError(f"cumulant of shape {c.shape}, expected ({self.n_gvfs},)")
        if self.n_gvfs <= _FEW_GVFS and self._ints[SINCE_FOLD] < self._ints[FOLD_EVERY]:
            _totd_numpy.step_few(self._m, self._vec, self._ints, self._marks, active, active_next, c,
                                 self.alpha, same, out)
        else:
            rows = self._rows_for(max(active.shape[0], active_next.shape[0]))
            _totd_numpy.step(self._m, self._vec, self._ints, self._marks, active, active_next, c,
                             self.alpha, same, out, rows)
        return out

    def _materialize(self) -> None:
        """Fold the deferred ``delta e`` terms into the weights: ``W += acc E``, ``acc = 0``."""
        (self._nb or _totd_numpy).materialize(self._m, self._vec, self._marks)

    def _fold(self) -> None:
        """Materialise the weights, fold the scale into the stored trace and zero
        entries too small to matter (never subnormal)."""
        (self._nb or _totd_numpy).fold(self._m, self._vec, self._marks, np.ones(self.n_gvfs))
        self._ints[SINCE_FOLD] = 0

    # -- checkpoint support -------------------------------------------------
    def state_dict(self) -> dict[str, np.ndarray]:
        """Arrays that fully determine future updates (for checkpoints).

        Folds first, so this learner continues from exactly the state a learner
        loaded from the result starts in (a resumed run repeats it bit for bit).
        """
        self._fold()
        v_old = self.v_old
        return {
            "w": self.w.copy(),  # (n_features, n_gvfs)
            "e": self.e,
            "gamma": self.gamma.copy(),
            "alpha": np.array(self.alpha),
            "lam": np.array(self.lam),
            "v_old": np.full(self.n_gvfs, np.nan) if v_old is None else v_old,
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` output; shapes must match."""
        w = np.asarray(state["w"], dtype=np.float64)
        if w.shape != (self.n_features, self.n_gvfs):
            raise ValueError(f"weights of shape {w.shape} do not fit a learner of shape "
                             f"{(self.n_features, self.n_gvfs)}")
        self.set_params(alpha=float(state["alpha"]), lam=float(state["lam"]), gamma=state["gamma"])
        g = self.n_gvfs
        e = np.asarray(state["e"], dtype=np.float64)
        self._m[:, :g] = w
        self._m[:, g:] = e
        self._marks[0] = (self._m[:, g:] != 0.0).any(axis=1)
        self._vec[ACC] = 0.0
        self._vec[SCALE] = 1.0
        self._ints[SINCE_FOLD] = 0
        v_old = np.asarray(state["v_old"], dtype=np.float64)
        has = not np.isnan(v_old).any()
        self._ints[HAS_V_OLD] = int(has)
        if has:
            self._vec[V_OLD] = v_old
