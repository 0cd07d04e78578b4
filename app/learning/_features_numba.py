"""Compiled (numba) kernel of :class:`app.learning.features.FeatureVector`.

One call does what the plain-Python path does: normalise the angles, advance
their traces, quantise, and (only when a quantum changed) hash the tiles through
the tile coder's lookup table, sort and de-duplicate them and append the bias.
The same IEEE operations and the same hash, so the indices are identical
(tested). Imported only when numba is installed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# fstate: [lo (n), span (n), traces (n), traces valid, decay, 1 - decay, quanta per unit]
# istate: [q_max, hash shift (-1: not a power-of-two memory), memory size, bias index,
#          last quanta (2n, -1 = none), table row offset per input dimension (2n)]
# table: the tile coder's lookup table, (2n (q_max + 1), n_tilings), plus its salts as a last row
# (few arguments: each costs numba's dispatcher a type check and an unboxing per call).
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


@njit(cache=True, nogil=True, boundscheck=False)
def _mix64(h: np.uint64) -> np.uint64:
    h = h ^ (h >> np.uint64(30))
    h = h * _M1
    h = h ^ (h >> np.uint64(27))
    h = h * _M2
    return h ^ (h >> np.uint64(31))


@njit(cache=True, nogil=True, boundscheck=False)
def features(q: np.ndarray, fstate: np.ndarray, istate: np.ndarray, table: np.ndarray,
             out: np.ndarray) -> int:
    """Advance the traces with the angles ``q``; write the sorted unique active
    indices (bias last) into ``out`` and return how many, or -1 when every quantum
    is as in the last call (same tiles: the caller reuses its last set)."""
    n = q.shape[0]
    key = istate[4 : 4 + 2 * n]
    q_rows = istate[4 + 2 * n : 4 + 4 * n]
    salt = table[table.shape[0] - 1]
    valid = fstate[3 * n] != 0.0
    decay, one_minus, qscale = fstate[3 * n + 1], fstate[3 * n + 2], fstate[3 * n + 3]
    q_max = istate[0]
    changed = False
    for i in range(n):
        x = (q[i] - fstate[i]) / fstate[n + i]
        if not x > 0.0:  # NaN -> 0: never index outside memory
            x = 0.0
        elif x > 1.0:
            x = 1.0
        tr = decay * fstate[2 * n + i] + one_minus * x if valid else x
        fstate[2 * n + i] = tr
        qu = int(x * qscale)
        qt = min(int(tr * qscale), q_max)
        if key[i] != qu or key[n + i] != qt:
            changed = True
            key[i] = qu
            key[n + i] = qt
    fstate[3 * n] = 1.0
    if not changed:
        return -1
    n_tilings = salt.shape[0]
    n_dims = key.shape[0]
    shift = istate[1]
    memory = np.uint64(istate[2])
    for t in range(n_tilings):
        h = np.uint64(0)
        for d in range(n_dims):
            h += table[key[d] + q_rows[d], t]
        h ^= salt[t]
        if shift >= 0:
            out[t] = np.int64((h * _GOLDEN) >> np.uint64(shift))
        else:
            out[t] = np.int64(_mix64(h) % memory)
    out[n_tilings] = istate[3]  # the bias: the largest index, last after sorting
    out.sort()
    k = 1
    for r in range(1, n_tilings + 1):
        if out[r] != out[k - 1]:
            out[k] = out[r]
            k += 1
    return k


def warm_up() -> None:
    """Load (or compile) the kernel before the first real step needs it."""
    fstate = np.array([0.0, 1.0, 0.0, 0.0, 0.99, 0.01, 1.0])
    istate = np.array([1, 63, 2, 2, -1, -1, 0, 2], dtype=np.int64)
    table = np.zeros((5, 1), dtype=np.uint64)
    features(np.zeros(1), fstate, istate, table, np.empty(2, dtype=np.int64))
