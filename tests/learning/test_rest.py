"""The rest predictor (app.learning.rest): where the arm next dwells, toggles to go, spread;
against Monte Carlo averages on a hand-made circuit, and its checkpoint."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from app.learning.rest import RestPredictor
from tests.sim_session import sim_session

DWELL = 5


def leg(rp: RestPredictor, start: np.ndarray, end: np.ndarray, n_move: int = 40, toggle_at: int | None = None,
        learning: bool = True, probe: list | None = None) -> None:
    """Move in a straight line from ``start`` to ``end`` (angles = normalised inputs), then rest
    long enough for a dwell; ``probe`` collects the predictions along the way."""
    for i in range(n_move):
        x = start + (end - start) * (i + 1) / n_move
        tiles = rp.features(x)
        rp.step(tiles, x, x, moved=True, toggled=toggle_at == i, learning=learning)
        if probe is not None:
            probe.append(rp.predict(rp.features(x)))
    for _ in range(DWELL + 3):
        tiles = rp.features(end)
        rp.step(tiles, end, end, moved=False, toggled=False, learning=learning)


A, B, C = np.array([0.1, 0.1]), np.array([0.8, 0.3]), np.array([0.4, 0.9])


def circuit(rp: RestPredictor, probe: dict | None = None) -> None:
    for name, (s, e, tog) in {"ab": (A, B, 10), "bc": (B, C, None), "ca": (C, A, 20)}.items():
        leg(rp, s, e, toggle_at=tog, probe=None if probe is None else probe.setdefault(name, []))


def test_learns_the_next_dwell_and_whether_the_way_there_is_direct() -> None:
    rp = RestPredictor(2, dwell_steps=DWELL, few_toggles=0)
    for _ in range(40):
        circuit(rp)
    probe: dict = {}
    circuit(rp, probe)
    for name, end in (("ab", B), ("bc", C), ("ca", A)):
        for r, _, sd, count in probe[name][5:-5]:  # away from the legs' ends, where tiles are shared
            assert_allclose(r, end, atol=0.04)  # the legs end 0.4 to 0.8 apart
            assert sd.max() < 0.05 and count > 50
    # direct (no toggle to go, few_toggles=0): not before the toggle of leg ab, after it yes;
    # all along leg bc
    d_ab = [d for _, d, _, _ in probe["ab"]]
    assert d_ab[3] == pytest.approx(0.0, abs=0.15) and d_ab[30] == pytest.approx(1.0, abs=0.15)
    assert min(d for _, d, _, _ in probe["bc"][5:-5]) > 0.85


def test_an_unfamiliar_state_has_a_large_spread_and_no_visits() -> None:
    rp = RestPredictor(2, dwell_steps=DWELL)
    r, k, sd, count = rp.predict(rp.features(np.array([0.5, 0.5])))
    assert_allclose(r, 0.0) and k == 0.0
    assert_allclose(sd, 1.0) and count == 0.0


def test_mean_and_spread_match_monte_carlo_when_the_rest_varies() -> None:
    """From the same start the arm rests at B or at C with probability 1/2: R tends to the
    mean outcome and the spread to the Monte Carlo standard deviation about it."""
    rng = np.random.default_rng(3)
    rp = RestPredictor(2, dwell_steps=DWELL, alpha=0.01)  # noise of the estimate ~0.007
    start = np.array([0.5, 0.5])
    far_b, far_c = np.array([0.9, 0.1]), np.array([0.9, 0.9])  # far from the start's tiles
    outcomes = []
    for _ in range(2000):
        rp.dwells[:] = 0.0  # the same history each time
        end = far_b if rng.random() < 0.5 else far_c
        outcomes.append(end)
        x = start.copy()
        rp.step(rp.features(x), x, x, moved=True, toggled=False)
        for _ in range(DWELL + 1):
            rp.step(rp.features(end), end, end, moved=False, toggled=False)
    rp.dwells[:] = 0.0
    r, _, sd, _ = rp.predict(rp.features(start))
    mc = np.array(outcomes)
    assert_allclose(r, mc.mean(axis=0), atol=0.03)
    assert_allclose(sd, np.sqrt(((mc - mc.mean(axis=0)) ** 2).mean(axis=0)), atol=0.03)  # 0 and 0.4


def test_a_second_dwell_at_the_same_place_keeps_the_history() -> None:
    rp = RestPredictor(2, dwell_steps=DWELL)
    leg(rp, A, B)
    leg(rp, B, C)
    hist = rp.dwells.copy()
    assert_allclose(hist, np.r_[C, B])
    leg(rp, C, C + 0.01, n_move=2)  # a small correction, then rest again
    assert_allclose(rp.dwells, hist)


def test_no_learning_while_learning_is_off() -> None:
    rp = RestPredictor(2, dwell_steps=DWELL)
    leg(rp, A, B, learning=False)
    assert not rp.w.any() and not rp.counts.any()


def test_checkpoint_resumes_exactly_mid_stretch() -> None:
    a = RestPredictor(2, dwell_steps=DWELL)
    for _ in range(3):
        circuit(a)
    for i in range(15):  # part of a leg: the stretch in progress is part of the state
        x = A + (B - A) * (i + 1) / 40
        a.step(a.features(x), x, x, moved=True, toggled=i == 3)
    b = RestPredictor(2, dwell_steps=DWELL)
    b.load_state_dict({k: v.copy() for k, v in a.state_dict().items()})
    pa: dict = {}
    pb: dict = {}
    for rp, probe in ((a, pa), (b, pb)):
        leg(rp, A + (B - A) * 15 / 40, B, n_move=25)
        circuit(rp, probe)
    for name in pa:
        for x, y in zip(pa[name], pb[name], strict=True):
            for u, v in zip(x, y, strict=True):
                assert_allclose(u, v, rtol=0, atol=0)


def test_checkpoint_that_does_not_fit_is_refused() -> None:
    state = RestPredictor(2).state_dict()
    with pytest.raises(ValueError, match="do not fit"):
        RestPredictor(3).load_state_dict(state)
    bad = dict(state, counters=np.array([10**6, 0, 0, 0]))
    with pytest.raises(ValueError, match="out of range"):
        RestPredictor(2).load_state_dict(bad)
    for counters in ([0, 0, -1, 0], [0, 0, 0, -5]):
        with pytest.raises(ValueError, match="out of range"):
            RestPredictor(2).load_state_dict(dict(state, counters=np.array(counters)))
    # Tile indices into w: negative ones would wrap, too large ones fail later in the loop.
    for value in (-1, state["w"].shape[0]):
        tiles = state["tiles"].copy()
        tiles[0, 0] = value
        with pytest.raises(ValueError, match="tile indices outside"):
            RestPredictor(2).load_state_dict(dict(state, tiles=tiles))


def test_the_session_teaches_the_rest_predictor_from_its_own_commands() -> None:
    """Moving, then resting 2 s (the default dwell): the rest predictor ends a stretch
    there, learns it as the place the arm rests and moves its dwell history on."""
    from app.control.assist import select_assist
    from app.control.controller import UserInput

    s = sim_session("waypoints", assist=select_assist("follow"))
    clock = s.clock
    rest = s.assist.learner.rest
    for i in range(60 + 70):
        s.step(UserInput(0.6 if i < 60 else 0.0))
        clock.advance(1 / 30)
    assert rest.counts.sum() > 0  # the stretch of motion was learned from
    where = s.assist.signals
    assert where is not None and where.rest_rad is not None
    n = rest.n_joints
    assert_allclose(rest.dwells[:n], s.features.normalise(s.angles), atol=1e-9)


def test_an_assist_checkpoint_without_the_rest_predictor_still_loads() -> None:
    from app.learning.assist_learner import AssistLearner
    from app.learning.features import FeatureVector

    f = FeatureVector(np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    a = AssistLearner(f.n_features, np.array([-1.0, -1.0]), alpha=0.01, lam=0.9, n_active=f.n_active_nominal)
    old = {k: v for k, v in a.state_dict().items() if not k.startswith("rest_")}
    b = AssistLearner(f.n_features, np.array([-1.0, -1.0]), alpha=0.01, lam=0.9, n_active=f.n_active_nominal)
    b.load_state_dict(old)
    assert not b.rest.w.any()
    with pytest.raises(KeyError):
        b.load_state_dict({k: v for k, v in a.state_dict().items() if k != "rest_w"})


def test_a_command_the_safety_filter_stops_is_rest_for_the_rest_predictor() -> None:
    """The user pushes a joint that sits at its limit: the request is not zero but the
    safety filter sends zero, the arm does not move, and after the dwell time the rest
    predictor has seen a dwell (it counts what was sent, not what was asked)."""
    from app.control.assist import select_assist
    from app.control.controller import UserInput
    from app.tasks import load_task

    task = load_task("waypoints")
    # The attended joint at its upper limit.
    s = sim_session("waypoints", at_rad={task.joints[0]: task.hi_rad[0]}, assist=select_assist("follow"))
    clock = s.clock
    rest = s.assist.learner.rest
    for _ in range(70):
        rec = s.step(UserInput(0.6))  # pushing further up
        clock.advance(1 / 30)
        assert rec.requested_rad_s[0] > 0.0 and rec.command_rad_s[0] == 0.0
    assert s.fault is None
    assert rest._still >= rest.dwell_steps  # at rest all along: a dwell
