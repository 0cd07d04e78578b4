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
from functools import reduce
from operator import add

from app.inputs.user.profile import UserModelConfig

__all__ = ["ForwardModel", "Gain", "MotorNoise", "intended_signal"]


class ForwardModel:
    """The efference copy: the user's own recent commands, per joint (oldest first)."""

    def __init__(self, speed_rad_s: float, gain: float, dt_s: float) -> None:
        self.scale = gain * speed_rad_s * dt_s
        self._times: deque[float] = deque()  # every remembered command's time, oldest first
        self._joints: deque[int] = deque()  # ... and its joint
        self._signals: dict[int, deque[float]] = {}  # per joint, its commands, oldest first

    def record(self, t_s: float, joint: int, u: float) -> None:
        if u != 0.0:
            self._times.append(t_s)
            self._joints.append(joint)
            q = self._signals.get(joint)
            if q is None:
                q = self._signals[joint] = deque()
            q.append(u)

    def forget(self, t_s: float, delay_s: float) -> None:
        """Drop the commands from before ``t_s - delay_s``: the arm seen now shows them."""
        cut = t_s - delay_s - 1e-9
        times = self._times
        while times and times[0] < cut:
            times.popleft()
            self._signals[self._joints.popleft()].popleft()

    def displacement_of(self, joint: int) -> float:
        """The motion the user attributes to their commands on ``joint`` since the last
        :meth:`forget` (summed oldest first, one addition at a time)."""
        q = self._signals.get(joint)
        return reduce(add, q, 0.0) * self.scale if q else 0.0

    def displacement(self, t_s: float, delay_s: float, n_joints: int) -> list[float]:
        """The motion the user attributes to their commands since ``t_s - delay_s``, per joint."""
        self.forget(t_s, delay_s)
        return [self.displacement_of(j) for j in range(n_joints)]

    def clear(self) -> None:
        self._times.clear()
        self._joints.clear()
        self._signals.clear()


def intended_signal(err_rad: float, cfg: UserModelConfig, delay_s: float, peak: float) -> float:
    """The signal a user means to make for an error ``err_rad`` (module docstring)."""
    tau = max(cfg.min_closing_time_s, cfg.closing_time_per_delay * delay_s)
    mag = abs(err_rad) / (tau * cfg.speed_rad_s)
    mag = min(max(peak, cfg.min_signal), max(cfg.min_signal, mag))
    return math.copysign(mag, err_rad)


class Gain:
    """:func:`intended_signal` with its time constant kept while the delay is unchanged
    (the same operations, so the same values)."""

    __slots__ = ("_min_tau", "_per_delay", "_speed", "_min_signal", "_delay", "_tau_speed")

    def __init__(self, cfg: UserModelConfig) -> None:
        self._min_tau, self._per_delay = cfg.min_closing_time_s, cfg.closing_time_per_delay
        self._speed, self._min_signal = cfg.speed_rad_s, cfg.min_signal
        self._delay = -1.0
        self._tau_speed = 1.0

    def signal(self, err_rad: float, delay_s: float, peak: float) -> float:
        if delay_s != self._delay:
            self._delay = delay_s
            self._tau_speed = max(self._min_tau, self._per_delay * delay_s) * self._speed
        lo = self._min_signal
        mag = abs(err_rad) / self._tau_speed
        return math.copysign(min(max(peak, lo), max(lo, mag)), err_rad)


class MotorNoise:
    """Signal-dependent OU noise plus tremor (module docstring), fed standard normals."""

    def __init__(self, cfg: UserModelConfig, dt_s: float) -> None:
        self.cfg = cfg
        self.dt_s = dt_s
        self._a = math.exp(-dt_s / cfg.noise_corr_s)
        self._b = math.sqrt(1.0 - self._a**2)
        self._n = 0.0
        self._phase = 0.0
        self._std, self._cv, self._tremor = cfg.noise_std, cfg.motor_noise_cv, cfg.tremor_amp
        self._dphase = 2.0 * math.pi * cfg.tremor_hz * dt_s

    def rest(self) -> None:
        self._n = 0.0

    def apply(self, u: float, normal: float, scale: float) -> float:
        """``u`` plus noise (``scale``: fatigue); clipped to [-1, 1]."""
        n = self._n = self._n * self._a + self._b * normal
        out = u + (self._std + self._cv * abs(u)) * scale * n
        if self._tremor > 0.0:
            self._phase = (self._phase + self._dphase) % (2.0 * math.pi)
            out += self._tremor * scale * math.sin(self._phase)
        return max(-1.0, min(1.0, out))
