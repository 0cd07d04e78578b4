"""The control step with a pluggable assistance strategy: TPC + the paper's rules + a strategy.

:func:`assist_step` is :func:`app.control.controller.control_step` with Eq. 1
replaced by a strategy. The rules stay here, in one place, for every strategy
(Sherstan et al. 2015, sec. II): the attended joint follows the user's signal;
unattended joints are assisted only in ``dpcc`` mode, only while the user moves the
attended joint (``|u| > deadband``) and not for ``hold_after_toggle_s`` after a toggle;
a toggle step rests every joint; automation is capped at
``automation_speed_cap_rad_s``. The session's safety filter then clamps what it
returns. With the ``paper`` strategy the result equals ``control_step``'s bit for bit.
"""

from __future__ import annotations


import numpy as np

from app.control.assist.base import AssistInputs, AssistOutput, idle_output
from app.control.assist.registry import AssistSelection
from app.control.controller import ControllerState, StepInfo, UserInput, automation_open, user_signal
from app.control.settings import ControlSettings
from app.core.signals import AssistSignals

__all__ = ["assist_step"]


def assist_step(
    angles_rad: np.ndarray,
    prediction_rad: np.ndarray,
    paper_horizon_steps: np.ndarray,
    signals: AssistSignals | None,
    user: UserInput,
    state: ControllerState,
    settings: ControlSettings,
    t_s: float,
    assist: AssistSelection,
) -> tuple[np.ndarray, ControllerState, StepInfo, AssistOutput]:
    """One control step; returns (velocities before safety, new state, info, the strategy's output).

    The output is the idle one (nothing assisted, target = where the joints are) whenever
    the gate is closed.
    """
    n = angles_rad.shape[0]
    v = np.zeros(n)
    if user.toggle:
        new = ControllerState((state.attended + 1) % n, t_s, state.toggles + 1)
        return v, new, StepInfo(True, False, False, 0.0), idle_output(angles_rad)

    u = user_signal(user, settings)
    moving = u != 0.0
    v[state.attended] = u * settings.user_speed_rad_s

    strategy = assist.strategy
    engaged = strategy.drives and automation_open(moving, state, settings, t_s, n)
    if not engaged:
        return v, state, StepInfo(False, moving, False, u), idle_output(angles_rad)
    out = strategy.step(
        AssistInputs(angles_rad, prediction_rad, paper_horizon_steps, signals, state.attended, u, settings),
        assist.params,
    )
    cap = settings.automation_speed_cap_rad_s
    auto = np.minimum(np.maximum(out.velocity_rad_s, -cap), cap)
    auto[state.attended] = v[state.attended]
    # The attended joint is the user's: no assistance shown for it.
    att = state.attended
    strength, conf = out.strength.copy(), out.confidence.copy()
    hor, tgt = out.horizon_steps.copy(), out.target_rad.copy()
    strength[att], conf[att], hor[att], tgt[att] = 0.0, 0.0, 0.0, angles_rad[att]
    return auto, state, StepInfo(False, moving, True, u), AssistOutput(auto, strength, conf, hor, tgt)
