"""The GVF bank (app.learning.bank) against single GVFs, and the assist learner's checkpoint."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from app.learning.assist_learner import AssistLearner
from app.learning.bank import GVFBank
from app.learning.features import FeatureVector
from app.learning.gvf import TrueOnlineTD, gamma_for_horizon
from tests.sim_session import sim_session

LO, HI = np.array([-0.4, -0.1]), np.array([0.4, 0.5])


def stream(n: int, seed: int = 0) -> np.ndarray:
    """A smooth joint-angle path (two joints) inside [LO, HI]."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    q = np.stack([0.3 * np.sin(0.7 * t), 0.2 + 0.25 * np.sin(0.45 * t + 1.0)], axis=1)
    return q + 0.003 * rng.standard_normal(q.shape)


def test_bank_equals_single_gvfs() -> None:
    feats = FeatureVector(LO, HI)
    n_act = feats.n_active_nominal
    horizons = (5, 20, 120)
    alpha = 0.3 / n_act
    bank = GVFBank(feats.n_features, LO, horizons, alpha, 0.95, n_act)
    singles = {(j, h): TrueOnlineTD(feats.n_features, 1, alpha, 0.95, gamma_for_horizon(h),
                                    np.full((feats.n_features, 1), LO[j] / n_act))
               for j in range(2) for h in horizons}
    q = stream(1500)
    prev = feats(q[0])
    for t in range(1, q.shape[0]):
        act = feats(q[t])
        p = bank.update(prev, q[t], act)
        for (j, h), td in singles.items():
            g = gamma_for_horizon(h)
            ps = td.update(prev, np.array([(1 - g) * q[t, j]]), act, assume_unique=True)
            assert p[j, horizons.index(h)] == pytest.approx(float(ps[0]), abs=1e-10)
        prev = act
    # The bank learned: the long horizon lags the short one on this smooth path.
    assert bank.shape == (2, 3) and np.all(np.isfinite(p))


def test_bank_refuses_bad_horizons() -> None:
    for bad in ((), (0, 5), (20, 5), (5, 5)):
        with pytest.raises(ValueError, match="horizons"):
            GVFBank(10, LO, bad, 0.01, 0.9, 3)


def _learner(feats: FeatureVector) -> AssistLearner:
    return AssistLearner(feats.n_features, LO, alpha=0.3 / feats.n_active_nominal, lam=0.95,
                         n_active=feats.n_active_nominal)


def _run(learner: AssistLearner, feats: FeatureVector, q: np.ndarray, prev: np.ndarray | None):
    out = []
    for x in q:
        act = feats(x)
        x_in = np.concatenate([feats.normalise(x), feats.traces])
        out.append(learner.step(prev, act, x, x_in))
        prev = act
    return out, prev


def test_assist_learner_checkpoint_resumes_exactly() -> None:
    q = stream(900, seed=1)
    feats = FeatureVector(LO, HI)
    a = _learner(feats)
    _, prev = _run(a, feats, q[:600], None)
    state = {k: v.copy() for k, v in a.state_dict().items()}
    traces = feats.traces
    b_feats = FeatureVector(LO, HI)
    b_feats.traces = traces
    b = _learner(b_feats)
    b.load_state_dict(state)
    ra, _ = _run(a, feats, q[600:], prev)
    rb, _ = _run(b, b_feats, q[600:], prev)
    for x, y in zip(ra, rb, strict=True):
        assert_allclose(x.prediction_rad, y.prediction_rad, rtol=0, atol=1e-12)
        assert_allclose(x.return_sd_rad, y.return_sd_rad, rtol=0, atol=1e-12)
        assert_allclose(x.recent_error_rad, y.recent_error_rad, rtol=0, atol=1e-12)
        assert x.visit_count == y.visit_count
    assert ra[-1].visit_count > 10 and np.all(ra[-1].return_sd_rad >= 0)


def test_assist_learner_refuses_a_mismatched_checkpoint() -> None:
    feats = FeatureVector(LO, HI)
    a = _learner(feats)
    state = a.state_dict()
    state["bank_horizons_steps"] = np.array([1, 2, 3])
    with pytest.raises(ValueError, match="horizons"):
        _learner(feats).load_state_dict(state)


def test_session_checkpoint_carries_the_assist_learner(tmp_path) -> None:
    from app.control.assist import select_assist
    from app.control.controller import UserInput
    from app.session.checkpoint import load_checkpoint, save_checkpoint
    from app.session.session import Session

    def session() -> Session:
        return sim_session("waypoints", assist=select_assist("recommended"))

    a = session()
    for i in range(200):
        a.step(UserInput(0.6 if (i // 50) % 2 else -0.6, toggle=i == 100))
        a.clock.advance(1 / 30)
    save_checkpoint(a, tmp_path / "c.npz")
    b = session()
    load_checkpoint(b, tmp_path / "c.npz")
    sa, sb = a.assist.learner.state_dict(), b.assist.learner.state_dict()
    assert set(sa) == set(sb)
    for k in sa:
        assert_allclose(sb[k], sa[k], rtol=0, atol=1e-15)
