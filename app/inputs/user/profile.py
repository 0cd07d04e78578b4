"""The simulated user's parameters: one field table, named profiles as data, populations.

Every parameter is a field of :class:`UserModelConfig` with its range (and, for
populations, its spread) in the field's metadata, so the dataclass, the profile
files and the command line all validate against the same table.

Profiles are JSON files (``app/inputs/users/<name>.json``): ``{"name": ...,
"description": ..., "params": {field: value}}``; fields not named keep the
defaults (the ``default`` profile is the dataclass defaults). A population
(:func:`draw_population`) draws each user around a profile: every field with a
``spread`` gets ``value * exp(spread * z)``, ``z ~ N(0, 1)`` (a log-normal with
the profile's value as its median; ``spread`` is the sd of the log), clipped to
the field's range; the other fields are the profile's. Documented in
``docs/users.md``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from app.core.datafiles import read_named_json

__all__ = ["UserModelConfig", "USERS_DIR", "available_profiles", "load_user_profile", "apply_user_params",
           "draw_population", "param_ranges"]

USERS_DIR = Path(__file__).resolve().parent.parent / "users"


def _p(default: float, lo: float, hi: float, spread: float = 0.0) -> Any:
    """A field with its valid range [lo, hi] and its population spread (sd of log)."""
    return field(default=default, metadata={"range": (lo, hi), "spread": spread})


@dataclass(frozen=True)
class UserModelConfig:
    """Parameters of the simulated user (defaults: the ``default`` profile, calibrated
    against the TPC row of the paper's Table I; see ``docs/users.md``)."""

    reaction_delay_s: float = _p(0.2, 0.05, 1.0, 0.2)
    """Visual feedback delay: the user acts on angles this old (people: 0.15-0.3 s)."""
    replan_period_s: float = _p(0.1, 0.02, 1.0)
    """How often the user reconsiders which joint to drive and where to."""
    closing_time_per_delay: float = _p(1.5, 0.5, 10.0, 0.15)
    """Crossover adaptation (McRuer): the error is closed with time constant
    ``closing_time_per_delay * reaction_delay``: a slower person lowers their gain."""
    min_closing_time_s: float = _p(0.25, 0.05, 3.0, 0.15)
    """The error is never closed faster than this (the time constant's floor)."""
    forward_model_gain: float = _p(0.8, 0.0, 1.0)
    """Fraction of their own recent command's motion the user extrapolates from what
    they see (an efference copy; 0: pure delayed feedback, 1: a perfect Smith predictor)."""
    max_signal: float = _p(1.0, 0.2, 1.0, 0.08)
    """Typical peak signal (effort) of a movement, before attention scales it."""
    min_signal: float = _p(0.15, 0.06, 0.9)
    """Smallest deliberate signal (above the controller's deadband)."""
    noise_std: float = _p(0.02, 0.0, 3.0, 0.3)
    """Baseline signal noise while moving (sd)."""
    motor_noise_cv: float = _p(0.12, 0.0, 1.0, 0.3)
    """Signal-dependent motor noise (Harris & Wolpert 1998): sd = this x |signal|."""
    noise_corr_s: float = _p(0.3, 0.01, 5.0)
    """Correlation time of the signal noise (Ornstein-Uhlenbeck)."""
    toggle_duration_s: float = _p(0.2, 0.05, 3.0, 0.2)
    """Time to make the toggle gesture (signal 0)."""
    after_toggle_pause_s: float = _p(0.2, 0.0, 3.0, 0.2)
    """Time to hear the feedback and react after a toggle."""
    hesitation_s: float = _p(0.05, 0.0, 5.0, 0.3)
    """Mean extra pause before a toggle (exponential; scaled by attention)."""
    toggle_fail_prob: float = _p(0.04, 0.0, 0.5, 0.3)
    """A toggle gesture that does not register (the user hears nothing, tries again)."""
    double_toggle_prob: float = _p(0.04, 0.0, 0.5, 0.3)
    """A toggle gesture that registers twice: toggled past the joint, toggle again."""
    lapse_rate_per_min: float = _p(1.5, 0.0, 30.0, 0.3)
    """Attention lapses while moving (stop, look, resume), per minute of moving."""
    lapse_mean_s: float = _p(3.5, 0.0, 20.0, 0.3)
    """Mean duration of a lapse (exponential; scaled by attention)."""
    hold_slip_rate_per_min: float = _p(3.0, 0.0, 30.0, 0.3)
    """Slips while holding still at a target (an unintended twitch of the attended
    joint, ``slip_signal`` for ``slip_s``; impatience, EMG crosstalk), per minute."""
    slip_signal: float = _p(0.4, 0.0, 1.0)
    """Size of a slip's signal."""
    slip_s: float = _p(0.3, 0.0, 2.0)
    """Duration of a slip."""
    attention_sd: float = _p(0.5, 0.0, 1.5)
    """Drift of attention: sd of the log of the attention factor (Ornstein-Uhlenbeck)."""
    attention_corr_s: float = _p(30.0, 1.0, 600.0)
    """Correlation time of the attention drift."""
    aim_fraction: float = _p(0.7, 0.1, 0.9)
    """Aim within this fraction of a target's tolerance."""
    wall_margin_rad: float = _p(0.005, 0.0, 0.03, 0.2)
    """Maze: keep at least this far from a wall (median over legs)."""
    wall_margin_sd: float = _p(0.7, 0.0, 1.0)
    """Maze: leg-to-leg variation of the wall margin (sd of its log)."""
    min_progress_rad: float = _p(0.015, 0.002, 0.1)
    """Maze: switch joints when the attended one advances less than this."""
    speed_rad_s: float = _p(0.2, 0.05, 2.0)
    """The user's belief of full-signal speed (the TPC speed they practised with)."""
    fatigue_per_hour: float = _p(0.0, 0.0, 5.0)
    """Fatigue: delay, noise and hesitation grow by this fraction per hour of session."""
    tremor_amp: float = _p(0.0, 0.0, 1.0)
    """Action tremor: amplitude of an oscillation on the signal while moving."""
    tremor_hz: float = _p(6.0, 1.0, 14.0)
    """Tremor frequency (essential tremor 4-12 Hz; below half the 30 Hz loop rate)."""
    seed: int = 0

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "seed":
                continue
            v = getattr(self, f.name)
            lo, hi = f.metadata["range"]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"user parameter {f.name} must be a finite number, got {v!r}")
            if not lo <= v <= hi:
                raise ValueError(f"user parameter {f.name} must be in [{lo}, {hi}], got {v!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ValueError(f"seed must be an integer, got {self.seed!r}")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    def fatigue(self, t_s: float) -> float:
        """Growth factor of delay, noise and hesitation at session time ``t_s``."""
        return 1.0 + self.fatigue_per_hour * max(0.0, t_s) / 3600.0


def param_ranges() -> dict[str, tuple[float, float]]:
    """Every tunable parameter and its valid range (the field table)."""
    return {f.name: f.metadata["range"] for f in fields(UserModelConfig) if f.name != "seed"}


def available_profiles() -> list[str]:
    return sorted(p.stem for p in USERS_DIR.glob("*.json"))


def apply_user_params(cfg: UserModelConfig, params: dict[str, Any], *, where: str = "") -> UserModelConfig:
    """``cfg`` with ``params`` changed; ValueError naming an unknown or out-of-range one."""
    ranges = param_ranges()
    unknown = sorted(set(params) - set(ranges))
    if unknown:
        raise ValueError(f"unknown user parameter(s) {unknown}{where}; known: {sorted(ranges)}")
    values: dict[str, float] = {}
    for k, v in params.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"user parameter {k}{where} must be a number, got {v!r}")
        values[k] = float(v)
    return replace(cfg, **values)  # type: ignore[arg-type]  # (seed is an int; values are floats)


