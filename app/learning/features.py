"""The paper's feature vector: bias + tile coding of joint angles and their traces.

Sherstan et al. (2015), sec. II: "a single bias unit and a 4-dimensional
tile-coding of shoulder angle, elbow angle, and decaying traces of the same,
with a decay rate of 0.99. Angles were normalized over the effective joint
range. [...] 100 coarse tilings with width 1 were hashed to a memory size of
2048, for a total feature vector size of 2049 with 101 active features per
step."

For ``n`` joints the tile coder sees ``2 n`` inputs: the normalised angles
``u_t = (theta_t - lo) / (hi - lo)`` and their exponentially decaying traces

    tr_t = decay * tr_{t-1} + (1 - decay) * u_t,

which stay in [0, 1] and carry where the arm has recently been (direction of
motion). Feature ``memory_size`` is the bias, always active.

Collisions: when two tilings hash to the same slot in one step, that feature is
1 (binary features, as in the paper), so fewer than ``n_tilings + 1`` indices
may be active. The learning rate stays ``alpha / n_active_nominal`` with the
nominal count, as the paper used a fixed rate.

Speed: with numba installed (see :func:`app.learning.gvf.resolve_backend`) one
compiled call does a step; otherwise plain floats and numpy. Either way a step
whose quanta are all unchanged (the arm at rest or slow) hands back the previous
array, and no step costs anything that grows with ``memory_size`` (the
de-duplication sorts the ~100 indices instead of scanning a flag per feature
once the memory is large), so ``memory_size=16384`` costs what 2048 does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.learning.gvf import Backend, resolve_backend
from app.learning.tiles import TileCoder

__all__ = ["FeatureConfig", "FeatureVector"]


@dataclass(frozen=True)
class FeatureConfig:
    """Settings of the joint-angle feature vector (paper defaults)."""

    n_tilings: int = 100
    """Number of tilings (active tiles per step)."""
    memory_size: int = 2048
    """Hash memory; the feature vector has ``memory_size + 1`` entries (bias last)."""
    width: float = 1.0
    """Tile width in normalised units (1 = coarse tilings)."""
    trace_decay: float = 0.99
    """Decay of the angle traces."""
    seed: int = 0
    """Hash salt."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.trace_decay < 1.0:
            raise ValueError(f"trace_decay must be in [0, 1), got {self.trace_decay!r}")


_FLAGS_UP_TO = 4097


