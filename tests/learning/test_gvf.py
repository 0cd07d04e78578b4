"""Tests of True Online TD(lambda) (app.learning.gvf.TrueOnlineTD).

The reference implementations here use dense numpy vectors and the paper's
equations 2-4 (Sherstan et al. 2015, sec. II; van Seijen & Sutton 2014)
written out directly, never the class under test.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from app.learning import gvf as gvf_module
from app.learning.gvf import TrueOnlineTD, gamma_for_horizon, numba_available, resolve_backend

BACKENDS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(not numba_available(),
                                                                      reason="numba not installed"))]


def dense(active: list[int] | np.ndarray, n: int) -> np.ndarray:
    phi = np.zeros(n)
    phi[np.asarray(active, dtype=np.int64)] = 1.0
    return phi


def dense_true_online(phis, cumulants, gamma, lam, alpha, w0):
    """Eqs. 2-4 for one GVF with dense vectors; returns (w_t, e_t, delta_t) per step."""
    w_prev = w0.copy()  # w_{t-1}; at t = 0 take w_{-1} = w_0
    w = w0.copy()
    e = np.zeros_like(w0)
    out = []
    for t in range(len(phis) - 1):
        phi, phi_next = phis[t], phis[t + 1]
        delta = cumulants[t] + gamma * w @ phi_next - w_prev @ phi  # (2)
        e = gamma * lam * e + alpha * phi - alpha * gamma * lam * (e @ phi) * phi  # (3)
        w_next = w + delta * e + alpha * (w_prev @ phi - w @ phi) * phi  # (4)
        w_prev, w = w, w_next
        out.append((w.copy(), e.copy(), delta))
    return out


def online_lambda_return(phis, cumulants, gamma, lam, alpha, w0):
    """The online lambda-return algorithm (van Seijen & Sutton 2014), naively.

    For every horizon h = 1..T the pass restarts from w_0 and makes h updates
    ``w^h_{k+1} = w^h_k + alpha (G^{lambda|h}_k - w^h_k . phi_k) phi_k`` with the
    truncated (interim) lambda-return

        G^{lambda|h}_k = (1 - lambda) sum_{n=1}^{h-k-1} lambda^{n-1} G^{(n)}_k
                         + lambda^{h-k-1} G^{(h-k)}_k,
        G^{(n)}_k = sum_{i=1}^{n} gamma^{i-1} c_{k+i} + gamma^n w_{k+n-1} . phi_{k+n},

    where the bootstrap weights ``w_j = w^j_j`` are the final weights of the
    earlier pass with horizon ``j`` (all known when pass ``h`` runs, as
    ``k + n - 1 <= h - 1``). ``cumulants[k]`` is ``c_{k+1}``. Returns ``[w_1, ..., w_T]``.
    """
    T = len(phis) - 1
    diag = [w0.copy()]  # diag[j] = w^j_j

    def n_step(k: int, n: int) -> float:
        ret = sum(gamma ** (i - 1) * cumulants[k + i - 1] for i in range(1, n + 1))
        return ret + gamma**n * diag[k + n - 1] @ phis[k + n]

    for h in range(1, T + 1):
        w = w0.copy()
        for k in range(h):
            g = (1.0 - lam) * sum(lam ** (n - 1) * n_step(k, n) for n in range(1, h - k))
            g += lam ** (h - k - 1) * n_step(k, h - k)
            w = w + alpha * (g - w @ phis[k]) * phis[k]
        diag.append(w)
    return diag[1:]


# -- hand-computed steps -------------------------------------------------------------


def test_three_steps_by_hand_single_gvf() -> None:
    # alpha = 0.1, gamma = 0.5, lambda = 0.8 (gamma lambda = 0.4), w_0 = 0.
    # phi_0 = {0, 1}, phi_1 = {1, 2}, phi_2 = {2, 3}, phi_3 = {0, 3}; c = 1, 0, 2.
    td = TrueOnlineTD(4, 1, alpha=0.1, lam=0.8, gamma=0.5)
    # Step 0: delta = 1 + 0.5*0 - 0 = 1; e = 0.1 phi_0; w = w_0 + delta e.
    p = td.update(np.array([0, 1]), np.array([1.0]), np.array([1, 2]))
    assert_allclose(td.delta, [1.0])
    assert_allclose(td.e[:, 0], [0.1, 0.1, 0.0, 0.0])
    assert_allclose(td.w[:, 0], [0.1, 0.1, 0.0, 0.0])
    assert_allclose(p, [0.1])
    # Step 1: w_0.phi_1 = 0, w_1.phi_2 = 0 -> delta = 0;
    # e = 0.4 e_0 + 0.1 phi_1 - 0.1*0.4*(e_0.phi_1 = 0.1) phi_1 = [0.04, 0.136, 0.096, 0];
    # w = w_1 + 0 + 0.1 (0 - 0.1) phi_1 = [0.1, 0.09, -0.01, 0].
    p = td.update(np.array([1, 2]), np.array([0.0]), np.array([2, 3]))
    assert_allclose(td.delta, [0.0], atol=1e-15)
    assert_allclose(td.e[:, 0], [0.04, 0.136, 0.096, 0.0])
    assert_allclose(td.w[:, 0], [0.1, 0.09, -0.01, 0.0])
    assert_allclose(p, [-0.01])
    # Step 2: w_1.phi_2 = 0, w_2.phi_3 = 0.1 -> delta = 2 + 0.05 - 0 = 2.05;
    # e = 0.4 e_1 + 0.1 phi_2 - 0.1*0.4*0.096 phi_2 = [0.016, 0.0544, 0.13456, 0.09616];
    # w = w_2 + 2.05 e + 0.1 (0 + 0.01) phi_2.
    p = td.update(np.array([2, 3]), np.array([2.0]), np.array([0, 3]))
    assert_allclose(td.delta, [2.05])
    assert_allclose(td.e[:, 0], [0.016, 0.0544, 0.13456, 0.09616])
    assert_allclose(td.w[:, 0], [0.1328, 0.20152, 0.266848, 0.198128])
    assert_allclose(p, [0.1328 + 0.198128])


def test_three_steps_two_gvfs_match_dense_equations() -> None:
    n = 4
    gammas = np.array([0.5, 0.8])
    lam, alpha = 0.9, 0.1
    w0 = np.array([[0.1, -0.2], [0.3, 0.0], [-0.1, 0.4], [0.2, 0.1]])
    actives = [[0, 1], [1, 2], [2, 3], [0, 3]]
    cum = np.array([[1.0, -0.5], [0.5, 0.25], [-1.0, 2.0]])
    phis = [dense(a, n) for a in actives]

    td = TrueOnlineTD(n, 2, alpha=alpha, lam=lam, gamma=gammas, w0=w0)
    steps = [td.update(np.array(actives[t]), cum[t], np.array(actives[t + 1])) for t in range(3)]
    ws, es, deltas = [], [], []
    td2 = TrueOnlineTD(n, 2, alpha=alpha, lam=lam, gamma=gammas, w0=w0)
    for t in range(3):
        td2.update(np.array(actives[t]), cum[t], np.array(actives[t + 1]))
        ws.append(td2.w.copy())
        es.append(td2.e)
        deltas.append(td2.delta.copy())

    for j in range(2):
        g = gammas[j]
        # Written out: w_{-1} = w_0, e_{-1} = 0.
        w_m1, w_0 = w0[:, j], w0[:, j]
        d0 = cum[0, j] + g * w_0 @ phis[1] - w_m1 @ phis[0]
        e0 = alpha * phis[0]
        w_1 = w_0 + d0 * e0 + alpha * (w_m1 @ phis[0] - w_0 @ phis[0]) * phis[0]
        d1 = cum[1, j] + g * w_1 @ phis[2] - w_0 @ phis[1]
        e1 = g * lam * e0 + alpha * phis[1] - alpha * g * lam * (e0 @ phis[1]) * phis[1]
        w_2 = w_1 + d1 * e1 + alpha * (w_0 @ phis[1] - w_1 @ phis[1]) * phis[1]
        d2 = cum[2, j] + g * w_2 @ phis[3] - w_1 @ phis[2]
        e2 = g * lam * e1 + alpha * phis[2] - alpha * g * lam * (e1 @ phis[2]) * phis[2]
        w_3 = w_2 + d2 * e2 + alpha * (w_1 @ phis[2] - w_2 @ phis[2]) * phis[2]
        for t, (w_ref, e_ref, d_ref) in enumerate(((w_1, e0, d0), (w_2, e1, d1), (w_3, e2, d2))):
            assert_allclose(ws[t][:, j], w_ref, rtol=1e-13, atol=1e-15)
            assert_allclose(es[t][:, j], e_ref, rtol=1e-13, atol=1e-15)
            assert_allclose(deltas[t][j], d_ref, rtol=1e-13, atol=1e-15)
            assert_allclose(steps[t][j], w_ref @ phis[t + 1], rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("gammas", [[0.95, 0.99], [0.5, 0.8, 0.9, 0.95, 0.97, 0.98, 0.99, 0.995]])
def test_long_stream_matches_dense_equations_through_many_folds(gammas: list[float], backend: str) -> None:
    # The learner defers the dense terms (trace decay into a scale, delta e into an
    # accumulator) and folds them in every ~67 steps at gamma lambda = 0.9025; over
    # thousands of steps, without reading w in between (reading w folds), its
    # predictions must stay those of the dense equations. Two GVFs take the
    # plain-float path between folds, eight the array path.
    rng = np.random.default_rng(11)
    n, T, lam, alpha = 120, 3000, 0.95, 0.3 / 13
    gammas = np.array(gammas)
    k = gammas.size
    w0 = rng.normal(0.0, 0.1, size=(n, k))
    actives = [np.sort(rng.choice(n, 12, replace=False)) for _ in range(T + 1)]
    for t in range(0, T, 3):  # runs of the very same array (the arm at rest)
        actives[t + 1] = actives[t]
    cum = rng.normal(size=(T, k))
    td = TrueOnlineTD(n, k, alpha=alpha, lam=lam, gamma=gammas, w0=w0, backend=backend)
    preds = np.array([td.update(actives[t], cum[t], actives[t + 1], assume_unique=True) for t in range(T)])
    for j, g in enumerate(gammas):
        phis = [dense(a, n) for a in actives]
        ref = dense_true_online(phis, cum[:, j], g, lam, alpha, w0[:, j])
        ref_pred = np.array([w @ phis[t + 1] for t, (w, _e, _d) in enumerate(ref)])
        assert_allclose(preds[:, j], ref_pred, rtol=0, atol=1e-10)
        assert_allclose(td.w[:, j], ref[-1][0], rtol=0, atol=1e-11)
        assert_allclose(td.e[:, j], ref[-1][1], rtol=0, atol=1e-13)


# -- forward view ----------------------------------------------------------------------


@st.composite
def small_problem(draw):
    n = draw(st.integers(3, 6))
    T = draw(st.integers(1, 8))
    subsets = st.lists(st.integers(0, n - 1), min_size=1, max_size=n, unique=True)
    actives = [sorted(draw(subsets)) for _ in range(T + 1)]
    cum = draw(st.lists(st.floats(-2.0, 2.0), min_size=T, max_size=T))
    gamma = draw(st.floats(0.0, 0.99))
    lam = draw(st.floats(0.0, 1.0))
    alpha = draw(st.floats(0.01, 0.5)) / n
    w0 = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n)))
    return n, actives, np.array(cum), gamma, lam, alpha, w0


@settings(max_examples=60, deadline=None)
@given(small_problem())
def test_equals_online_lambda_return_forward_view(problem) -> None:
    n, actives, cum, gamma, lam, alpha, w0 = problem
    phis = [dense(a, n) for a in actives]
    forward = online_lambda_return(phis, cum, gamma, lam, alpha, w0)
    td = TrueOnlineTD(n, 1, alpha=alpha, lam=lam, gamma=gamma, w0=w0[:, None])
    for t in range(len(actives) - 1):
        td.update(np.array(actives[t]), cum[t : t + 1], np.array(actives[t + 1]))
        assert_allclose(td.w[:, 0], forward[t], rtol=0, atol=1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
@settings(max_examples=30, deadline=None)
@given(problem=small_problem())
def test_matches_dense_equations_on_random_problems(problem, backend: str) -> None:
    n, actives, cum, gamma, lam, alpha, w0 = problem
    phis = [dense(a, n) for a in actives]
    ref = dense_true_online(phis, cum, gamma, lam, alpha, w0)
    td = TrueOnlineTD(n, 1, alpha=alpha, lam=lam, gamma=gamma, w0=w0, backend=backend)
    for t, (w_ref, e_ref, d_ref) in enumerate(ref):
        td.update(np.array(actives[t]), cum[t : t + 1], np.array(actives[t + 1]))
        assert_allclose(td.w[:, 0], w_ref, rtol=1e-12, atol=1e-13)
        assert_allclose(td.e[:, 0], e_ref, rtol=1e-12, atol=1e-13)
        assert_allclose(td.delta[0], d_ref, rtol=1e-12, atol=1e-13)


def test_forward_view_reference_is_not_trivially_equal() -> None:
    # Guard for the reference itself: with lambda = 1 and a longer horizon the
    # online lambda-return differs from plain one-step TD(0), so the equivalence
    # test above really compares two different computations.
    n = 3
    actives = [[0], [1], [2], [0], [1]]
    phis = [dense(a, n) for a in actives]
    cum = np.array([1.0, 0.0, -1.0, 0.5])
    fw = online_lambda_return(phis, cum, 0.9, 1.0, 0.2, np.zeros(n))[-1]
    td0 = dense_true_online(phis, cum, 0.9, 0.0, 0.2, np.zeros(n))[-1][0]
    assert np.abs(fw - td0).max() > 1e-3


# -- several GVFs at once --------------------------------------------------------------


def test_several_gvfs_equal_independent_single_learners() -> None:
    rng = np.random.default_rng(3)
    n, gammas, lam, alpha = 50, np.array([0.0, 0.5, 0.9, 0.98]), 0.95, 0.3 / 8
    w0 = rng.normal(size=(n, gammas.size))
    joint = TrueOnlineTD(n, gammas.size, alpha, lam, gammas, w0)
    singles = [TrueOnlineTD(n, 1, alpha, lam, g, w0[:, j : j + 1]) for j, g in enumerate(gammas)]
    active = rng.choice(n, 8, replace=False)
    for _ in range(800):
        nxt = rng.choice(n, 8, replace=False)
        c = rng.normal(size=gammas.size)
        p = joint.update(active, c, nxt)
        for j, td in enumerate(singles):
            pj = td.update(active, c[j : j + 1], nxt)
            assert_allclose(p[j], pj[0], rtol=1e-10, atol=1e-12)
        active = nxt
    for j, td in enumerate(singles):
        assert_allclose(joint.w[:, j], td.w[:, 0], rtol=1e-10, atol=1e-12)
        assert_allclose(joint.e[:, j], td.e[:, 0], rtol=1e-10, atol=1e-30)


# -- traces and subnormal floats ---------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("gammas", [np.array([0.5, 0.9]), np.array([0.9, 0.99]), np.array([0.0, 0.95])])
def test_traces_never_hold_subnormal_floats(gammas: np.ndarray, backend: str) -> None:
    rng = np.random.default_rng(0)
    n = 40
    td = TrueOnlineTD(n, gammas.size, alpha=0.01, lam=0.9, gamma=gammas, backend=backend)
    tiny = np.finfo(float).tiny
    active = rng.choice(20, 6, replace=False)
    for _ in range(50):  # features 0..19 active, then never again
        nxt = rng.choice(20, 6, replace=False)
        td.update(active, rng.normal(size=gammas.size), nxt)
        active = nxt
    late = np.arange(30, 40)
    td.update(active, np.zeros(gammas.size), late)
    # gamma lambda = 0.45 decays a trace below 1e-308 in ~900 steps; 0.891 in ~6500.
    for step in range(7000):
        td.update(late, rng.normal(size=gammas.size), late)
        e = td.e
        nz = np.abs(e[e != 0])
        if nz.size:
            assert nz.min() >= tiny, f"subnormal trace entry at step {step}"
        assert np.all(np.isfinite(e))
    assert np.all(td.e[late] != 0)  # the active features keep their traces
    assert np.all(td.e[:20] == 0)  # the long-inactive ones were flushed to exactly 0


# -- the two backends -----------------------------------------------------------------------


def _arm_like_stream(rng: np.random.Generator, n: int, n_active: int, T: int) -> list[np.ndarray]:
    """Sorted active sets that drift slowly (a few indices change per step), with runs
    of the very same array (the arm at rest) and the bias always on."""
    cur = set(rng.choice(n - 1, n_active - 1, replace=False).tolist())
    out = [np.array(sorted(cur) + [n - 1])]
    for t in range(T):
        if t % 5 == 4:
            out.append(out[-1])
            continue
        for _ in range(int(rng.integers(0, 4))):
            cur.remove(rng.choice(sorted(cur)))
            cur.add(int(rng.choice(sorted(set(range(n - 1)) - cur))))
        out.append(np.array(sorted(cur) + [n - 1]))
    return out


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
@pytest.mark.parametrize("n_gvfs", [2, 3, 7, 64])
def test_numba_and_numpy_paths_agree(n_gvfs: int) -> None:
    # Several folds, repeated arrays, a mid-stream predict, a parameter change and
    # reading w (which materialises): both paths must stay equal to rounding.
    rng = np.random.default_rng(n_gvfs)
    n, T = 300, 900
    gammas = 1.0 - 1.0 / np.linspace(3, 100, n_gvfs)
    w0 = rng.normal(0.0, 0.1, (n, n_gvfs))
    stream = _arm_like_stream(rng, n, 21, T)
    cum = rng.normal(size=(T, n_gvfs))
    a = TrueOnlineTD(n, n_gvfs, 0.3 / 21, 0.95, gammas, w0, backend="numpy")
    b = TrueOnlineTD(n, n_gvfs, 0.3 / 21, 0.95, gammas, w0, backend="numba")
    for t in range(T):
        pa = a.update(stream[t], cum[t], stream[t + 1], assume_unique=True)
        pb = b.update(stream[t], cum[t], stream[t + 1], assume_unique=True)
        assert_allclose(pb, pa, rtol=1e-12, atol=1e-12)
        assert_allclose(b.delta, a.delta, rtol=1e-12, atol=1e-12)
        if t == 400:
            a.set_params(lam=0.8)
            b.set_params(lam=0.8)
        if t % 250 == 0:
            assert_allclose(b.predict(stream[t]), a.predict(stream[t]), rtol=1e-12, atol=1e-12)
            assert_allclose(b.w, a.w, rtol=1e-12, atol=1e-12)
    assert_allclose(b.w, a.w, rtol=1e-12, atol=1e-12)
    assert_allclose(b.e, a.e, rtol=1e-12, atol=1e-15)


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
def test_backend_can_be_switched_between_steps() -> None:
    rng = np.random.default_rng(2)
    n = 80
    stream = _arm_like_stream(rng, n, 9, 400)
    cum = rng.normal(size=(400, 3))
    ref = TrueOnlineTD(n, 3, 0.03, 0.9, [0.5, 0.9, 0.97], backend="numpy")
    td = TrueOnlineTD(n, 3, 0.03, 0.9, [0.5, 0.9, 0.97], backend="numba")
    for t in range(400):
        if t % 50 == 0:
            td.backend = "numpy" if td.backend == "numba" else "numba"
        assert_allclose(td.update(stream[t], cum[t], stream[t + 1], assume_unique=True),
                        ref.update(stream[t], cum[t], stream[t + 1], assume_unique=True), rtol=1e-12, atol=1e-12)


def test_backend_choice_and_fallback_without_numba(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DPCC_LEARNER_BACKEND", raising=False)
    assert resolve_backend("numpy") == "numpy"
    assert resolve_backend("auto") == ("numba" if numba_available() else "numpy")
    monkeypatch.setenv("DPCC_LEARNER_BACKEND", "numpy")
    assert TrueOnlineTD(4, 1, 0.1, 0.9, 0.5).backend == "numpy"
    with pytest.raises(ValueError):
        resolve_backend("fortran")
    monkeypatch.delenv("DPCC_LEARNER_BACKEND")
    monkeypatch.setattr(gvf_module, "_numba_module", None)  # as if numba were not installed
    assert not numba_available()
    assert TrueOnlineTD(4, 1, 0.1, 0.9, 0.5).backend == "numpy"  # auto falls back
    with pytest.raises(ImportError, match="numba"):
        TrueOnlineTD(4, 1, 0.1, 0.9, 0.5, backend="numba")  # an explicit ask does not


@pytest.mark.parametrize("backend", BACKENDS)
def test_out_of_range_features_and_bad_cumulants_are_refused(backend: str) -> None:
    td = TrueOnlineTD(6, 2, 0.1, 0.9, [0.5, 0.9], backend=backend)
    w = td.w.copy()
    for bad in (np.array([0, 6]), np.array([7])):
        with pytest.raises(IndexError):
            td.update(bad, np.zeros(2), np.array([1]), assume_unique=True)
        with pytest.raises(IndexError):
            td.update(np.array([1]), np.zeros(2), bad, assume_unique=True)
    with pytest.raises(ValueError):
        td.update(np.array([0]), np.zeros(3), np.array([1]), assume_unique=True)
    assert_array_equal(td.w, w)


@pytest.mark.parametrize("backend", BACKENDS)
def test_fold_visits_only_features_with_a_live_trace(backend: str) -> None:
    # A large memory must cost nothing per step: a fold touches only features
    # whose trace may be nonzero. Weights of features never active stay exactly
    # as initialised (NaN there would spread if a fold visited them), and a
    # feature whose trace has decayed to zero drops out of the set.
    n = 5000
    w0 = np.zeros((n, 2))
    w0[100:] = np.nan
    td = TrueOnlineTD(n, 2, 0.05, 0.9, [0.5, 0.9], w0, backend=backend)
    rng = np.random.default_rng(0)
    for _ in range(300):
        td.update(rng.choice(50, 5, replace=False), rng.normal(size=2), rng.choice(50, 5, replace=False))
    assert np.isfinite(td.w[:100]).all()
    assert np.isnan(td.w[100:]).all()
    late = np.arange(60, 65)
    for _ in range(3000):  # features 0..49 go quiet; their traces decay to exact zero
        td.update(late, rng.normal(size=2), late)
    td.state_dict()  # folds
    assert td._marks[0].nonzero()[0].tolist() == late.tolist()


# -- the public interface ------------------------------------------------------------------


def test_interface_shapes_and_predictions() -> None:
    td = TrueOnlineTD(10, 3, alpha=0.05, lam=0.9, gamma=[0.1, 0.5, 0.9])
    assert td.w.shape == (10, 3)
    assert td.e.shape == (10, 3)
    td.w[...] = np.arange(30.0).reshape(10, 3)  # w is a writable view
    assert_allclose(td.predict(np.array([1, 4])), [3 + 12, 4 + 13, 5 + 14])
    p = td.update(np.array([1, 4]), np.array([1.0, 2.0, 3.0]), np.array([2, 7, 9]))
    assert p.shape == (3,)
    assert_allclose(p, td.predict(np.array([2, 7, 9])))
    assert_allclose(p, td.w[[2, 7, 9]].sum(axis=0))


def test_duplicate_active_indices_count_once() -> None:
    a = TrueOnlineTD(6, 2, alpha=0.1, lam=0.9, gamma=[0.5, 0.9], w0=np.full((6, 2), 0.1))
    b = TrueOnlineTD(6, 2, alpha=0.1, lam=0.9, gamma=[0.5, 0.9], w0=np.full((6, 2), 0.1))
    assert_allclose(a.predict(np.array([0, 0, 1])), b.predict(np.array([0, 1])))
    for step in range(5):
        c = np.array([1.0, -1.0]) * (step + 1)
        pa = a.update(np.array([0, 0, 1, 1]), c, np.array([3, 2, 3, 2]))
        pb = b.update(np.array([0, 1]), c, np.array([2, 3]))
        assert_allclose(pa, pb)
        assert_allclose(a.w, b.w)
        assert_allclose(a.e, b.e)
        pa = a.update(np.array([2, 3, 3]), -c, np.array([1, 0, 0, 1]))
        pb = b.update(np.array([2, 3]), -c, np.array([0, 1]))
        assert_allclose(pa, pb)
        assert_allclose(a.w, b.w)


BAD_PARAMS = [
    {"gamma": 1.0}, {"gamma": -0.1}, {"gamma": float("nan")}, {"gamma": [0.5, 1.2]},
    {"gamma": [0.1, 0.2, 0.3]},  # wrong number of GVFs
    {"lam": -0.01}, {"lam": 1.01}, {"lam": float("nan")},
    {"alpha": 0.0}, {"alpha": -0.1}, {"alpha": float("nan")}, {"alpha": float("inf")},
    {"alpha": 0.2, "gamma": 1.5}, {"alpha": 0.2, "lam": 0.5, "gamma": [0.1, 0.2, 0.3]},
]


@pytest.mark.parametrize("bad", BAD_PARAMS)
def test_set_params_rejects_bad_values_and_changes_nothing(bad: dict) -> None:
    td = TrueOnlineTD(5, 2, alpha=0.1, lam=0.9, gamma=[0.5, 0.8])
    twin = TrueOnlineTD(5, 2, alpha=0.1, lam=0.9, gamma=[0.5, 0.8])
    with pytest.raises(ValueError):
        td.set_params(**bad)
    assert td.alpha == 0.1 and td.lam == 0.9
    assert_array_equal(td.gamma, [0.5, 0.8])
    for t in range(3):  # and it still learns exactly like an untouched learner
        args = (np.array([t, t + 1]), np.array([1.0, 2.0]), np.array([t + 1, t + 2]))
        assert_allclose(td.update(*args), twin.update(*args))


@pytest.mark.parametrize("bad", [{"gamma": 1.0}, {"lam": 2.0}, {"alpha": 0.0}, {"gamma": float("nan")}])
def test_constructor_rejects_bad_values(bad: dict) -> None:
    kwargs = {"alpha": 0.1, "lam": 0.9, "gamma": 0.5, **bad}
    with pytest.raises(ValueError):
        TrueOnlineTD(5, 1, **kwargs)


def test_set_params_takes_effect() -> None:
    td = TrueOnlineTD(4, 2, alpha=0.1, lam=0.9, gamma=[0.5, 0.8])
    td.set_params(alpha=0.2, lam=0.0, gamma=0.3)
    assert td.alpha == 0.2 and td.lam == 0.0
    assert_array_equal(td.gamma, [0.3, 0.3])
    td.update(np.array([0]), np.array([1.0, 1.0]), np.array([1]))
    assert_allclose(td.w[0], [0.2, 0.2])  # delta = 1, e = alpha phi


def test_state_dict_round_trip_gives_identical_future() -> None:
    rng = np.random.default_rng(5)
    n = 30
    a = TrueOnlineTD(n, 2, alpha=0.02, lam=0.95, gamma=[0.8, 0.95], w0=rng.normal(size=(n, 2)))
    stream = [rng.choice(n, 5, replace=False) for _ in range(601)]
    cums = rng.normal(size=(600, 2))
    for t in range(300):
        a.update(stream[t], cums[t], stream[t + 1])
    state = a.state_dict()
    p_at_save = a.predict(stream[300])
    b = TrueOnlineTD(n, 2, alpha=0.5, lam=0.1, gamma=[0.1, 0.2])
    b.load_state_dict(state)
    for t in range(300, 600):  # also after the state dict was taken: it must be a copy
        pa = a.update(stream[t], cums[t], stream[t + 1])
        pb = b.update(stream[t], cums[t], stream[t + 1])
        assert_allclose(pa, pb, rtol=1e-12, atol=1e-14)
    assert_allclose(a.w, b.w, rtol=1e-12, atol=1e-14)
    c = TrueOnlineTD(n, 2, alpha=0.5, lam=0.1, gamma=[0.1, 0.2])
    c.load_state_dict(state)  # the saved state was not changed by a's further steps
    assert_array_equal(c.predict(stream[300]), p_at_save)
    assert_array_equal(c.w, state["w"])
    assert not np.allclose(c.w, a.w)


def test_state_dict_of_fresh_learner_and_shape_check() -> None:
    a = TrueOnlineTD(4, 1, alpha=0.1, lam=0.9, gamma=0.5)
    b = TrueOnlineTD(4, 1, alpha=0.3, lam=0.5, gamma=0.1)
    b.update(np.array([0]), np.array([1.0]), np.array([1]))
    b.load_state_dict(a.state_dict())  # v_old "not yet" survives the round trip
    for t in range(3):
        args = (np.array([t]), np.array([1.0]), np.array([t + 1]))
        assert_allclose(a.update(*args), b.update(*args))
    with pytest.raises(ValueError):
        TrueOnlineTD(5, 1, alpha=0.1, lam=0.9, gamma=0.5).load_state_dict(a.state_dict())


def test_reset_traces_forgets_credit() -> None:
    td = TrueOnlineTD(4, 1, alpha=0.1, lam=0.9, gamma=0.5)
    td.update(np.array([0]), np.array([1.0]), np.array([1]))
    td.reset_traces()
    assert np.all(td.e == 0)
    w = td.w.copy()
    td.update(np.array([2]), np.array([1.0]), np.array([3]))
    # Only feature 2 (active now) changes: feature 0's old trace was forgotten.
    changed = np.flatnonzero(td.w[:, 0] != w[:, 0])
    assert_array_equal(changed, [2])


def test_gamma_for_horizon() -> None:
    assert gamma_for_horizon(20) == pytest.approx(0.95)
    assert gamma_for_horizon(1) == 0.0
    for bad in (0.5, 0, float("nan")):
        with pytest.raises(ValueError):
            gamma_for_horizon(bad)


@pytest.mark.parametrize("n_gvfs", [2, 6])  # the plain-float path for a few GVFs, the array path for many
@pytest.mark.parametrize("extra", [-1, 1, "one"])
def test_wrong_length_cumulant_raises_and_changes_nothing(n_gvfs: int, extra: int | str) -> None:
    td = TrueOnlineTD(8, n_gvfs, alpha=0.1, lam=0.9, gamma=np.linspace(0.5, 0.9, n_gvfs))
    td.update(np.array([0, 3]), np.ones(n_gvfs), np.array([1, 3]))
    before = {k: v.copy() for k, v in td.state_dict().items()}
    # A single value would broadcast to every GVF; one too few used to be cut off silently.
    bad = np.ones(1) if extra == "one" else np.ones(n_gvfs + int(extra))
    with pytest.raises(ValueError, match="cumulant"):
        td.update(np.array([1, 3]), bad, np.array([2, 3]))
    after = td.state_dict()
    for k, v in before.items():
        assert_array_equal(after[k], v, err_msg=k)