def load_user_profile(name_or_path: str | Path) -> tuple[str, UserModelConfig]:
    """(profile name, config) from a built-in profile name or a path to a profile JSON."""
    p, raw = read_named_json(
        name_or_path, USERS_DIR, what="user profile",
        unknown=lambda: f"unknown user profile {str(name_or_path)!r}; built-in: {available_profiles()} (or give a .json path)")
    if not isinstance(raw, dict) or not isinstance(raw.get("params", {}), dict):
        raise ValueError(f"user profile {p}: expected an object with a 'params' object")
    name = str(raw.get("name", p.stem))
    return name, apply_user_params(UserModelConfig(), raw.get("params", {}), where=f" in profile {p.name}")


def draw_population(base: UserModelConfig, n: int, seed: int) -> list[UserModelConfig]:
    """``n`` users around ``base`` (module docstring), user ``i`` with seed ``seed + i``."""
    if n < 1:
        raise ValueError("a population needs at least one user")
    rng = np.random.default_rng([seed, 16])
    users = []
    spread = [(f.name, f.metadata["spread"], f.metadata["range"]) for f in fields(UserModelConfig)
              if f.name != "seed" and f.metadata["spread"] > 0]
    for i in range(n):
        z = rng.standard_normal(len(spread))
        vals = {name: float(np.clip(getattr(base, name) * math.exp(s * zi), lo, hi))
                for (name, s, (lo, hi)), zi in zip(spread, z, strict=True)}
        users.append(replace(base, seed=seed + i, **vals))
    return users