class FeatureVector:
    """Stateful feature construction for ``n_joints`` joints.

    The object holds only the decaying traces; ``reset`` and the ``traces``
    attribute make that state explicit for checkpoints.
    """

    def __init__(
        self, lo_rad: np.ndarray, hi_rad: np.ndarray, config: FeatureConfig = FeatureConfig(),
        *, backend: Backend = "auto",
    ) -> None:
        self.lo = np.asarray(lo_rad, dtype=np.float64).copy()
        self.hi = np.asarray(hi_rad, dtype=np.float64).copy()
        if self.lo.shape != self.hi.shape or self.lo.ndim != 1:
            raise ValueError("lo_rad and hi_rad must be 1-D arrays of equal length")
        if not np.all(self.hi > self.lo):
            raise ValueError("each joint range must have hi > lo")
        self.config = config
        self.n_joints = self.lo.size
        self.coder = TileCoder(
            2 * self.n_joints, config.n_tilings, config.memory_size,
            width=config.width, seed=config.seed,
        )
        self.n_features = config.memory_size + 1
        self.bias_index = config.memory_size
        self.n_active_nominal = config.n_tilings + 1
        self._span = self.hi - self.lo
        # The per-step arithmetic is on 2 n_joints numbers: plain floats cost far
        # less than numpy calls at that size and give the same IEEE results.
        self._lo_f = self.lo.tolist()
        self._span_f = self._span.tolist()
        self._decay = float(config.trace_decay)
        self._one_minus_decay = 1.0 - self._decay
        self._qscale = self.coder.n_tilings / self.coder.width
        self._q_max = int(1.0 * self._qscale)
        # Up to this size a flag per feature de-duplicates fastest; beyond it, sorting.
        self._flags = np.zeros(self.n_features, dtype=bool) if self.n_features <= _FLAGS_UP_TO else None
        self._last_key: tuple[int, ...] | None = None
        self._last_active = np.empty(0, dtype=np.int64)
        self._last_active.flags.writeable = False
        self._spare: np.ndarray | None = None
        """An index buffer a compiled call did not use (:meth:`_adopt`; reused next step)."""
        self._tr: list[float] | None = None
        self._nb = None
        self._q_shape = (self.n_joints,)
        if resolve_backend(backend) == "numba" and self.coder._table is not None:
            from app.learning import _totd_numba  # warmed up by resolve_backend

            n = self.n_joints
            self._nb = _totd_numba.features
            self._fstate = np.zeros(3 * n + 4)
            self._fstate[:n], self._fstate[n : 2 * n] = self.lo, self._span
            self._fstate[3 * n + 1 :] = (self._decay, self._one_minus_decay, self._qscale)
            shift = -1 if self.coder._shift is None else int(self.coder._shift)
            self._istate = np.concatenate((
                [self._q_max, shift, config.memory_size, self.bias_index],
                np.full(2 * n, -1), self.coder._q_rows)).astype(np.int64)
            self._key = self._istate[4 : 4 + 2 * n]  # the last quanta (-1: none yet)
            self._nb_args = (self._fstate, self._istate,
                             np.vstack((self.coder._table, self.coder._salt[None, :])))

    @property
    def backend(self) -> str:
        """``"numba"`` (one compiled call per step) or ``"numpy"``."""
        return "numpy" if self._nb is None else "numba"

    @property
    def traces(self) -> np.ndarray | None:
        """The decaying traces of the normalised angles (None before the first call)."""
        if self._nb is not None:
            n = self.n_joints
            return self._fstate[2 * n : 3 * n].copy() if self._fstate[3 * n] else None
        return None if self._tr is None else np.array(self._tr)

    @traces.setter
    def traces(self, value: np.ndarray | None) -> None:
        self._tr = None if value is None else np.asarray(value, dtype=np.float64).reshape(self.n_joints).tolist()
        self._last_key = None
        if self._nb is not None:
            n = self.n_joints
            self._fstate[3 * n] = 0.0 if self._tr is None else 1.0
            if self._tr is not None:
                self._fstate[2 * n : 3 * n] = self._tr
            self._key.fill(-1)

    def normalise(self, angles_rad: np.ndarray) -> np.ndarray:
        """Angles mapped to [0, 1] over each joint's effective range (clipped)."""
        u = (np.asarray(angles_rad, dtype=np.float64) - self.lo) / self._span
        return np.fmin(np.fmax(u, 0.0), 1.0)  # NaN -> 0: never index outside memory

    def _normalise_f(self, angles_rad: np.ndarray) -> list[float]:
        """:meth:`normalise` in plain floats (NaN -> 0, as there)."""
        out = []
        for a, lo, span in zip(angles_rad.tolist(), self._lo_f, self._span_f, strict=True):
            x = (a - lo) / span
            out.append(0.0 if not x > 0.0 else (1.0 if x > 1.0 else x))
        return out

    def reset(self, angles_rad: np.ndarray | None = None) -> None:
        """Forget the traces; the next call starts them at the current angles."""
        self.traces = None if angles_rad is None else self.normalise(angles_rad)

    def _adopt(self, buf: np.ndarray, k: int) -> np.ndarray:
        """The active set a compiled kernel wrote into ``buf``: its first ``k`` indices,
        made read-only and kept as the last set; ``k < 0``: the tiles did not change, the
        last set stands and ``buf`` is kept as scratch for the next compiled call
        (:func:`app.learning.fused.learn_angles`)."""
        if k < 0:
            self._spare = buf
            return self._last_active
        self._spare = None
        active = buf if k == buf.shape[0] else buf[:k]
        active.setflags(write=False)  # (half the cost of flags.writeable = False)
        self._last_active = active
        return active

    def __call__(self, angles_rad: np.ndarray) -> np.ndarray:
        """Advance the traces with ``angles_rad`` and return the active indices.

        Returns a sorted array of unique feature indices (bias included), read-only:
        the same array again while the tiles do not change.
        """
        if self._nb is not None:
            out = np.empty(self.n_active_nominal, dtype=np.int64)
            q = np.asarray(angles_rad, dtype=np.float64)
            if q.shape != self._q_shape:
                q = q.reshape(self._q_shape)
            return self._adopt(out, self._nb(q, *self._nb_args, out))
        u = self._normalise_f(np.asarray(angles_rad, dtype=np.float64).reshape(self.n_joints))
        if self._tr is None:
            tr = u
        else:
            d, c = self._decay, self._one_minus_decay
            tr = [d * t + c * x for t, x in zip(self._tr, u, strict=True)]
        self._tr = tr
        # The tile coder's quantize() on [u, tr]: both are in [0, 1] (tr up to
        # rounding, hence the min), x >= 0, so int() truncation is floor.
        qs, q_max = self._qscale, self._q_max
        key = tuple([int(x * qs) for x in u] + [min(int(x * qs), q_max) for x in tr])
        if key == self._last_key:
            # Same quanta, same tiles: the arm at rest or moving slowly (common).
            return self._last_active
        idx = self.coder.indices_of_quanta(np.array(key, dtype=np.int64))
        flags = self._flags
        if flags is not None:
            flags[:] = False
            flags[idx] = True
            flags[self.bias_index] = True
            active = flags.nonzero()[0]  # sorted, unique
        else:
            a = np.append(idx, self.bias_index)
            a.sort()
            keep = np.empty(a.shape[0], dtype=bool)
            keep[0] = True
            np.not_equal(a[1:], a[:-1], out=keep[1:])
            active = a[keep]
        active.flags.writeable = False  # shared between calls: nobody may edit it
        self._last_key, self._last_active = key, active
        return active
