"""The return-variance learner (app.learning.variance) against Monte Carlo on a small chain;
visit counts and the recent prediction error."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from app.learning.gvf import TrueOnlineTD
from app.learning.surprise import RecentError
from app.learning.variance import ReturnVariance
from app.learning.visits import VisitCounter

N_STATES, GAMMA = 5, 0.8
P_RIGHT = np.array([0.9, 0.6, 0.5, 0.3, 0.7])
"""A ring of 5 states: step right with P_RIGHT[s], else left."""
MEAN_C = np.array([0.0, 1.0, -0.5, 2.0, 0.5])
NOISE_SD = np.array([0.1, 0.5, 0.0, 1.0, 0.2])
"""Cumulant on entering state s: MEAN_C[s] + NOISE_SD[s] * N(0, 1)."""


def _next(s: int, rng: np.random.Generator) -> int:
    return (s + 1) % N_STATES if rng.random() < P_RIGHT[s] else (s - 1) % N_STATES


def _cumulant(s: int, rng: np.random.Generator) -> float:
    return float(MEAN_C[s] + NOISE_SD[s] * rng.standard_normal())


def monte_carlo_variance(n_returns: int = 20_000, seed: int = 1) -> np.ndarray:
    """Var of the discounted return from each state, from ``n_returns`` sampled returns."""
    rng = np.random.default_rng(seed)
    horizon = int(np.log(1e-6) / np.log(GAMMA))
    out = np.zeros(N_STATES)
    for s0 in range(N_STATES):
        s = np.full(n_returns, s0)
        g = np.zeros(n_returns)
        for k in range(horizon):
            right = rng.random(n_returns) < P_RIGHT[s]
            s = np.where(right, (s + 1) % N_STATES, (s - 1) % N_STATES)
            g += GAMMA**k * (MEAN_C[s] + NOISE_SD[s] * rng.standard_normal(n_returns))
        out[s0] = g.var()
    return out


def test_variance_learner_matches_monte_carlo_on_a_chain() -> None:
    rng = np.random.default_rng(0)
    alpha = 0.03
    value = TrueOnlineTD(N_STATES, 1, alpha, 0.9, GAMMA)
    var = ReturnVariance(N_STATES, np.array([GAMMA]), alpha, 0.9)
    s = 0
    states = [np.array([i]) for i in range(N_STATES)]
    total, n_avg = np.zeros(N_STATES), 0
    for t in range(60_000):
        s2 = _next(s, rng)
        c = _cumulant(s2, rng)
        a, a2 = np.array([s]), np.array([s2])
        value.update(a, np.array([c]), a2, assume_unique=True)
        var.update(a, value.delta, a2)
        s = s2
        if t >= 10_000 and t % 10 == 0:  # average out the constant-step-size noise (Polyak)
            total += [float(var.td.predict(x, assume_unique=True)[0]) for x in states]
            n_avg += 1
    j = total / n_avg
    mc = monte_carlo_variance()
    assert_allclose(j, mc, rtol=0.15)
    # The states with the noisiest futures are ranked like Monte Carlo ranks them.
    assert list(np.argsort(j)) == list(np.argsort(mc))


def test_variance_discount_is_gamma_squared_for_the_monte_carlo_return() -> None:
    v = ReturnVariance(4, np.array([0.9, 0.5]), 0.1, 0.9)
    assert_allclose(v.gamma_bar, [0.81, 0.25])
    v = ReturnVariance(4, np.array([0.9]), 0.1, 0.9, target_lambda=0.5)
    assert_allclose(v.gamma_bar, [0.2025])
    with pytest.raises(ValueError):
        ReturnVariance(4, np.array([0.9]), 0.1, 0.9, target_lambda=1.5)


def test_visit_counts_count_and_decay() -> None:
    vc = VisitCounter(2, n_tilings=4, width=0.5, memory_size=512)
    x, y = np.array([0.1, 0.1]), np.array([0.9, 0.9])
    ax, ay = vc.active(x), vc.active(y)
    assert vc.mean_count(ax) == 0.0
    for _ in range(10):
        vc.update(ax)
    assert vc.mean_count(ax) == pytest.approx(10.0)
    assert vc.mean_count(ay) < 10.0  # far away: (mostly) other tiles
    d = VisitCounter(2, n_tilings=4, width=0.5, memory_size=512, decay=0.5)
    for _ in range(3):
        d.update(ax)
    assert d.mean_count(ax) == pytest.approx(1 + 0.5 + 0.25)
    e = VisitCounter(2, n_tilings=4, width=0.5, memory_size=512, decay=0.5)
    e.load_state_dict(d.state_dict())
    assert e.mean_count(ax) == pytest.approx(d.mean_count(ax))


def test_recent_error_is_the_rms_of_delta_over_one_minus_gamma() -> None:
    r = RecentError(np.array([0.95, 0.5]), time_constant_steps=10)
    for _ in range(500):
        r.update(np.array([0.05 * 0.02, 0.5 * 0.02]))  # a 0.02 rad error on both
    assert_allclose(r.error_rad, [0.02, 0.02], rtol=1e-6)
    r2 = RecentError(np.array([0.95, 0.5]), time_constant_steps=10)
    r2.load_state_dict(r.state_dict())
    assert_allclose(r2.error_rad, r.error_rad)
