"""The user's motor layer: what they believe the arm does, and the signal they make.

* **Belief** (:class:`ForwardModel`): a person sees the arm ``reaction_delay``
  late but knows what they have been commanding (an efference copy; Wolpert,
  Ghahramani & Flanagan 2001, the paper's ref. [7]). They extrapolate the
  attended joint by a fraction ``forward_model_gain`` of their own recent
  command's motion::

      belief_j = seen_j + g * speed * sum_{t - d <= t_k < t} u_k(j) * dt

  (what they did not command, e.g. automation moving another joint, they see
  only late). With ``g < 1`` part of the delay stays in the loop.
* **Gain** (:func:`intended_signal`): the error is closed proportionally with a
  time constant that grows with the delay,
  ``tau = max(min_closing_time_s, closing_time_per_delay * d)``
  (McRuer's crossover model: the operator lowers the loop gain as the delay
  grows, keeping the loop stable), saturated at the user's current peak effort
  and never below ``min_signal`` while correcting.
* **Noise** (:class:`MotorNoise`): signal-dependent (Harris & Wolpert 1998: sd
  proportional to the signal, ``noise_std + motor_noise_cv * |u|``) and
  correlated over ``noise_corr_s`` (an Ornstein-Uhlenbeck process, as EMG
  smoothing correlates it), plus an optional action tremor
  ``tremor_amp * sin(2 pi f t)``. A resting muscle is quiet: no noise at 0.
"""

from __future__ import annotations

import math
from collections import deque

from app.inputs.user.profile import UserModelConfig

__all__ = ["ForwardModel", "MotorNoise", "intended_signal"]


class ForwardModel:
    """The efference copy: the user's own recent commands, per joint."""

    def __init__(self, speed_rad_s: float, gain: float, dt_s: float) -> None:
        self.scale = gain * speed_rad_s * dt_s
        self._cmds: deque[tuple[float, int, float]] = deque()

    def record(self, t_s: float, joint: int, u: float) -> None:
        if u != 0.0:
            self._cmds.append((t_s, joint, u))

    def displacement(self, t_s: float, delay_s: float, n_joints: int) -> list[float]:
        """The motion the user attributes to their commands since ``t_s - delay_s``."""
        cut = t_s - delay_s - 1e-9
        cmds = self._cmds
        while cmds and cmds[0][0] < cut:
            cmds.popleft()
        out = [0.0] * n_joints
        for _, j, u in cmds:
            out[j] += u
        s = self.scale
        return [x * s for x in out]

    def clear(self) -> None:
        self._cmds.clear()


def intended_signal(err_rad: float, cfg: UserModelConfig, delay_s: float, peak: float) -> float:
    """The signal a user means to make for an error ``err_rad`` (module docstring)."""
    tau = max(cfg.min_closing_time_s, cfg.closing_time_per_delay * delay_s)
    mag = abs(err_rad) / (tau * cfg.speed_rad_s)
    mag = min(max(peak, cfg.min_signal), max(cfg.min_signal, mag))
    return math.copysign(mag, err_rad)


class MotorNoise:
    """Signal-dependent OU noise plus tremor (module docstring), fed standard normals."""

    def __init__(self, cfg: UserModelConfig, dt_s: float) -> None:
        self.cfg = cfg
        self.dt_s = dt_s
        self._a = math.exp(-dt_s / cfg.noise_corr_s)
        self._b = math.sqrt(1.0 - self._a**2)
        self._n = 0.0
        self._phase = 0.0

    def rest(self) -> None:
        self._n = 0.0

    def apply(self, u: float, normal: float, scale: float) -> float:
        """``u`` plus noise (``scale``: fatigue); clipped to [-1, 1]."""
        c = self.cfg
        self._n = self._n * self._a + self._b * normal
        out = u + (c.noise_std + c.motor_noise_cv * abs(u)) * scale * self._n
        if c.tremor_amp > 0.0:
            self._phase = (self._phase + 2.0 * math.pi * c.tremor_hz * self.dt_s) % (2.0 * math.pi)
            out += c.tremor_amp * scale * math.sin(self._phase)
        return max(-1.0, min(1.0, out))
