"""The session's learning step: the features of the new angles, then one update of
the angle GVFs (or a prediction), in one call.

:func:`learn_angles` is what :meth:`app.session.session.Session.step` does with its
feature vector and learner each step, ``phi_{t+1} = features(theta_{t+1})`` and
either ``td.update(phi_t, gain * theta_{t+1}, phi_{t+1})`` (the paper's cumulant:
``gain = 1 - gamma``) or ``td.predict(phi_{t+1})``. With both on the compiled path it
is one numba call (:func:`app.learning._totd_numba.features_step`) instead of two,
with the cumulant formed inside: at the paper's 2 GVFs numba's per-call cost is
most of a step, so this halves the learning part of the session step. Otherwise it
composes the two calls. Either way the results are the same, bit for bit
(the same kernels; tested), and the feature vector's state (traces, the last
active set) and the learner's advance exactly as by the separate calls.
"""

from __future__ import annotations

import numpy as np

from app.learning._totd_layout import DELTA
from app.learning.features import FeatureVector
from app.learning.gvf import TrueOnlineTD

__all__ = ["learn_angles", "AngleStep"]


def learn_angles(features: FeatureVector, td: TrueOnlineTD, angles_rad: np.ndarray,
                 prev_active: np.ndarray | None, gain: np.ndarray, learn: bool = True,
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``(active, predictions)`` for the new angles (see the module docstring).

    Args:
        features: the feature vector (advanced by one call).
        td: the learner; ``n_gvfs <= len(angles_rad)``, GVF ``j`` predicting angle ``j``.
        angles_rad: the new angles ``theta_{t+1}`` (float64, one per joint).
        prev_active: ``phi_t`` (sorted, unique), or None at the start of a stream.
        gain: the cumulant is ``gain * theta_{t+1}[:n_gvfs]`` (shape ``(n_gvfs,)``).
        learn: False, or ``prev_active`` None: predict only.

    Returns:
        The active indices ``phi_{t+1}`` (read-only; the same array as the last
        call's while the tiles do not change, as :class:`FeatureVector` returns) and
        the predictions ``w_{t+1}^T phi_{t+1}`` (a new array).
    """
    learn = learn and prev_active is not None
    # (Anything else with TrueOnlineTD's update/predict, e.g. a benchmark's wrapper, composes.)
    nb = td._nb if type(td) is TrueOnlineTD else None
    if nb is None or features._nb is None:
        active = features(angles_rad)
        if learn:
            g = td.n_gvfs
            q = np.asarray(angles_rad, dtype=np.float64)
            return active, td.update(prev_active, gain * (q if q.shape[0] == g else q[:g]), active,  # type: ignore[arg-type]
                                     assume_unique=True)
        return active, td.predict(active, assume_unique=True)
    q = angles_rad
    if q.dtype != np.float64:
        q = q.astype(np.float64)
    buf = features._spare
    if buf is None:
        buf = np.empty(features.n_active_nominal, dtype=np.int64)
    last = features._last_active
    prev = prev_active if learn else last
    out = np.empty(td.n_gvfs)
    k = nb.features_step(q, *features._nb_args, buf, last, prev, td._m, td._vec, td._ints, td._marks,
                         gain, td.alpha, learn, prev is last, out)
    return features._adopt(buf, k), out


class AngleStep:
    """:func:`learn_angles` bound to one feature vector and one learner, with their
    arrays looked up once: the session's per-step call (about a microsecond less).

    Falls back to :func:`learn_angles` whenever the compiled path does not apply
    (numpy backend, a learner switched to numpy, a learner that is not a
    :class:`TrueOnlineTD`). The caller rebuilds it when it swaps either object.
    """

    def __init__(self, features: FeatureVector, td: TrueOnlineTD) -> None:
        self.features, self.td = features, td
        self.delta_row = td._vec[DELTA] if type(td) is TrueOnlineTD else None
        """The learner's TD errors, updated in place by every step (a view: copy it to keep
        a step's; :attr:`TrueOnlineTD.delta` without its row look-up). None for a learner
        that is not a :class:`TrueOnlineTD`."""
        self._nb = td._nb if type(td) is TrueOnlineTD and features._nb is not None else None
        if self._nb is not None:
            self._fargs = features._nb_args
            self._targs = (td._m, td._vec, td._ints, td._marks)
            self._n_out = td.n_gvfs
            self._n_buf = features.n_active_nominal
            self._kernel = self._nb.features_step

    def __reduce__(self) -> tuple[type[AngleStep], tuple[FeatureVector, TrueOnlineTD]]:
        # Copies and pickles rebuild from (copies of) the two objects, so the arrays
        # looked up are theirs (a deep copy of the cached ones would be stale).
        return (AngleStep, (self.features, self.td))

    def __call__(self, angles_rad: np.ndarray, prev_active: np.ndarray | None, gain: np.ndarray,
                 learn: bool = True) -> tuple[np.ndarray, np.ndarray]:
        td, features = self.td, self.features
        nb = self._nb
        if nb is None or td._nb is not nb:
            return learn_angles(features, td, angles_rad, prev_active, gain, learn)
        learn = learn and prev_active is not None
        buf = features._spare
        if buf is None:
            buf = np.empty(self._n_buf, dtype=np.int64)
        last = features._last_active
        prev = prev_active if learn else last
        fstate, istate, table = self._fargs
        m, vec, ints, marks = self._targs
        out = np.empty(self._n_out)
        k = self._kernel(angles_rad, fstate, istate, table, buf, last, prev, m, vec, ints, marks,
                         gain, td.alpha, learn, prev is last, out)
        if k < 0:  # the tiles did not change (most steps): FeatureVector._adopt's first case, inlined
            features._spare = buf
            return last, out
        return features._adopt(buf, k), out
