"""Compiled (numba) kernels of :class:`app.learning.gvf.TrueOnlineTD` and of the
feature vector (:class:`app.learning.features.FeatureVector`).

The learner's kernels use the same equations and the same deferred representation
as the numpy path (``w = W + acc E``, ``e = scale E``; see :mod:`app.learning.gvf`),
fused into one pass per step over the rows of the active features of the
``(n_features, 2 n_gvfs)`` array ``m = [W | E]``:

1. gather the row sums of ``m`` over ``phi_t`` and over ``phi_{t+1}``;
2. per GVF, eqs. 2-4 on those sums (a handful of flops);
3. add the step's column ``[alpha (v_old - v) - acc inc | inc]`` to the rows of
   ``phi_t`` (a read-modify-write of the active rows);
4. the prediction ``w_{t+1}^T phi_{t+1}`` from the sums of step 1 plus the
   column times ``|phi_t & phi_{t+1}|`` (no third pass; on a fold step, a fresh
   gather).

:func:`features` is the feature vector's step (the same IEEE operations and hash
as its plain-Python path) and :func:`features_step` runs it and a learner step in
one call: the session's step, where numba's per-call cost (a type check and an
unboxing per argument, about 0.1 us each) is most of the time at 2 GVFs.

Nothing is allocated per step: the sums and the column live in rows of ``vec``.
Imported only when numba is installed; :mod:`app.learning.gvf` falls back to
numpy otherwise. ``cache=True`` keeps the compiled code on disk, so only the
first run on a machine pays the compilation (a few seconds). numba's cache
notices edits to this file only: the kernels that call each other live here
together, and an edit to the constants of :mod:`app.learning._totd_layout` needs
the ``__pycache__/_totd_numba*.nb*`` files deleted.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from app.learning._numba_startup import light_cache_loads
from app.learning._totd_layout import (
    ACC,
    COL,
    DELTA,
    FOLD_EVERY,
    GAMMA,
    GL,
    HAS_V_OLD,
    SCALE,
    SINCE_FOLD,
    SN,
    V_OLD,
    ZERO_BELOW,
    S,
    T1,
)

# fstate: [lo (n), span (n), traces (n), traces valid, decay, 1 - decay, quanta per unit]
# istate: [q_max, hash shift (-1: not a power-of-two memory), memory size, bias index,
#          last quanta (2n, -1 = none), table row offset per input dimension (2n)]
# table: the tile coder's lookup table, (2n (q_max + 1), n_tilings), plus its salts as a last row
# (few arguments: each costs numba's dispatcher a type check and an unboxing per call).
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_DEBRUIJN = np.uint64(0x03F79D71B4CB0A89)
"""A de Bruijn sequence: the top 6 bits of ``(1 << i) * _DEBRUIJN`` differ for every i."""
_DEBRUIJN_POS = np.zeros(64, dtype=np.int64)
for _i in range(64):
    _DEBRUIJN_POS[((0x03F79D71B4CB0A89 << _i) % 2**64) >> 58] = _i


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
    # The keys, a table row per input dimension at a time (contiguous, vectorised).
    h = table[key[0] + q_rows[0]].copy()
    for d in range(1, n_dims):
        row = table[key[d] + q_rows[d]]
        for t in range(n_tilings):
            h[t] += row[t]
    n_words = (istate[2] >> 6) + 1
    if n_words > 4 * n_tilings:  # a memory far larger than the active set: sort the indices
        for t in range(n_tilings):
            x = h[t] ^ salt[t]
            out[t] = np.int64((x * _GOLDEN) >> np.uint64(shift) if shift >= 0 else _mix64(x) % memory)
        out[n_tilings] = istate[3]  # the bias: the largest index, last after sorting
        out.sort()
        k = 1
        for r in range(1, n_tilings + 1):
            if out[r] != out[k - 1]:
                out[k] = out[r]
                k += 1
        return k
    # Sorted and de-duplicated through a bitmap of the memory (bias included): a bit
    # per feature (33 words for the paper's 2049, 257 for 16,385), then the set bits
    # in order; 3-4x faster than sorting the ~100 indices.
    bits = np.zeros(n_words, dtype=np.uint64)
    one = np.uint64(1)
    for t in range(n_tilings):
        x = h[t] ^ salt[t]
        slot = (x * _GOLDEN) >> np.uint64(shift) if shift >= 0 else _mix64(x) % memory
        bits[slot >> np.uint64(6)] |= one << (slot & np.uint64(63))
    b = np.uint64(istate[3])  # the bias: the largest index, last
    bits[b >> np.uint64(6)] |= one << (b & np.uint64(63))
    k = 0
    zero = np.uint64(0)
    for wi in range(n_words):
        w = bits[wi]
        base = wi * 64
        while w != zero:
            low = w & (zero - w)  # the lowest set bit
            out[k] = base + _DEBRUIJN_POS[(low * _DEBRUIJN) >> np.uint64(58)]
            k += 1
            w ^= low
    return k


@njit(cache=True, nogil=True, boundscheck=False)
def _gather(m: np.ndarray, idx: np.ndarray, out: np.ndarray) -> None:
    """``out = sum_i m[idx[i]]`` (rows of a C-contiguous 2-D array)."""
    n_cols = out.shape[0]
    if n_cols == 4:  # the paper's 2 GVFs: sums in registers, 2x faster (the same additions in order)
        a0 = a1 = a2 = a3 = 0.0
        for r in range(idx.shape[0]):
            i = idx[r]
            a0 += m[i, 0]
            a1 += m[i, 1]
            a2 += m[i, 2]
            a3 += m[i, 3]
        out[0], out[1], out[2], out[3] = a0, a1, a2, a3
        return
    out[:] = 0.0
    for r in range(idx.shape[0]):
        row = m[idx[r]]
        for c in range(n_cols):
            out[c] += row[c]


@njit(cache=True, nogil=True, boundscheck=False)
def materialize(m: np.ndarray, vec: np.ndarray, marks: np.ndarray) -> None:
    """``W += acc E`` on the rows whose trace may be nonzero, then ``acc = 0``."""
    g = vec.shape[1]
    acc = vec[ACC]
    nonzero = False
    for j in range(g):
        if acc[j] != 0.0:
            nonzero = True
    if not nonzero:
        return
    live = marks[0]
    for i in range(m.shape[0]):
        if live[i]:
            row = m[i]
            for j in range(g):
                row[j] += acc[j] * row[g + j]
    acc[:] = 0.0


@njit(cache=True, nogil=True, boundscheck=False)
def fold(m: np.ndarray, vec: np.ndarray, marks: np.ndarray, decay: np.ndarray) -> None:
    """Materialise, fold ``scale * decay`` into ``E``, zero entries below 1e-30 and
    unmark rows whose trace became all zero. Touches only marked rows, so its cost
    follows the number of recently active features, not ``n_features``."""
    materialize(m, vec, marks)
    g = vec.shape[1]
    scale = vec[SCALE]
    live = marks[0]
    for j in range(g):
        scale[j] *= decay[j]
    for i in range(m.shape[0]):
        if live[i]:
            row = m[i]
            any_left = False
            for j in range(g):
                x = row[g + j] * scale[j]
                if abs(x) < ZERO_BELOW:
                    x = 0.0
                else:
                    any_left = True
                row[g + j] = x
            if not any_left:
                live[i] = 0
    scale[:] = 1.0


@njit(cache=True, nogil=True, boundscheck=False)
def _check_indices(idx: np.ndarray, n: int) -> None:
    for r in range(idx.shape[0]):
        i = idx[r]
        if i < 0 or i >= n:
            raise IndexError("feature index out of range")


@njit(cache=True, nogil=True, boundscheck=False)
def step(m: np.ndarray, vec: np.ndarray, ints: np.ndarray, marks: np.ndarray,
         active: np.ndarray, active_next: np.ndarray, cumulant: np.ndarray,
         alpha: float, same: bool, out: np.ndarray) -> None:
    """One step of eqs. 2-4 (see the module docstring); predictions into ``out``."""
    n_features = m.shape[0]
    g = vec.shape[1]
    if cumulant.shape[0] != g or out.shape[0] != g:
        raise ValueError("cumulant and out need one entry per GVF")
    _check_indices(active, n_features)
    flat = vec.reshape(vec.size)
    s = flat[S * g:(S + 2) * g]
    sn = flat[SN * g:(SN + 2) * g]
    col = flat[COL * g:(COL + 2) * g]
    _gather(m, active, s)
    if same:
        sn[:] = s
    else:
        _check_indices(active_next, n_features)
        _gather(m, active_next, sn)
    acc, scale, v_old, delta = vec[ACC], vec[SCALE], vec[V_OLD], vec[DELTA]
    gamma, gl = vec[GAMMA], vec[GL]
    has_old = ints[HAS_V_OLD] != 0
    folding = ints[SINCE_FOLD] >= ints[FOLD_EVERY]
    # (2) with the weights before the step; v_old of the next step is w_t^T phi_{t+1}.
    for j in range(g):
        a = acc[j]
        v = s[j] + a * s[g + j]  # w_t^T phi_t
        v_next = sn[j] + a * sn[g + j]  # w_t^T phi_{t+1}
        vo = v_old[j] if has_old else v  # w_{t-1}^T phi_t
        delta[j] = cumulant[j] + gamma[j] * v_next - vo
        col[j] = alpha * (vo - v)  # (4), the phi term (before the compensation)
        col[g + j] = s[g + j] * scale[j]  # e_{t-1}^T phi_t, kept here until (3)
        v_old[j] = v_next
    if folding:
        fold(m, vec, marks, gl)
        ints[SINCE_FOLD] = 0
    else:
        for j in range(g):
            scale[j] *= gl[j]
        ints[SINCE_FOLD] += 1
    for j in range(g):
        # (3): E[phi_t] += inc; (4): -acc inc keeps w = W + acc E; delta e -> acc.
        inc = alpha * (1.0 - gl[j] * col[g + j]) / scale[j]
        col[j] -= acc[j] * inc
        col[g + j] = inc
        acc[j] += delta[j] * scale[j]
    live, hit = marks[0], marks[1]
    if g == 2:  # as in _gather: the column in registers
        c0, c1, c2, c3 = col[0], col[1], col[2], col[3]
        for r in range(active.shape[0]):
            i = active[r]
            m[i, 0] += c0
            m[i, 1] += c1
            m[i, 2] += c2
            m[i, 3] += c3
            live[i] = 1
            hit[i] = 1
    else:
        for r in range(active.shape[0]):
            i = active[r]
            row = m[i]
            for c in range(2 * g):
                row[c] += col[c]
            live[i] = 1
            hit[i] = 1
    if folding:  # the sums of step 1 predate the fold: gather afresh
        _gather(m, active_next, sn)
        for j in range(g):
            out[j] = sn[j] + acc[j] * sn[g + j]
    else:
        k = 0
        for r in range(active_next.shape[0]):
            k += hit[active_next[r]]
        for j in range(g):
            out[j] = (sn[j] + k * col[j]) + acc[j] * (sn[g + j] + k * col[g + j])
    for r in range(active.shape[0]):
        hit[active[r]] = 0
    ints[HAS_V_OLD] = 1


@njit(cache=True, nogil=True, boundscheck=False)
def predict(m: np.ndarray, vec: np.ndarray, active: np.ndarray, out: np.ndarray) -> None:
    """``out = w^T phi`` for the binary ``phi`` with ones at ``active`` (unique)."""
    g = vec.shape[1]
    _check_indices(active, m.shape[0])
    flat = vec.reshape(vec.size)
    s = flat[S * g:(S + 2) * g]
    _gather(m, active, s)
    acc = vec[ACC]
    for j in range(g):
        out[j] = s[j] + acc[j] * s[g + j]


@njit(cache=True, nogil=True, boundscheck=False)
def features_step(q: np.ndarray, fstate: np.ndarray, istate: np.ndarray, table: np.ndarray,
                  buf: np.ndarray, last: np.ndarray, prev: np.ndarray, m: np.ndarray, vec: np.ndarray,
                  ints: np.ndarray, marks: np.ndarray, gain: np.ndarray, alpha: float, learn: bool,
                  prev_is_last: bool, out: np.ndarray) -> int:
    """:func:`features` of the angles ``q`` into ``buf``, then either one :func:`step`
    from ``prev`` to the new features with cumulant ``gain * q`` (``learn``) or a
    :func:`predict` of them; predictions into ``out``. Returns what :func:`features`
    returns (-1: the features are ``last``, unchanged). One call instead of two: the
    session's step (see :func:`app.learning.fused.learn_angles`)."""
    n = q.shape[0]
    g = vec.shape[1]
    if fstate.shape[0] != 3 * n + 4 or gain.shape[0] != g or n < g:
        raise ValueError("angles, gain and features do not fit")
    k = features(q, fstate, istate, table, buf)
    n_act = k
    if k < 0:  # unchanged: the last set (copied: one array type for both cases)
        n_act = last.shape[0]
        for r in range(n_act):
            buf[r] = last[r]
    act = buf[:n_act]
    if learn:
        c = vec[T1]
        for j in range(g):
            c[j] = gain[j] * q[j]
        step(m, vec, ints, marks, prev, act, c, alpha, prev_is_last and k < 0, out)
    else:
        predict(m, vec, act, out)
    return k


