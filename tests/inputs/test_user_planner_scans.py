"""The maze planner's grid scans: compiled, plain Python and the vectorised form agree."""

from __future__ import annotations

import numpy as np
import pytest

from app.inputs.user import SimulatedUser, UserModelConfig
from app.inputs.user.planners import MazePlanner
from app.tasks import load_task


def _planner(name: str) -> MazePlanner:
    p = SimulatedUser(load_task(name), 30.0, UserModelConfig(seed=0)).planner
    assert isinstance(p, MazePlanner)
    return p


def _rays_vectorised(p: MazePlanner, seen: np.ndarray, thr: float, s0: float, forward: float,
                     banned: int) -> tuple[list[float], list[int]]:
    """The look-ahead as the planner first did it: the four whole rays at once."""
    D, S, L = p.field.axis_rays(seen, p._ray_n)
    rays = np.arange(4)
    bad = D > thr
    first = bad.argmax(axis=1)
    last = np.where(bad[rays, first], first - 1, L - 1)
    adv = forward * (S - s0)
    adv[np.arange(p._ray_n) > last[:, None]] = -np.inf
    if banned >= 0:
        adv[banned] = -np.inf
        last[banned] = 0
    i = adv.argmax(axis=1)
    ok = last > 0
    return np.where(ok, adv[rays, i], 0.0).tolist(), np.where(ok, i, 0).tolist()


def _clear_vectorised(p: MazePlanner, a: np.ndarray, b: np.ndarray, band: float, skip: int) -> bool:
    d, _ = p.field.lookup(a + p._seg_t * (b - a))
    return float(d[skip:].max()) <= band


def _cell(p: MazePlanner, seen: np.ndarray) -> tuple[int, int]:
    lo0, lo1 = p._grid[0], p._grid[1]
    return int(round((float(seen[0]) - lo0) / p.field.res)), int(round((float(seen[1]) - lo1) / p.field.res))


@pytest.mark.parametrize("name", ["maze", "maze_descent"])
def test_scans_agree_with_the_vectorised_form(name: str) -> None:
    p = _planner(name)
    assert p.compiled  # numba is a dependency: the compiled path is the one that runs
    py = _planner(name)
    py.compiled = False
    rng = np.random.default_rng(4)
    line = p.view.centerline.points
    nx, ny = p._grid[3], p._grid[4]
    checked_rays = clear = 0
    for _ in range(600):
        k = int(rng.integers(len(line) - 1))
        # On the centreline, near and beyond the walls, and now and then far off the grid.
        seen = line[k] + rng.uniform() * (line[k + 1] - line[k]) + rng.normal(0.0, 0.03, 2)
        if rng.random() < 0.05:
            seen = seen + rng.choice([-1.0, 1.0], 2) * 0.6
        goal = line[int(rng.integers(len(line)))] + rng.normal(0.0, 0.01, 2)
        band = float(rng.uniform(0.01, 0.04))
        for first in (0, 1):
            corner = seen.copy()
            corner[first] = goal[first]
            want = _clear_vectorised(p, seen, corner, band, 1) and _clear_vectorised(p, corner, goal, band, 0)
            assert p._l_path_clear(seen, goal, first, band) == want
            assert py._l_path_clear(seen, goal, first, band) == want
            clear += want
        ix, iy = _cell(p, seen)
        if not (0 <= ix < nx and 0 <= iy < ny):
            continue
        # The first samples of each ray (the way back inside from a wall).
        np.testing.assert_array_equal(p._near_rays(ix, iy), p.field.axis_rays(seen, p._ray_n)[0][:, :p._near])
        s0 = float(p._arc[ix * ny + iy])
        thr = max(band, float(p._grid[5][ix * ny + iy]) + p.field.res)
        forward = float(rng.choice([-1.0, 1.0]))
        banned = int(rng.integers(-1, 4))
        want_g, want_i = _rays_vectorised(p, seen, thr, s0, forward, banned)
        for q in (p, py):
            g, i = q._ray_choice(ix, iy, thr, s0, forward, banned)
            assert [float(x) for x in g] == want_g  # exactly, not approximately
            assert i == want_i
        checked_rays += 1
    assert checked_rays > 400
    assert 50 < clear < 1150  # both answers were checked
