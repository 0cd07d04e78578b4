"""Features and the learner at 3, 4 and 5 joints."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from app.learning.features import FeatureVector
from app.learning.gvf import TrueOnlineTD, numba_available

N = [3, 4, 5]


@pytest.mark.parametrize("n", N)
def test_features_of_n_joints_are_the_bias_and_up_to_one_tile_per_tiling(n: int) -> None:
    lo, hi = np.full(n, -0.5), np.linspace(0.3, 0.7, n)
    fv = FeatureVector(lo, hi, backend="numpy")
    rng = np.random.default_rng(n)
    q = lo + (hi - lo) * rng.random(n)
    a = fv(q)
    assert fv.bias_index in a and a.size <= fv.n_active_nominal and np.all(np.diff(a) > 0)
    assert fv.traces is not None and fv.traces.shape == (n,)
    # every joint matters: moving any one of them changes the features
    for j in range(n):
        g = FeatureVector(lo, hi, backend="numpy")
        q2 = q.copy()
        q2[j] += 0.3 * (hi[j] - lo[j]) * (1 if q[j] < 0 else -1)
        assert not np.array_equal(g(q2), FeatureVector(lo, hi, backend="numpy")(q))


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
@pytest.mark.parametrize("n", N)
def test_numba_and_numpy_features_agree_at_n_joints(n: int) -> None:
    lo, hi = np.full(n, -0.5), np.full(n, 0.5)
    a, b = FeatureVector(lo, hi, backend="numpy"), FeatureVector(lo, hi, backend="numba")
    rng = np.random.default_rng(0)
    q = np.zeros(n)
    for _ in range(300):
        q = np.clip(q + rng.normal(0.0, 0.02, n), -0.5, 0.5)
        assert_array_equal(a(q), b(q))
    assert_allclose(a.traces, b.traces, rtol=0, atol=1e-15)


@pytest.mark.parametrize("n", N)
def test_the_learner_predicts_each_of_n_joints_angle(n: int) -> None:
    # A joint held at its own angle: the discounted prediction of (1 - gamma) theta is theta.
    lo, hi = np.full(n, -0.5), np.full(n, 0.5)
    fv = FeatureVector(lo, hi, backend="numpy")
    gamma = 0.9
    td = TrueOnlineTD(fv.n_features, n, 0.3 / fv.n_active_nominal, 0.9, gamma)
    theta = np.linspace(-0.3, 0.3, n)
    prev = fv(theta)
    for _ in range(600):
        act = fv(theta)
        pred = td.update(prev, (1 - gamma) * theta, act, assume_unique=True)
        prev = act
    assert_allclose(pred, theta, atol=0.01)
