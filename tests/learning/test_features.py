"""Tests of the paper's feature vector (app.learning.features.FeatureVector)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from app.learning.features import FeatureConfig, FeatureVector
from app.learning.gvf import numba_available


@pytest.fixture(autouse=True, params=["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    not numba_available(), reason="numba not installed"))])
def backend(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Every test here runs on both paths (the compiled one and plain Python/numpy)."""
    monkeypatch.setenv("DPCC_LEARNER_BACKEND", request.param)
    return str(request.param)

LO = np.array([-0.4, -0.05])
HI = np.array([0.2, 0.55])


def test_paper_sizes_for_two_joints() -> None:
    fv = FeatureVector(LO, HI)
    assert fv.n_features == 2049
    assert fv.bias_index == 2048
    assert fv.n_active_nominal == 101
    assert fv.coder.n_dims == 4 and fv.coder.n_tilings == 100 and fv.coder.memory_size == 2048


angles_2 = st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=2).map(np.array)


@settings(max_examples=100, deadline=None)
@given(st.lists(angles_2, min_size=1, max_size=6))
def test_active_indices_are_unique_sorted_with_bias(stream: list[np.ndarray]) -> None:
    fv = FeatureVector(LO, HI)
    for q in stream:
        idx = fv(q)
        assert idx.size <= 101
        assert idx.size >= 90  # only a few hash collisions
        assert idx[-1] == fv.bias_index  # bias always active (and largest)
        assert np.all(np.diff(idx) > 0)  # strictly increasing: sorted and unique
        assert idx.min() >= 0 and idx.max() < fv.n_features


def test_active_set_is_tiles_of_angles_and_traces_plus_bias() -> None:
    fv = FeatureVector(LO, HI)
    q = np.array([0.0, 0.3])
    idx = fv(q)
    u = (q - LO) / (HI - LO)
    expected = np.union1d(fv.coder.indices(np.concatenate([u, u])), [2048])
    assert_array_equal(idx, expected)


def test_traces_follow_decay_rule() -> None:
    fv = FeatureVector(LO, HI)
    rng = np.random.default_rng(0)
    qs = LO + (HI - LO) * rng.random((50, 2))
    tr = None
    for q in qs:
        idx = fv(q)
        u = (q - LO) / (HI - LO)
        tr = u.copy() if tr is None else 0.99 * tr + 0.01 * u
        assert_allclose(fv.traces, tr, rtol=1e-12)
        expected = np.union1d(fv.coder.indices(np.concatenate([u, tr])), [fv.bias_index])
        assert_array_equal(idx, expected)


def test_traces_remember_direction_of_motion() -> None:
    # The same angle reached from below and from above gives different features.
    a, b = FeatureVector(LO, HI), FeatureVector(LO, HI)
    for s in np.linspace(0.0, 0.5, 100):
        ia = a(LO + s * (HI - LO))
        ib = b(HI - s * (HI - LO))
    assert np.all(a.traces < 0.5) and np.all(b.traces > 0.5)  # traces lag behind the angle
    assert np.intersect1d(ia, ib).size < 90


def test_reset_restarts_traces() -> None:
    fv = FeatureVector(LO, HI)
    fv(LO)
    fv(HI)
    fv.reset()
    assert fv.traces is None
    fv(HI)
    assert_allclose(fv.traces, [1.0, 1.0])
    fv.reset(LO)
    assert_allclose(fv.traces, [0.0, 0.0])


def test_normalise_clips_and_maps_nan_to_zero() -> None:
    fv = FeatureVector(LO, HI)
    assert_allclose(fv.normalise(np.array([-0.1, 0.25])), [0.5, 0.5])
    assert_allclose(fv.normalise(np.array([-5.0, 5.0])), [0.0, 1.0])
    assert_allclose(fv.normalise(np.array([np.nan, 0.55])), [0.0, 1.0])
    idx = fv(np.array([np.nan, np.inf]))
    assert idx.max() < fv.n_features and np.all(np.isfinite(fv.traces))


def test_generalises_to_five_joints() -> None:
    lo, hi = -np.ones(5), np.ones(5)
    fv = FeatureVector(lo, hi)
    assert fv.coder.n_dims == 10
    assert fv.n_features == 2049
    idx = fv(np.linspace(-0.8, 0.8, 5))
    assert idx.size <= 101 and idx[-1] == 2048 and np.all(np.diff(idx) > 0)
    assert fv.traces.shape == (5,)


def test_custom_config() -> None:
    fv = FeatureVector(LO, HI, FeatureConfig(n_tilings=8, memory_size=64, trace_decay=0.5, seed=3))
    assert fv.n_features == 65 and fv.n_active_nominal == 9
    q0, q1 = np.array([-0.4, -0.05]), np.array([0.2, 0.55])
    fv(q0)
    fv(q1)
    assert_allclose(fv.traces, [0.5, 0.5])


@pytest.mark.parametrize("decay", [1.0, -0.1, 1.5])
def test_config_rejects_bad_decay(decay: float) -> None:
    with pytest.raises(ValueError, match="trace_decay"):
        FeatureConfig(trace_decay=decay)


def test_rejects_bad_ranges() -> None:
    with pytest.raises(ValueError):
        FeatureVector(np.array([0.0, 1.0]), np.array([1.0, 1.0]))
    with pytest.raises(ValueError):
        FeatureVector(np.array([0.0, 0.0]), np.array([1.0]))


def test_runs_on_the_chosen_backend(backend: str) -> None:
    assert FeatureVector(LO, HI).backend == backend


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
@pytest.mark.parametrize("memory_size", [2048, 16384, 1000, 65536])  # 1000: not a power of two; 65536: sorted, not a bitmap
def test_both_paths_give_identical_indices_and_traces(memory_size: int) -> None:
    cfg = FeatureConfig(memory_size=memory_size)
    a = FeatureVector(LO, HI, cfg, backend="numpy")
    b = FeatureVector(LO, HI, cfg, backend="numba")
    assert b.backend == "numba"
    rng = np.random.default_rng(memory_size)
    q = (LO + HI) / 2
    for t in range(3000):
        # A slow walk with rests and excursions past the range (clipped), some NaN.
        if t % 7:
            q = q + rng.normal(0.0, 0.01, 2)
        x = np.where(rng.random(2) < 0.002, np.nan, q)
        ia, ib = a(x), b(x)
        assert_array_equal(ia, ib)
        assert (ia is a(x)) == (ib is b(x))  # both hand back the same array when nothing moved
        assert_array_equal(a.traces, b.traces)
        if t == 1500:
            a.reset(q)
            b.reset(q)


def test_large_memory_has_the_same_laws() -> None:
    fv = FeatureVector(LO, HI, FeatureConfig(memory_size=16384))
    assert fv.n_features == 16385
    idx = fv(np.array([0.0, 0.3]))
    assert idx[-1] == 16384 and np.all(np.diff(idx) > 0) and idx.size >= 99
    u = (np.array([0.0, 0.3]) - LO) / (HI - LO)
    assert_array_equal(idx, np.union1d(fv.coder.indices(np.concatenate([u, u])), [16384]))
    assert not idx.flags.writeable  # shared between calls: nobody may edit it
