"""``settle``: an unattended joint moves only toward its predicted next rest, never past it."""

from __future__ import annotations

import numpy as np

from app.control.assist import AssistInputs, assist_step, select_assist
from app.control.assist.follow import follow_step
from app.control.assist.settle import SettleParams, settle_step
from app.control.controller import ControllerState, UserInput
from app.control.settings import ControlSettings
from app.core.signals import AssistSignals

DPCC = ControlSettings(mode="dpcc", k=0.1, rate_hz=30.0)
ANGLES = np.zeros(3)
PRED = np.array([0.3, 0.3, -0.3])
"""The paper's predictions: follow's command moves joint 1 up and joint 2 down."""
HORIZONS = (20, 120)


def _signals(rest: np.ndarray | None, rest_sd: float = 0.001) -> AssistSignals:
    p = np.repeat(PRED[:, None], len(HORIZONS), axis=1)
    z = np.zeros_like(p)
    if rest is None:
        return AssistSignals(HORIZONS, p, z, z, 1e9)
    # rest_direct 0: follow's own rest term is off, its command is the gated Eq. 1 toward PRED
    return AssistSignals(HORIZONS, p, z, z, 1e9, rest, np.full(3, rest_sd), 0.0, 1e9)


def _inputs(sig: AssistSignals, signal: float = 0.5) -> AssistInputs:
    return AssistInputs(ANGLES, PRED, np.full(3, 20.0), sig, 0, signal, DPCC)


def test_unattended_joints_move_only_toward_their_next_rest() -> None:
    p = SettleParams()
    # joint 1's next rest is ahead of it, the way follow moves it: it moves; joint 2 is
    # at its next rest (a one-joint leg's other joint): held although follow would move it
    assert follow_step(_inputs(_signals(np.array([0.3, 0.2, 0.0]))), p).velocity_rad_s[2] < 0.0
    out = settle_step(_inputs(_signals(np.array([0.3, 0.2, 0.0]))), p)
    assert out.velocity_rad_s[1] > 0.0 and out.velocity_rad_s[2] == 0.0 and out.strength[2] == 0.0
    # joint 1's next rest is behind it: follow's command would take it away, so zero
    out = settle_step(_inputs(_signals(np.array([0.3, -0.2, -0.2]))), p)
    assert out.velocity_rad_s[1] == 0.0 and out.velocity_rad_s[2] < 0.0
    # within the deadzone of the rest: held
    out = settle_step(_inputs(_signals(np.array([0.3, 0.05, -0.05]))), p)
    np.testing.assert_array_equal(out.velocity_rad_s[1:], 0.0)


def test_no_trusted_rest_prediction_moves_nothing() -> None:
    p = SettleParams()
    np.testing.assert_array_equal(settle_step(_inputs(_signals(None)), p).velocity_rad_s, 0.0)
    out = settle_step(_inputs(_signals(np.array([0.3, 0.2, -0.2]), rest_sd=0.5)), p)
    np.testing.assert_array_equal(out.velocity_rad_s[1:], 0.0)


def test_one_step_never_passes_the_rest_point() -> None:
    p = SettleParams(settle_deadzone_rad=0.0)
    rest = np.array([0.3, 0.001, -0.3])
    out = settle_step(_inputs(_signals(rest)), p)
    assert 0.0 < out.velocity_rad_s[1] <= 0.001 * DPCC.rate_hz + 1e-12


def test_nothing_moves_while_the_user_rests_or_just_after_a_toggle() -> None:
    sel = select_assist("settle")
    sig = _signals(np.array([0.3, 0.2, -0.2]))
    args = (ANGLES, PRED, np.full(3, 20.0), sig)
    v, _, info, _ = assist_step(*args, UserInput(0.5, False), ControllerState(0), DPCC, 10.0, sel)
    assert info.dpcc_engaged and np.count_nonzero(v) == 3  # the user drives: joints 1, 2 follow
    v, _, _, _ = assist_step(*args, UserInput(0.0, False), ControllerState(0), DPCC, 10.0, sel)
    np.testing.assert_array_equal(v, 0.0)  # the user rests: nothing moves
    just_toggled = ControllerState(0, 10.0 - 0.5 * DPCC.hold_after_toggle_s, 1)
    v, _, _, _ = assist_step(*args, UserInput(0.5, False), just_toggled, DPCC, 10.0, sel)
    assert v[0] != 0.0 and np.count_nonzero(v) == 1  # hold after a toggle: only the user's joint
