"""The EMG decoder: raw sample chunks in, (signal, toggle) out at the control rate.

Pure (no clock, no I/O); the equations are in :mod:`app.inputs.emg`'s docstring.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from app.inputs.emg.calibration import EmgCalibration

__all__ = ["EmgDecoderConfig", "EmgOutput", "EmgDecoder"]


@dataclass(frozen=True)
class EmgDecoderConfig:
    """Which channel does what, and the toggle detector's settings."""

    sample_rate_hz: float = 200.0
    """The stream's rate (the paper: 200 Hz); the detector's times are in samples of it."""
    window: int = 10
    """MAV window in samples (the paper: 10)."""
    site_a: int = 0
    """Channel whose contraction gives a positive signal."""
    site_b: int = 1
    """Channel whose contraction gives a negative signal."""
    toggle_site: int | None = 2
    """Channel that toggles (``toggle_mode="site"``)."""
    toggle_mode: Literal["site", "cocontraction"] = "site"
    toggle_on: float = 0.5
    """Normalised level of the toggle site that fires a toggle."""
    toggle_off: float = 0.2
    """Level below which a site counts as relaxed (re-arms the detector)."""
    refractory_s: float = 0.3
    """No second toggle within this time of one."""
    cocontraction_on: float = 0.3
    """Level both sites must reach for a co-contraction."""
    cocontraction_window_s: float = 0.15
    """Both onsets within this time of each other make a co-contraction."""

    def __post_init__(self) -> None:
        if self.toggle_mode not in ("site", "cocontraction"):
            raise ValueError(f"toggle_mode must be 'site' or 'cocontraction', got {self.toggle_mode!r}")
        if self.toggle_mode == "site" and self.toggle_site is None:
            raise ValueError("toggle_mode 'site' needs a toggle_site")
        if not 0.0 <= self.toggle_off < self.toggle_on <= 1.0:
            raise ValueError("need 0 <= toggle_off < toggle_on <= 1")
        if not self.toggle_off < self.cocontraction_on <= 1.0:
            raise ValueError("need toggle_off < cocontraction_on <= 1")
        if self.window < 1 or self.sample_rate_hz <= 0:
            raise ValueError("window and sample_rate_hz must be positive")

    def channels(self) -> list[int]:
        used = [self.site_a, self.site_b]
        return used + ([self.toggle_site] if self.toggle_mode == "site" and self.toggle_site is not None else [])


class EmgOutput(NamedTuple):
    signal: float
    """u in [-1, 1]."""
    toggle: bool
    levels: np.ndarray
    """Normalised level of every channel at the latest sample."""


class EmgDecoder:
    """The chain of the module docstring, fed chunks of raw samples (pure: no clock, no I/O)."""

    def __init__(self, calibration: EmgCalibration, config: EmgDecoderConfig = EmgDecoderConfig()) -> None:
        bad = [c for c in config.channels() if not 0 <= c < calibration.n_channels]
        if bad:
            raise ValueError(f"channel(s) {bad} not in the calibration's {calibration.n_channels} channels")
        self.cal = calibration
        self.config = config
        self._lo = np.array(calibration.s_min)
        self._span = np.array(calibration.s_max) - self._lo
        self.reset()

    def reset(self) -> None:
        n, w = self.cal.n_channels, self.config.window
        self._tail = np.zeros((w - 1, n))
        self.levels = np.zeros(n)
        self.samples = 0
        self.pending_toggles = 0
        self.toggles = 0
        self._armed = True
        self._last_toggle = -np.inf
        self._onset: list[float | None] = [None, None]  # co-contraction: onset time of sites A and B
        self._suppress = False

    def push(self, samples: np.ndarray) -> None:
        """Process raw samples, (n, channels)."""
        x = np.asarray(samples, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.cal.n_channels:
            raise ValueError(f"expected (n, {self.cal.n_channels}) samples, got shape {x.shape}")
        if not len(x):
            return
        x = np.where(np.isfinite(x), x, 0.0)
        a = np.concatenate([self._tail, np.abs(x)])
        w = self.config.window
        c = np.concatenate([np.zeros((1, a.shape[1])), np.cumsum(a, axis=0)])
        mav = (c[w:] - c[:-w]) / w
        if w > 1:
            self._tail = a[-(w - 1):]
        lv = np.clip((mav - self._lo) / self._span, 0.0, 1.0)
        t0 = self.samples
        self.samples += len(x)
        if self.config.toggle_mode == "site":
            self._detect_site(lv[:, self.config.toggle_site], t0)
        else:
            self._detect_cocontraction(lv[:, self.config.site_a], lv[:, self.config.site_b], t0)
        self.levels = lv[-1]

    def _fire(self, t_s: float) -> None:
        if t_s - self._last_toggle >= self.config.refractory_s:
            self._last_toggle = t_s
            self.pending_toggles += 1
            self.toggles += 1

    def _detect_site(self, lv: np.ndarray, t0: int) -> None:
        cfg = self.config
        k, n = 0, len(lv)
        while k < n:  # jump from one state change to the next
            if self._armed:
                hits = np.flatnonzero(lv[k:] >= cfg.toggle_on)
                if not hits.size:
                    return
                k += int(hits[0])
                self._armed = False  # this burst is used up, even if refractory blocks it
                self._fire((t0 + k) / cfg.sample_rate_hz)
            else:
                hits = np.flatnonzero(lv[k:] <= cfg.toggle_off)
                if not hits.size:
                    return
                k += int(hits[0])
                self._armed = True

    def _detect_cocontraction(self, la: np.ndarray, lb: np.ndarray, t0: int) -> None:
        cfg = self.config
        rate = cfg.sample_rate_hz
        for k in range(len(la)):
            t = (t0 + k) / rate
            for i, lvl in enumerate((la[k], lb[k])):
                if lvl >= cfg.cocontraction_on and self._onset[i] is None:
                    self._onset[i] = t
                elif lvl <= cfg.toggle_off:
                    self._onset[i] = None
            a, b = self._onset
            if self._armed and a is not None and b is not None and abs(a - b) <= cfg.cocontraction_window_s:
                self._armed = False
                self._suppress = True
                self._fire(t)
            elif not self._armed and a is None and b is None:
                self._armed = True
                self._suppress = False

    def output(self) -> EmgOutput:
        """The signal at the latest sample and whether a toggle fired (one per call)."""
        cfg = self.config
        lv = self.levels
        u = 0.0 if self._suppress else float(np.clip(lv[cfg.site_a] - lv[cfg.site_b], -1.0, 1.0))
        toggle = self.pending_toggles > 0
        if toggle:
            self.pending_toggles -= 1
        return EmgOutput(u, toggle, lv.copy())

    def step(self, samples: np.ndarray) -> EmgOutput:
        """:meth:`push` then :meth:`output`: one control step."""
        self.push(samples)
        return self.output()
