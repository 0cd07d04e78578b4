"""How often the learner has seen the current state: counts over active tiles.

A count per feature of a (finer) tile coding, incremented for every active feature
at every learning step, optionally decayed so that old experience fades:

    n_i <- decay * n_i + 1[i active]          (decay applied lazily, per step)

and the familiarity of a state is the mean count of its active features,
``nbar(s) = mean_{i in active(s)} n_i``: the number of times, in effect, that a state
sharing its tiles was visited. A confidence is then ``f(nbar)`` (the strategies use
``1 - exp(-nbar / n0)``). The paper's own features are too coarse for this (100
tilings of width 1: each tile covers half of every input's range, so every count
grows everywhere), hence :class:`VisitCounter` owns a finer coder of the same inputs
(normalised angles and their decaying traces).

Lazy decay: counts are stored divided by ``decay^t`` (``n = s * N``, ``s = decay^t``),
so a step touches only the active entries; ``N`` is rescaled before ``s`` underflows.
"""

from __future__ import annotations

import numpy as np

from app.learning.tiles import TileCoder

__all__ = ["VisitCounter"]


class VisitCounter:
    """Visit counts over a tile coding of ``n_dims`` inputs in ``[0, 1]``.

    Args:
        n_dims: inputs (the session: normalised angles and their traces, ``2 n_joints``).
        n_tilings: tilings of the counting coder.
        width: tile width in normalised units.
        memory_size: hash memory of the counting coder.
        decay: per-step decay of every count (1 = plain counts).
        seed: hash salt.
    """

    def __init__(self, n_dims: int, *, n_tilings: int = 8, width: float = 0.25, memory_size: int = 8192,
                 decay: float = 1.0, seed: int = 7) -> None:
        if not 0.0 < decay <= 1.0:
            raise ValueError(f"decay must be in (0, 1], got {decay!r}")
        self.coder = TileCoder(n_dims, n_tilings, memory_size, width=width, seed=seed)
        self.decay = float(decay)
        self._n = np.zeros(memory_size)
        self._scale = 1.0

    def active(self, x: np.ndarray) -> np.ndarray:
        """The counting coder's active tiles for input ``x`` (one per tiling)."""
        return self.coder.indices(x)

    def update(self, active: np.ndarray) -> None:
        """One step: decay everything, count the active tiles once each."""
        if self.decay < 1.0:
            self._scale *= self.decay
            if self._scale < 1e-100:
                self._n *= self._scale
                self._scale = 1.0
        self._n[np.unique(active)] += 1.0 / self._scale

    def mean_count(self, active: np.ndarray) -> float:
        """``nbar``: the mean (decayed) count of the active tiles."""
        return float(self._n[active].mean()) * self._scale

    def counts(self) -> np.ndarray:
        return self._n * self._scale

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"counts": self.counts(), "decay": np.array(self.decay)}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        n = np.asarray(state["counts"], dtype=np.float64)
        if n.shape != self._n.shape:
            raise ValueError(f"visit counts of shape {n.shape} do not fit {self._n.shape}")
        self._n = n.copy()
        self._scale = 1.0
        self.decay = float(state["decay"])
