"""Compiled (numba) forms of the maze planner's two grid scans.

:func:`ray_choice` and :func:`segment_clear` do what
:meth:`MazePlanner._ray_choice_py <app.inputs.user.planners.MazePlanner>` and
``_segment_clear_py`` do on plain floats: the same cells, the same IEEE
operations in the same order (no fast-math), so the plans are identical
(tested against each other and against the vectorised form). Imported only
when numba is installed; the planner falls back to the plain-Python scans.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from app.learning._numba_startup import light_cache_loads


@njit(cache=True, nogil=True, boundscheck=False)
def ray_choice(dist: np.ndarray, arc: np.ndarray, nx: int, ny: int, ix: int, iy: int, n: int, thr: float,
               s0: float, forward: float, banned: int, out: np.ndarray) -> None:
    """Per axis ray r from cell (ix, iy): ``out[r]`` = best advance, ``out[4 + r]`` = its sample."""
    base = ix * ny + iy
    for r in range(4):
        out[r] = 0.0
        out[4 + r] = 0.0
        if r == banned:
            continue
        if r == 0:
            step, length = ny, min(n, nx - ix)
        elif r == 1:
            step, length = -ny, min(n, ix + 1)
        elif r == 2:
            step, length = 1, min(n, ny - iy)
        else:
            step, length = -1, min(n, iy + 1)
        best = -np.inf
        bi = 0
        last = length - 1
        p = base
        for i in range(length):
            if dist[p] > thr:
                last = i - 1
                break
            a = forward * (arc[p] - s0)
            if a > best:
                best = a
                bi = i
            p += step
        if last > 0:
            out[r] = best
            out[4 + r] = bi


@njit(cache=True, nogil=True, boundscheck=False)
def segment_clear(dist: np.ndarray, lo0: float, lo1: float, inv: float, nx: int, ny: int, a0: float, a1: float,
                  b0: float, b1: float, band: float, ts: np.ndarray, skip: int) -> bool:
    """Whether the cells nearest ``a + t (b - a)``, t in ``ts[skip:]``, are all on the
    grid and within ``band``."""
    e0 = b0 - a0
    e1 = b1 - a1
    for k in range(skip, ts.shape[0]):
        t = ts[k]
        f0 = (a0 + t * e0 - lo0) * inv + 0.5
        f1 = (a1 + t * e1 - lo1) * inv + 0.5
        if not (f0 >= 0.0 and f0 < nx and f1 >= 0.0 and f1 < ny):
            return False
        if dist[int(f0) * ny + int(f1)] > band:
            return False
    return True


light_cache_loads(globals())  # (load from the cache without numba's whole target)
