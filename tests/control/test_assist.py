"""Assistance strategies (app.control.assist): the paper's rules around every strategy,
the paper's numbers bit for bit, confidence gating, the multi-timescale blend."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from app.control.assist import ASSISTS, assist_names, assist_step, select_assist
from app.control.controller import ControllerState, UserInput, control_step
from app.control.safety import SafetyFilter
from app.control.settings import ControlSettings
from app.learning.assist_learner import AssistSignals

DPCC = ControlSettings(mode="dpcc", k=0.1, rate_hz=30.0)
ANGLES = np.array([0.1, 0.2, 0.3])
PRED = np.array([0.3, 0.1, 0.5])
H_PAPER = np.full(3, 20.0)
HORIZONS = (5, 20, 80)


def signals(pred: np.ndarray | None = None, sd: float = 0.0, err: float = 0.0, visits: float = 1e9,
            horizons: tuple[int, ...] = HORIZONS) -> AssistSignals:
    """Hand-made learned signals: every horizon predicts ``pred`` (default: PRED)."""
    p = np.repeat((PRED if pred is None else pred)[:, None], len(horizons), axis=1)
    shape = p.shape
    return AssistSignals(horizons, p, np.full(shape, sd), np.full(shape, err), visits)


REST = ControllerState()


def step(name: str, user: UserInput, state: ControllerState = REST, t_s: float = 10.0,
         sig: AssistSignals | None = None, settings_: ControlSettings = DPCC, **params: float):
    return assist_step(ANGLES, PRED, H_PAPER, signals() if sig is None else sig, user, state, settings_, t_s,
                       select_assist(name, params))


ALL = assist_names()


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3).map(np.array),
    st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3).map(np.array),
    st.floats(-2.0, 2.0), st.booleans(), st.integers(0, 2), st.floats(0.0, 3.0), st.floats(0.01, 1.0),
    st.sampled_from(["tpc", "dpcc"]),
)
def test_paper_is_control_step_bit_for_bit(q, p, u, toggle, attended, since, k, mode) -> None:
    s = DPCC.replace(k=k, mode=mode)
    state = ControllerState(attended=attended, last_toggle_s=10.0 - since, toggles=4)
    v0, st0, i0 = control_step(q, p, UserInput(u, toggle), state, s, 10.0)
    v1, st1, i1, out = assist_step(q, p, H_PAPER, None, UserInput(u, toggle), state, s, 10.0, select_assist("paper"))
    assert v0.tobytes() == v1.tobytes()
    assert st0 == st1 and i0 == i1


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("signal", [0.0, 0.04, -0.05])
def test_no_motion_while_the_user_rests(name: str, signal: float) -> None:
    v, _, info, out = step(name, UserInput(signal))
    assert_array_equal(v, 0.0)
    assert not info.dpcc_engaged
    assert_array_equal(out.strength, 0.0)


@pytest.mark.parametrize("name", ALL)
def test_hold_after_toggle_then_assist(name: str) -> None:
    _, state, info, _ = step(name, UserInput(0.0, toggle=True), t_s=2.0)
    assert info.toggled and state.attended == 1
    for t in (2.0 + 1 / 30, 2.3, 2.49):
        v, _, info, out = step(name, UserInput(0.5), state, t_s=t)
        assert_allclose(v, [0.0, 0.1, 0.0])  # only the attended joint moves
        assert not info.dpcc_engaged and not out.strength.any()
    v, _, info, _ = step(name, UserInput(0.5), state, t_s=2.5)
    assert v[1] == pytest.approx(0.1)
    # settle: no rest prediction in these signals, so (by its rule) nothing else moves
    if ASSISTS[select_assist(name).strategy_name].drives and name != "settle":
        assert info.dpcc_engaged and np.abs(v[[0, 2]]).min() > 0.0
    else:
        assert_array_equal(v[[0, 2]], 0.0)


@pytest.mark.parametrize("name", ALL)
def test_toggle_step_rests_everything_and_tpc_mode_never_assists(name: str) -> None:
    v, _, info, _ = step(name, UserInput(0.8, toggle=True))
    assert_array_equal(v, 0.0)
    assert info.toggled
    v, _, info, _ = step(name, UserInput(0.8), settings_=DPCC.replace(mode="tpc"))
    assert_allclose(v, [0.16, 0.0, 0.0])
    assert not info.dpcc_engaged


def test_none_never_moves_an_unattended_joint() -> None:
    v, _, info, out = step("none", UserInput(1.0))
    assert_allclose(v, [0.2, 0.0, 0.0])
    assert not info.dpcc_engaged and not out.strength.any()


@pytest.mark.parametrize("name", ["confidence", "blend", "recommended", "follow"])
@pytest.mark.parametrize("sig", [signals(visits=0.0), signals(sd=1e6), None])
def test_zero_assistance_at_zero_confidence(name: str, sig: AssistSignals | None) -> None:
    sel = select_assist(name, {"error_scale_rad": 0.0})
    v, _, _, out = assist_step(ANGLES, PRED, H_PAPER, sig, UserInput(0.5), ControllerState(), DPCC, 10.0, sel)
    assert_allclose(v, [0.1, 0.0, 0.0], atol=1e-9)
    assert_allclose(out.strength, 0.0, atol=1e-9)


def test_recent_error_also_gates() -> None:
    v, _, _, out = step("confidence", UserInput(0.5), sig=signals(err=10.0), error_scale_rad=0.01)
    assert np.abs(v[1:]).max() < 1e-5 and out.confidence.max() < 1e-5


@pytest.mark.parametrize("name", ["paper", "confidence", "multiscale", "blend"])
def test_the_papers_output_at_full_confidence_and_a_single_horizon(name: str) -> None:
    paper, _, _, _ = step("paper", UserInput(0.5))
    sig = signals(horizons=(20,))
    v, _, _, out = step(name, UserInput(0.5), sig=sig)
    assert_allclose(v, paper, rtol=1e-12, atol=1e-15)
    assert_allclose(out.strength[[1, 2]], 1.0)
    assert_allclose(out.horizon_steps[[1, 2]], 20.0)
    assert_allclose(out.target_rad[[1, 2]], PRED[[1, 2]])


def test_confidence_grows_the_assistance_smoothly() -> None:
    vs = [abs(step("confidence", UserInput(0.5), sig=signals(sd=sd), sd_scale_rad=0.03)[0][2])
          for sd in (0.3, 0.1, 0.03, 0.01, 0.0)]
    assert all(a < b for a, b in zip(vs[:-1], vs[1:], strict=True))
    assert vs[2] == pytest.approx(0.5 * vs[-1])  # sd = sd_scale: half of the paper's


def test_threshold_cuts_low_confidence() -> None:
    v, _, _, _ = step("confidence", UserInput(0.5), sig=signals(sd=0.03), sd_scale_rad=0.03, threshold=0.6)
    assert_array_equal(v[1:], 0.0)


def test_multiscale_trusts_the_predictable_horizon() -> None:
    # Short horizon: the joint stays; long horizon: it goes far. The long one is certain
    # here, the short one is not: the blend follows the long one.
    p = np.stack([ANGLES, ANGLES + 0.4], axis=1)
    sd = np.array([[0.2, 0.001]] * 3)
    sig = AssistSignals((5, 80), p, sd, np.zeros_like(p), 1e9)
    wide = {"h_min_steps": 5, "h_max_steps": 120, "consensus": 0.0}
    v, _, _, out = step("multiscale", UserInput(0.5), sig=sig, **wide)
    long_only = 0.1 * 20 * 0.4 * 30 / 80  # k h_p (P_80 - theta) r / 80
    assert v[2] == pytest.approx(long_only, rel=0.01)
    assert out.horizon_steps[2] == pytest.approx(80, rel=0.01)
    # And the other way round.
    sig = AssistSignals((5, 80), p, sd[:, ::-1].copy(), np.zeros_like(p), 1e9)
    v, _, _, out = step("multiscale", UserInput(0.5), sig=sig, **wide)
    assert abs(v[2]) < 0.01 * long_only and out.horizon_steps[2] == pytest.approx(5, abs=0.5)


def test_stop_radius_fades_out_near_a_predicted_stop() -> None:
    p = np.stack([ANGLES + 0.001, ANGLES + 0.2], axis=1)
    sig = AssistSignals((5, 80), p, np.zeros_like(p), np.zeros_like(p), 1e9)
    wide = {"h_min_steps": 5, "h_max_steps": 120}
    free = step("multiscale", UserInput(0.5), sig=sig, **wide)[0]
    stopped = step("multiscale", UserInput(0.5), sig=sig, stop_radius_rad=0.01, **wide)[0]
    assert_allclose(stopped[[1, 2]], 0.1 * free[[1, 2]])


def test_automation_cap_and_safety_filter_still_apply() -> None:
    s = DPCC.replace(automation_speed_cap_rad_s=0.05)
    v, _, _, _ = step("multiscale", UserInput(0.5), sig=signals(pred=ANGLES + 1.0), settings_=s, speed_gain=4.0)
    assert np.abs(v[[1, 2]]).max() == pytest.approx(0.05)
    # A non-finite prediction reaches the safety filter, which holds the arm.
    bad = signals(pred=np.array([np.nan, np.nan, np.nan]))
    v, _, _, _ = step("blend", UserInput(0.5), sig=bad)
    f = SafetyFilter(np.full(3, -1.0), np.full(3, 1.0), np.full(3, 1.0), 1 / 30)
    assert_array_equal(f.apply(v, ANGLES), 0.0)


def test_outputs_for_the_dashboard() -> None:
    v, _, _, out = step("blend", UserInput(0.5), sig=signals(sd=0.01), h_min_steps=5, h_max_steps=80)
    assert out.strength[0] == 0.0 and out.target_rad[0] == ANGLES[0]  # the attended joint is the user's
    assert np.all((out.strength >= 0) & (out.strength <= 1)) and np.all((out.confidence >= 0) & (out.confidence <= 1))
    assert_allclose(out.target_rad[1:], PRED[1:])
    assert np.all(out.horizon_steps[1:] >= 5) and np.all(out.horizon_steps[1:] <= 80)
    assert_array_equal(out.velocity_rad_s, v)


# -- selection and parameters ---------------------------------------------------------
def test_selection_validates_names_and_ranges_with_clear_messages() -> None:
    with pytest.raises(ValueError, match="unknown assist 'nope'.*recommended"):
        select_assist("nope")
    with pytest.raises(ValueError, match="no parameter.*'k'"):
        select_assist("confidence", {"k": 0.1})
    with pytest.raises(ValueError, match=r"gain must be in \[0, 4\], got 5"):
        select_assist("confidence", {"gain": 5})
    for bad in (float("nan"), float("inf"), True, "1"):
        with pytest.raises(ValueError, match="sd_floor_rad must be"):
            select_assist("multiscale", {"sd_floor_rad": bad})
    sel = select_assist("recommended", {"gain": 2})
    assert sel.strategy_name in ASSISTS and sel.params.gain == 2.0
    assert sel.to_dict()["name"] == "recommended"
    assert select_assist().strategy_name == "paper"


def test_every_strategy_is_registered_with_a_summary() -> None:
    assert {"none", "paper", "confidence", "multiscale", "blend"} <= set(ASSISTS)
    assert "recommended" in assist_names()
    for s in ASSISTS.values():
        assert s.summary
        assert select_assist(s.name).params == s.params_type()  # the defaults validate as they are


def test_horizon_exponent_zero_drives_toward_the_blended_target() -> None:
    p = np.stack([ANGLES + 0.01, ANGLES + 0.4], axis=1)
    sig = AssistSignals((5, 80), p, np.zeros_like(p), np.zeros_like(p), 1e9)
    v, _, _, out = step("multiscale", UserInput(0.5), sig=sig, horizon_exponent=0.0, h_min_steps=5,
                        h_max_steps=120, consensus=0.0)
    assert_allclose(v[1:], (out.target_rad[1:] - ANGLES[1:]) * 30 * 0.1)
    assert_allclose(out.target_rad[1:], ANGLES[1:] + 0.205)


def test_consensus_moves_only_as_far_as_every_horizon_agrees() -> None:
    sd0 = np.zeros((3, 2))
    agree = AssistSignals((20, 40), np.stack([ANGLES + 0.02, ANGLES + 0.08], axis=1), sd0, sd0, 1e9)
    v, _, _, _ = step("multiscale", UserInput(0.5), sig=agree, consensus=1.0, h_min_steps=20)
    assert_allclose(v[1:], 0.1 * 30 * min(0.02, 0.08 * 20 / 40))  # the smaller proposal
    split = AssistSignals((20, 40), np.stack([ANGLES - 0.01, ANGLES + 0.08], axis=1), sd0, sd0, 1e9)
    v, _, _, _ = step("multiscale", UserInput(0.5), sig=split, consensus=1.0, h_min_steps=20)
    assert_array_equal(v[1:], 0.0)  # a corner ahead: the horizons disagree


def test_confidence_can_gate_on_another_horizons_spread() -> None:
    sd = np.array([[0.0, 0.0, 0.3]] * 3)  # only the 80-step return is uncertain
    sig = AssistSignals(HORIZONS, signals().prediction_rad, sd, np.zeros_like(sd), 1e9)
    paper = step("paper", UserInput(0.5))[0]
    assert_allclose(step("confidence", UserInput(0.5), sig=sig)[0], paper)
    gated = step("confidence", UserInput(0.5), sig=sig, sd_horizon_steps=80)[0]
    assert np.abs(gated[1:]).max() < 0.02 * np.abs(paper[1:]).max()


# -- follow: the rest term (app.control.assist.follow, app.learning.rest) ----------------
REST_AT = np.array([0.3, 0.4, 0.3])  # joint 1 has 0.2 rad to go, joint 2 is there


def rest_signals(direct: float = 1.0, count: float = 1e9, sd: float = 0.0, bank_sd: float = 0.0) -> AssistSignals:
    return signals(sd=bank_sd)._replace(rest_rad=REST_AT.copy(), rest_sd_rad=np.full(3, sd), rest_direct=direct,
                                        rest_count=count)


def test_follow_without_rest_and_pace_is_confidence_and_the_paper_at_full_confidence() -> None:
    paper, _, _, _ = step("paper", UserInput(0.5))
    sig = signals(horizons=(20,))
    off = {"rest": 0.0, "pace": 0.0}
    v, _, _, out = step("follow", UserInput(0.5), sig=sig, **off)
    assert_allclose(v, paper, rtol=1e-12, atol=1e-15)
    assert_allclose(out.strength[[1, 2]], 1.0)
    for sd in (0.01, 0.05):
        sig = signals(sd=sd)
        assert_allclose(step("follow", UserInput(0.5), sig=sig, **off)[0],
                        step("confidence", UserInput(0.5), sig=sig, sd_horizon_steps=120)[0])


def test_rest_term_brings_the_joint_to_its_predicted_rest_at_the_users_pace() -> None:
    v, _, _, out = step("follow", UserInput(0.5), sig=rest_signals(), rest_k=0.0)
    v_user = 0.5 * DPCC.user_speed_rad_s
    # joint 1 arrives when the attended joint has rest_lead (1/4) of its 0.2 rad left
    assert v[1] == pytest.approx(v_user * 0.2 / (0.2 * 0.75))
    assert v[2] == 0.0  # already at its rest: held where the user put it (not Eq. 1's 0.6 rad/s)
    assert_allclose(out.target_rad[1:], REST_AT[1:]) and out.strength[1] == pytest.approx(1.0)
    # the larger of the pace and Eq. 1 toward the rest point
    v, _, _, _ = step("follow", UserInput(0.5), sig=rest_signals(), rest_k=0.05)
    assert v[1] == pytest.approx(0.2 * 30 * 0.05)


def test_rest_term_is_not_followed_when_the_user_heads_elsewhere_or_it_is_not_trusted() -> None:
    bank = step("follow", UserInput(-0.5), sig=signals(), rest=0.0)[0]
    away = step("follow", UserInput(-0.5), sig=rest_signals())[0]
    assert_allclose(away, bank)  # the user drives joint 0 away from its predicted rest
    bank = step("follow", UserInput(0.5), sig=signals(), rest=0.0)[0]
    for sig in (rest_signals(direct=0.2), rest_signals(count=0.0), rest_signals(sd=1e3)):
        assert_allclose(step("follow", UserInput(0.5), sig=sig)[0], bank, atol=1e-6)


def test_rest_term_never_slows_a_joint_that_the_gated_eq1_moves_faster_its_way() -> None:
    rest = REST_AT.copy()
    rest[2] = 0.31  # joint 2: the rest term wants +, slowly; Eq. 1 toward PRED (0.5) wants + fast
    sig = rest_signals()._replace(rest_rad=rest)
    v = step("follow", UserInput(0.5), sig=sig, rest_k=0.0)[0]
    assert v[2] == pytest.approx((PRED[2] - ANGLES[2]) * 30 * 0.1)


def test_rest_hold_keeps_a_placed_joint_where_the_followed_rest_term_says_it_rests() -> None:
    """Half-trusted rest term (its spread at the scale): joint 2 is at its rest point, and
    the gated Eq. 1 (toward PRED, +0.6 rad/s) would pull it off with the other half; with
    rest_hold it keeps 1 - rest_hold of that. Not followed (the user heads away) or barely
    trusted (c_R below HOLD_MIN_CONFIDENCE): no hold."""
    half = rest_signals(sd=0.05)
    eq1 = (PRED[2] - ANGLES[2]) * 30 * 0.1
    blended = step("follow", UserInput(0.5), sig=half, rest_k=0.0, rest_hold=0.0)[0]
    assert blended[2] == pytest.approx(0.5 * eq1)
    held = step("follow", UserInput(0.5), sig=half, rest_k=0.0, rest_hold=1.0)[0]
    assert held[2] == 0.0
    assert held[1] == pytest.approx(blended[1])  # a joint still on its way is not affected
    part = step("follow", UserInput(0.5), sig=half, rest_k=0.0, rest_hold=0.25)[0]
    assert part[2] == pytest.approx(0.75 * 0.5 * eq1)
    away = step("follow", UserInput(-0.5), sig=half, rest_hold=1.0)[0]
    assert_allclose(away, step("follow", UserInput(-0.5), sig=signals(), rest=0.0)[0])
    # spread 0.2 rad at a scale of 0.05: c_R = 1 / 17 < 0.1
    faint = step("follow", UserInput(0.5), sig=rest_signals(sd=0.2), rest_k=0.0, rest_hold=1.0)[0]
    assert faint[2] == pytest.approx((1.0 - 1.0 / 17.0) * eq1)


@pytest.mark.parametrize("user", [UserInput(0.0), UserInput(0.04), UserInput(0.5, toggle=True)])
def test_rest_term_keeps_the_papers_rules(user: UserInput) -> None:
    v, _, _, out = step("follow", user, sig=rest_signals())
    assert_array_equal(v, 0.0)
    assert not out.strength.any()
    _, state, _, _ = step("follow", UserInput(0.0, toggle=True), sig=rest_signals(), t_s=2.0)
    v, _, _, _ = step("follow", UserInput(0.5), state, t_s=2.3, sig=rest_signals())
    assert_allclose(v, [0.0, 0.1, 0.0])  # held for 0.5 s after the toggle
