"""Tests of the joint-space geometry (app.tasks.geometry): projection onto a
polyline and the sampled distance field the simulated user looks through."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from app.tasks.geometry import DistanceField, Polyline

LINE = Polyline(np.array([[-0.35, 0.05], [-0.15, 0.05], [0.15, 0.30], [0.35, 0.30]]))
LO, HI = np.array([-0.5, -0.1]), np.array([0.5, 0.45])


@pytest.fixture(scope="module")
def field() -> DistanceField:
    return DistanceField(LINE, LO, HI, resolution=0.002)


def test_project_point_matches_vectorised_projection() -> None:
    rng = np.random.default_rng(0)
    pts = rng.uniform(LO, HI, size=(200, 2))
    d, s = LINE.project(pts)
    for p, di, si in zip(pts, d, s, strict=True):
        assert LINE.project_point(float(p[0]), float(p[1])) == pytest.approx((di, si), abs=1e-12)
    assert LINE.project(np.array([[-0.35, 0.10]]))[0][0] == pytest.approx(0.05)
    assert LINE.project(np.array([[0.35, 0.30]]))[1][0] == pytest.approx(LINE.length)


def test_distance_point_is_project_points_distance_exactly() -> None:
    """The maze's per-step wall test uses distance_point, a copy of project_point's loop
    without the arc length (speed): the same operations, so the same float, bit for bit."""
    rng = np.random.default_rng(1)
    pts = np.concatenate([rng.uniform(LO, HI, size=(500, 2)), LINE.a, LINE.a + LINE.d])
    for x, y in pts.tolist():
        assert LINE.distance_point(x, y) == LINE.project_point(x, y)[0]


def test_lookup_gives_the_nearest_cell_and_inf_outside(field: DistanceField) -> None:
    rng = np.random.default_rng(1)
    pts = rng.uniform(LO, HI, size=(100, 2))
    d, s = field.lookup(pts)
    cells = field.lo + field.res * np.round((pts - field.lo) / field.res)
    d_ref, s_ref = LINE.project(cells)
    assert_allclose(d, d_ref, atol=1e-12)
    assert_allclose(s, s_ref, atol=1e-12)
    # Within half a cell of the exact answer (distance is 1-Lipschitz).
    assert np.all(np.abs(d - LINE.project(pts)[0]) <= field.res * 0.75)
    # Points outside the grid: distance inf, whether all or some are outside.
    out = np.array([[LO[0] - 0.1, 0.0], [0.0, HI[1] + 0.1], [0.0, 0.1]])
    d, _ = field.lookup(out)
    assert np.isinf(d[:2]).all() and np.isfinite(d[2])
    assert_array_equal(field.lookup(out[2:])[0], d[2:])


@pytest.mark.parametrize("x", [[0.0, 0.17], [-0.49, 0.0], [0.499, 0.449], [LO[0], LO[1]], [0.3, -0.09]])
def test_axis_rays_sample_the_grid_along_each_axis(field: DistanceField, x: list[float]) -> None:
    x = np.array(x)
    n = 201
    D, S, L = field.axis_rays(x, n)
    assert D.shape == S.shape == (4, n)
    ix, iy = (int(round(v)) for v in (x - field.lo) / field.res)
    nx, ny = field.shape
    assert_array_equal(L, [min(n, nx - ix), min(n, ix + 1), min(n, ny - iy), min(n, iy + 1)])
    for m, (axis, sign) in enumerate(((0, 1), (0, -1), (1, 1), (1, -1))):
        i = np.arange(L[m])
        cx = ix + sign * i if axis == 0 else np.full(L[m], ix)
        cy = iy + sign * i if axis == 1 else np.full(L[m], iy)
        assert_array_equal(D[m, : L[m]], field.dist[cx, cy])
        assert_array_equal(S[m, : L[m]], field.arc[cx, cy])
        assert np.isinf(D[m, L[m]:]).all()  # beyond the grid's edge


def test_axis_rays_from_outside_the_grid(field: DistanceField) -> None:
    D, S, L = field.axis_rays(np.array([LO[0] - 0.2, 0.0]), 50)
    assert np.isinf(D).all() and not S.any()
    assert_array_equal(L, [1, 1, 1, 1])