light_cache_loads(globals())  # (load from the cache without numba's whole target)


def warm_up(learner: bool = False) -> None:
    """Load (or compile) the kernels for the argument types the session uses, so the
    first real step does not pay for it (a live loop's first tick would be late).

    The first kernel loaded initialises numba's runtime (~0.08 s, not its whole CPU
    target: :func:`~app.learning._numba_startup.light_cache_loads`); each further
    one, from the on-disk cache, a few ms. The session's step needs only
    :func:`features` and :func:`features_step`; the learner's own kernels
    (:func:`step`, :func:`predict`, :func:`fold`; ``learner=True``) load at their
    first call otherwise (a strategy's bank, adaptive switching: a few ms once, within
    a tick), instead of in every process (~0.05 s, 2-3% of a headless session)."""
    ints = np.array([0, 5, 0], dtype=np.int64)
    marks = np.zeros((2, 4), dtype=np.uint8)
    if learner:
        m = np.zeros((4, 2))
        vec = np.zeros((14, 1))
        vec[1] = 1.0
        vec[5] = 0.5
        out = np.empty(1)
        # Index arrays come read-only (the feature vector's) or writable (a checkpoint's
        # previous features, tests): each mix is its own compiled variant.
        for wa in (True, False):
            for wb in (True, False):
                a, b = np.array([0, 1]), np.array([1, 2])
                a.flags.writeable, b.flags.writeable = wa, wb
                step(m, vec, ints, marks, a, b, np.zeros(1), 0.1, False, out)
            predict(m, vec, a, out)
        fold(m, vec, marks, np.ones(1))
    # features and features_step: the session's 2 joints x 2 GVFs, on a tiny coder.
    fstate = np.array([0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.99, 0.01, 1.0])
    istate = np.array([1, 63, 2, 2, -1, -1, -1, -1, 0, 2, 4, 6], dtype=np.int64)
    table = np.zeros((9, 1), dtype=np.uint64)
    features(np.zeros(2), fstate, istate, table, np.empty(2, dtype=np.int64))
    m, vec = np.zeros((3, 4)), np.zeros((14, 2))
    vec[1], vec[5] = 1.0, 0.5
    out = np.empty(2)
    last = np.array([0, 2])
    last.flags.writeable = False
    for writable in (True, False):
        prev = np.array([1, 2])
        prev.flags.writeable = writable
        for learn in (True, False):
            features_step(np.full(2, 0.5), fstate, istate, table, np.empty(2, dtype=np.int64), last, prev,
                          m, vec, ints, marks[:, :3].copy(), np.ones(2), 0.1, learn, False, out)
