"""The state layout shared by both paths of :class:`app.learning.gvf.TrueOnlineTD`.

* ``m``: ``(n_features, 2 n_gvfs)`` float64, row-major: row ``i`` is
  ``[W[i, :], E[i, :]]``, so the rows of the active features are contiguous
  (one gather reads both weights and traces of a feature for every GVF).
* ``vec``: ``(N_VEC_ROWS, n_gvfs)`` float64, the per-GVF state (rows below) and
  work rows, so a step allocates nothing that grows with ``n_gvfs``.
* ``ints``: int64 counters (entries below).
* ``marks``: ``(2, n_features)`` uint8; row 0 marks features whose trace may be
  nonzero (a fold visits only those), row 1 is scratch (zero between steps).
"""

ACC, SCALE, V_OLD, DELTA, GAMMA, GL = 0, 1, 2, 3, 4, 5
S, SN, COL = 6, 8, 10
"""Work rows: ``S`` and ``SN`` (two rows each: W part, then E part) hold the row
sums of ``m`` over ``phi_t`` and ``phi_{t+1}``; ``COL`` the column added to the rows
of ``phi_t``."""
T1, T2 = 12, 13
"""Temporaries of the numpy path."""
N_VEC_ROWS = 14
SINCE_FOLD, FOLD_EVERY, HAS_V_OLD = 0, 1, 2
N_INTS = 3
ZERO_BELOW = 1e-30
"""Trace entries below this are zeroed at a fold (never subnormal floats)."""
