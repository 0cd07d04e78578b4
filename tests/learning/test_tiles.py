"""Tests of the hashed tile coder (app.learning.tiles.TileCoder), paper configuration."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

from app.learning.tiles import TileCoder

N_DIMS, N_TILINGS, MEMORY = 4, 100, 2048

# indices(GOLDEN_X) of TileCoder(4, 100, 2048) with seed 0, computed once. A change
# here means a changed hash: weights saved by earlier versions would no longer fit.
GOLDEN_X = np.array([0.1, 0.25, 0.5, 0.9])
GOLDEN = np.array([
    1569, 1267, 1736, 1419, 1265, 1686, 269, 1949, 669, 1800, 2038, 263, 104, 1412, 1026, 1859, 1453,
    1527, 1046, 792, 294, 1470, 1138, 1980, 478, 567, 2028, 624, 1585, 1227, 375, 1244, 1559, 1514,
    693, 1376, 1346, 1135, 951, 135, 751, 1896, 1665, 62, 197, 451, 1059, 1336, 126, 119, 269, 403,
    154, 1335, 1586, 1938, 967, 375, 1396, 355, 1281, 1411, 1899, 19, 171, 1527, 1299, 2030, 1507,
    220, 1285, 1516, 1297, 949, 104, 1989, 1695, 665, 968, 432, 1634, 1416, 663, 439, 624, 500, 989,
    1391, 1854, 312, 1853, 1597, 1066, 1752, 1727, 635, 140, 373, 1316, 311,
])


@pytest.fixture(scope="module")
def coder() -> TileCoder:
    return TileCoder(N_DIMS, N_TILINGS, MEMORY)


unit_points = st.lists(st.floats(0.0, 1.0), min_size=N_DIMS, max_size=N_DIMS).map(np.array)


@settings(max_examples=200, deadline=None)
@given(unit_points)
def test_indices_shape_dtype_and_range(x: np.ndarray) -> None:
    idx = TileCoder(N_DIMS, N_TILINGS, MEMORY).indices(x)
    assert idx.shape == (N_TILINGS,)
    assert np.issubdtype(idx.dtype, np.integer)
    assert idx.min() >= 0 and idx.max() < MEMORY


@pytest.mark.parametrize("memory", [1000, 2047, 1])
def test_indices_in_range_for_memory_not_a_power_of_two(memory: int) -> None:
    tc = TileCoder(N_DIMS, N_TILINGS, memory)
    rng = np.random.default_rng(0)
    for x in rng.random((200, N_DIMS)):
        idx = tc.indices(x)
        assert idx.shape == (N_TILINGS,)
        assert idx.min() >= 0 and idx.max() < memory


def test_golden_regression(coder: TileCoder) -> None:
    assert_array_equal(coder.indices(GOLDEN_X), GOLDEN)


def test_deterministic_across_instances() -> None:
    rng = np.random.default_rng(1)
    a, b = TileCoder(N_DIMS, N_TILINGS, MEMORY, seed=7), TileCoder(N_DIMS, N_TILINGS, MEMORY, seed=7)
    for x in rng.random((50, N_DIMS)):
        assert_array_equal(a.indices(x), b.indices(x))
        assert_array_equal(a.indices(x), a.indices(x.copy()))  # and repeatable on one instance


def test_different_seeds_differ() -> None:
    rng = np.random.default_rng(2)
    a, b = TileCoder(N_DIMS, N_TILINGS, MEMORY, seed=0), TileCoder(N_DIMS, N_TILINGS, MEMORY, seed=1)
    same = [np.mean(a.indices(x) == b.indices(x)) for x in rng.random((50, N_DIMS))]
    assert np.mean(same) < 0.05  # ~1/2048 by chance


def test_input_must_have_n_dims() -> None:
    with pytest.raises(ValueError):
        TileCoder(N_DIMS, N_TILINGS, MEMORY).indices(np.zeros(3))


@pytest.mark.parametrize("kwargs", [
    {"n_dims": 0}, {"n_tilings": 0}, {"memory_size": 0}, {"width": 0.0}, {"width": float("nan")},
])
def test_constructor_validation(kwargs: dict) -> None:
    args = {"n_dims": N_DIMS, "n_tilings": N_TILINGS, "memory_size": MEMORY, **kwargs}
    width = args.pop("width", 1.0)
    with pytest.raises(ValueError):
        TileCoder(args["n_dims"], args["n_tilings"], args["memory_size"], width=width)


def _shared(coder: TileCoder, x: np.ndarray, y: np.ndarray) -> int:
    """Tilings in which ``x`` and ``y`` fall in the same tile."""
    return int((coder.indices(x) == coder.indices(y)).sum())


def test_generalisation_falls_with_distance(coder: TileCoder) -> None:
    rng = np.random.default_rng(3)
    distances = [0.0, 0.01, 0.05, 0.1, 0.2, 0.4, 0.8]
    means = []
    for d in distances:
        shared = []
        for x in rng.random((300, N_DIMS)):
            u = rng.normal(size=N_DIMS)
            y = np.clip(x + d * u / np.linalg.norm(u), 0.0, 1.0)
            shared.append(_shared(coder, x, y))
        means.append(np.mean(shared))
    assert means[0] == N_TILINGS
    assert all(a > b for a, b in zip(means, means[1:])), means
    assert means[1] > 95  # a 1 % step keeps almost every tile
    assert means[-1] < 40


def test_far_inputs_share_few_tiles(coder: TileCoder) -> None:
    assert _shared(coder, np.full(N_DIMS, 0.02), np.full(N_DIMS, 0.98)) <= 5
    assert _shared(coder, np.zeros(N_DIMS), np.ones(N_DIMS)) <= 5


def test_out_of_range_and_nan_are_clipped(coder: TileCoder) -> None:
    x = np.array([0.3, 0.7, 0.2, 0.6])
    for dim in range(N_DIMS):
        for raw, clipped in ((-0.5, 0.0), (1.7, 1.0), (float("-inf"), 0.0), (float("inf"), 1.0), (float("nan"), 0.0)):
            a, b = x.copy(), x.copy()
            a[dim], b[dim] = raw, clipped
            idx = coder.indices(a)
            assert_array_equal(idx, coder.indices(b))
            assert idx.min() >= 0 and idx.max() < MEMORY


def test_collisions_per_input_about_birthday_bound() -> None:
    # 100 tiles hashed into 2048 slots collide on average in about
    # 100 * 99 / (2 * 2048) = 2.4 pairs. One seed is one fixed hash of only
    # ~1600 distinct tiles, so its mean wanders (+-0.4); average over seeds.
    rng = np.random.default_rng(4)
    xs = rng.random((150, N_DIMS))
    per_seed = []
    for seed in range(16):
        tc = TileCoder(N_DIMS, N_TILINGS, MEMORY, seed=seed)
        per_seed.append(np.mean([N_TILINGS - np.unique(tc.indices(x)).size for x in xs]))
    assert 1.9 <= np.mean(per_seed) <= 2.9, per_seed
    assert all(0.8 <= c <= 4.5 for c in per_seed), per_seed


def test_width_scales_the_tiles() -> None:
    # Half-width tiles: the same step shares fewer tiles than with width 1.
    rng = np.random.default_rng(5)
    coarse = TileCoder(N_DIMS, N_TILINGS, MEMORY, width=1.0)
    fine = TileCoder(N_DIMS, N_TILINGS, MEMORY, width=0.5)
    xs = rng.random((100, N_DIMS)) * 0.9
    d = np.array([0.1, 0.0, 0.0, 0.0])
    sc = np.mean([_shared(coarse, x, x + d) for x in xs])
    sf = np.mean([_shared(fine, x, x + d) for x in xs])
    assert sc == pytest.approx(90, abs=4)  # 1 - d / width of the tilings
    assert sf == pytest.approx(80, abs=4)


@pytest.mark.parametrize("width", [1.0, 0.3, 2.0])
@pytest.mark.parametrize("memory", [2048, 1000])
def test_lookup_table_equals_direct_hash(width: float, memory: int) -> None:
    # The coder reads each dimension's key contribution from a precomputed table;
    # it must give exactly what computing the coordinates and the hash gives.
    tc = TileCoder(N_DIMS, N_TILINGS, memory, width=width, seed=3)
    direct = TileCoder(N_DIMS, N_TILINGS, memory, width=width, seed=3)
    assert tc._table is not None
    direct._table = None
    rng = np.random.default_rng(4)
    for x in np.vstack([rng.random((300, N_DIMS)), np.eye(N_DIMS), np.zeros((1, N_DIMS)), np.ones((1, N_DIMS))]):
        q = tc.quantize(x)
        assert_array_equal(tc.indices_of_quanta(q), direct.indices_of_quanta(q))
