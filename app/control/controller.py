"""Toggling proportional control (TPC) and Direct Predictive Collaborative Control (DPCC).

Pure step functions: (joint angles, predictions, user input, controller state,
settings, time) -> (joint velocity commands, new state, what happened). No I/O.

TPC (Sherstan et al. 2015, sec. I): the user's scalar signal ``u`` in [-1, 1]
drives the one attended joint at ``u * user_speed``; a toggle moves attention to
the next joint (and the caller announces its name, as the paper played
"shoulder"/"elbow").

DPCC (Eq. 1): each unattended joint ``j`` gets

    V_j = (P_j - theta_j) * r * k,

the velocity that would reach the prediction ``P_j`` in ``1 / k`` steps at update
rate ``r``. Unattended joints move only while the user moves the attended joint
(``|u| > deadband``), and for ``hold_after_toggle_s`` after each toggle they are
held still.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from app.control.settings import ControlSettings

__all__ = ["UserInput", "ControllerState", "StepInfo", "control_step", "dpcc_velocity", "user_signal",
           "automation_open"]


class UserInput(NamedTuple):
    """What a TPC user can give: a scalar signal and a toggle."""

    signal: float = 0.0
    toggle: bool = False


@dataclass(frozen=True)
class ControllerState:
    """The controller's memory: which joint the user attends, when it last toggled."""

    attended: int = 0
    last_toggle_s: float = float("-inf")
    toggles: int = 0


_new_tuple = tuple.__new__
"""A NamedTuple built without its generated ``__new__``'s Python frame (per-step records)."""


class StepInfo(NamedTuple):
    toggled: bool
    """A toggle was applied this step (attention moved)."""
    user_moving: bool
    """|signal| > deadband."""
    dpcc_engaged: bool
    """Automation drove the unattended joints this step."""
    signal: float
    """The signal as used (clipped, deadband applied)."""


def dpcc_velocity(prediction: np.ndarray, angles: np.ndarray, rate_hz: float, k: float) -> np.ndarray:
    """Eq. 1: ``V = (P - theta) * r * k`` for every joint (caller masks the attended one)."""
    return (prediction - angles) * (rate_hz * k)


def user_signal(user: UserInput, settings: ControlSettings) -> float:
    """The signal as used: non-finite -> 0, clipped to [-1, 1], the deadband -> 0."""
    u = float(user.signal)
    if not math.isfinite(u):
        return 0.0
    u = 1.0 if u > 1.0 else (-1.0 if u < -1.0 else u)  # clip (conditionals: cheaper than min/max calls)
    return 0.0 if abs(u) <= settings.deadband else u


def automation_open(moving: bool, state: ControllerState, settings: ControlSettings, t_s: float, n: int) -> bool:
    """The paper's rules for automation: only in DPCC mode, only while the user moves the
    attended joint, only with another joint to move, and not within ``hold_after_toggle_s``
    of a toggle. Every assistance strategy passes the same gate."""
    return (
        settings.mode == "dpcc"
        and moving
        and n > 1
        and t_s - state.last_toggle_s >= settings.hold_after_toggle_s - 1e-9
    )


def control_step(
    angles_rad: np.ndarray,
    prediction_rad: np.ndarray,
    user: UserInput,
    state: ControllerState,
    settings: ControlSettings,
    t_s: float,
) -> tuple[np.ndarray, ControllerState, StepInfo]:
    """One control step over the session's joints.

    Args:
        angles_rad: current angles of the controlled joints.
        prediction_rad: GVF predictions of the same joints (ignored in TPC).
        user: the user's signal and toggle for this step.
        state: controller state before the step.
        settings: validated settings.
        t_s: time of this step.

    Returns:
        (velocity commands in rad/s before safety clamping, new state, info).
        On a toggle step every joint rests: the toggle gesture is not a movement.
    """
    n = angles_rad.shape[0]
    if user.toggle:
        new = ControllerState((state.attended + 1) % n, t_s, state.toggles + 1)
        return np.zeros(n), new, StepInfo(True, False, False, 0.0)

    # user_signal and automation_open, inlined (the per-step path; the same operations).
    u = float(user.signal)
    if not math.isfinite(u):
        u = 0.0
    u = 1.0 if u > 1.0 else (-1.0 if u < -1.0 else u)
    if abs(u) <= settings.deadband:
        u = 0.0
    moving = u != 0.0
    att = state.attended
    if not (moving and settings.mode == "dpcc" and n > 1
            and t_s - state.last_toggle_s >= settings.hold_after_toggle_s - 1e-9):
        v = np.zeros(n)
        if moving:
            v[att] = u * settings.user_speed_rad_s
        return v, state, _new_tuple(StepInfo, (False, moving, False, u))
    # Eq. 1 for every joint, capped, the attended one driven by the user. (On plain
    # floats: the same operations as dpcc_velocity and np.clip for a handful of joints.)
    rk = settings.rate_hz * settings.k
    cap = settings.automation_speed_cap_rad_s
    neg = -cap
    auto = [cap if (x := (p - q) * rk) > cap else (neg if x < neg else x)
            for p, q in zip(prediction_rad.tolist(), angles_rad.tolist(), strict=True)]
    auto[att] = u * settings.user_speed_rad_s
    return np.array(auto), state, _new_tuple(StepInfo, (False, moving, True, u))
