"""The numpy path of :class:`app.learning.gvf.TrueOnlineTD`: the same operations as
the compiled kernels of :mod:`app.learning._totd_numba`, on the same state arrays,
so either path can take over at any step.

``step`` works on whole rows of ``m = [W | E]`` (shape ``(n_features, 2 n_gvfs)``,
row-major, so the rows of the active features are contiguous) with preallocated
buffers and ``out=`` arguments: no allocation that grows with the number of GVFs.
``step_few`` does the per-GVF arithmetic on plain floats, which is faster than a
dozen numpy calls for the paper's two GVFs.
"""

from __future__ import annotations

import numpy as np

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
    T1,
    T2,
    V_OLD,
    ZERO_BELOW,
    S,
)


def _sum_rows(m: np.ndarray, idx: np.ndarray, rows: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out = sum_i m[idx[i]]``; returns the gathered rows (a view of ``rows``)."""
    block = np.take(m, idx, axis=0, out=rows[: idx.shape[0]])
    np.add.reduce(block, axis=0, out=out)
    return block


def materialize(m: np.ndarray, vec: np.ndarray, marks: np.ndarray) -> None:
    """``W += acc E`` on the rows whose trace may be nonzero, then ``acc = 0``."""
    acc = vec[ACC]
    if not acc.any():
        return
    g = vec.shape[1]
    live = marks[0].nonzero()[0]
    block = m[live]
    block[:, :g] += acc * block[:, g:]
    m[live] = block
    acc.fill(0.0)


def fold(m: np.ndarray, vec: np.ndarray, marks: np.ndarray, decay: np.ndarray) -> None:
    """Materialise, fold ``scale * decay`` into ``E``, zero entries below 1e-30,
    unmark rows whose trace became all zero (only marked rows are touched)."""
    materialize(m, vec, marks)
    g = vec.shape[1]
    scale = vec[SCALE]
    scale *= decay
    live = marks[0].nonzero()[0]
    e = m[live, g:]
    e *= scale
    e[np.abs(e) < ZERO_BELOW] = 0.0
    m[live, g:] = e
    marks[0, live] = (e != 0.0).any(axis=1)
    scale.fill(1.0)


def predict(m: np.ndarray, vec: np.ndarray, active: np.ndarray, out: np.ndarray, rows: np.ndarray) -> None:
    """``out = w^T phi`` for the binary ``phi`` with ones at ``active`` (unique)."""
    g = vec.shape[1]
    s = vec[S : S + 2].reshape(-1)
    _sum_rows(m, active, rows, s)
    np.multiply(vec[ACC], s[g:], out=out)
    out += s[:g]


def step(m: np.ndarray, vec: np.ndarray, ints: np.ndarray, marks: np.ndarray, active: np.ndarray,
         active_next: np.ndarray, cumulant: np.ndarray, alpha: float, same: bool, out: np.ndarray,
         rows: np.ndarray) -> None:
    """One step of eqs. 2-4 on arrays (see :mod:`app.learning._totd_numba`)."""
    g = vec.shape[1]
    s, sn, col = vec[S : S + 2].reshape(-1), vec[SN : SN + 2].reshape(-1), vec[COL : COL + 2].reshape(-1)
    acc, scale, v_old, delta, gamma, gl = vec[ACC], vec[SCALE], vec[V_OLD], vec[DELTA], vec[GAMMA], vec[GL]
    t1, t2 = vec[T1], vec[T2]
    if not same:
        _sum_rows(m, active_next, rows, sn)
    block = _sum_rows(m, active, rows, s)  # kept for the scatter below
    if same:
        sn[:] = s
    col_w, col_e = col[:g], col[g:]
    np.multiply(acc, s[g:], out=t1)
    t1 += s[:g]  # v = w_t^T phi_t
    np.multiply(acc, sn[g:], out=t2)
    t2 += sn[:g]  # v_next = w_t^T phi_{t+1}
    vo = v_old if ints[HAS_V_OLD] else t1  # w_{t-1}^T phi_t
    np.multiply(gamma, t2, out=delta)
    np.add(cumulant, delta, out=delta)
    delta -= vo  # (2)
    np.subtract(vo, t1, out=col_w)
    col_w *= alpha  # (4), the phi term
    np.multiply(s[g:], scale, out=col_e)  # e_{t-1}^T phi_t
    v_old[:] = t2
    folding = ints[SINCE_FOLD] >= ints[FOLD_EVERY]
    if folding:
        fold(m, vec, marks, gl)
        ints[SINCE_FOLD] = 0
        np.take(m, active, axis=0, out=block)
    else:
        scale *= gl
        ints[SINCE_FOLD] += 1
    # (3) inc = alpha (1 - gl e_phi) / scale; (4) col_w -= acc inc; acc += delta scale.
    np.multiply(gl, col_e, out=col_e)
    np.subtract(1.0, col_e, out=col_e)
    col_e *= alpha
    col_e /= scale
    np.multiply(acc, col_e, out=t1)
    col_w -= t1
    np.multiply(delta, scale, out=t1)
    acc += t1
    block += col
    m[active] = block
    marks[0, active] = 1
    ints[HAS_V_OLD] = 1
    if folding:
        predict(m, vec, active_next, out, rows)
        return
    hit = marks[1]
    hit[active] = 1
    k = float(np.count_nonzero(hit[active_next]))
    hit[active] = 0
    np.multiply(col_w, k, out=t1)
    t1 += sn[:g]
    np.multiply(col_e, k, out=t2)
    t2 += sn[g:]
    t2 *= acc
    np.add(t1, t2, out=out)


def step_few(m: np.ndarray, vec: np.ndarray, ints: np.ndarray, marks: np.ndarray, active: np.ndarray,
             active_next: np.ndarray, cumulant: np.ndarray, alpha: float, same: bool, out: np.ndarray) -> None:
    """:func:`step` for a few GVFs on a step without a fold, per-GVF arithmetic on
    plain floats (the same IEEE operations)."""
    g = vec.shape[1]
    block = m.take(active, axis=0)
    s = np.add.reduce(block, axis=0).tolist()
    sn = s if same else np.add.reduce(m.take(active_next, axis=0), axis=0).tolist()
    acc, scale, v_olds = vec[ACC].tolist(), vec[SCALE].tolist(), vec[V_OLD].tolist()
    has_old = bool(ints[HAS_V_OLD])
    gammas, gls = vec[GAMMA].tolist(), vec[GL].tolist()
    col_w, col_e, new_v_old, deltas, new_acc, new_scale = [], [], [], [], [], []
    for j, c in enumerate(cumulant.tolist()):
        a = acc[j]
        v = s[j] + a * s[g + j]  # w_t^T phi_t
        v_next = sn[j] + a * sn[g + j]  # w_t^T phi_{t+1}
        vo = v_olds[j] if has_old else v
        delta = c + gammas[j] * v_next - vo  # (2)
        e_phi = s[g + j] * scale[j]
        sc = scale[j] * gls[j]
        inc = alpha * (1.0 - gls[j] * e_phi) / sc  # (3)
        col_w.append(alpha * (vo - v) - a * inc)  # (4), phi term and compensation
        col_e.append(inc)
        new_acc.append(a + delta * sc)  # (4), delta e_t
        new_scale.append(sc)
        new_v_old.append(v_next)
        deltas.append(delta)
    ints[SINCE_FOLD] += 1
    ints[HAS_V_OLD] = 1
    block += np.array(col_w + col_e)
    m[active] = block
    marks[0, active] = 1
    vec[ACC] = new_acc
    vec[SCALE] = new_scale
    vec[V_OLD] = new_v_old
    vec[DELTA] = deltas
    p = np.add.reduce(m.take(active_next, axis=0), axis=0).tolist()
    out[:] = [p[j] + new_acc[j] * p[g + j] for j in range(g)]
