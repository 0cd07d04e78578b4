"""EMG calibration: per-channel Smin/Smax of the mean absolute value (MAV).

``MAV_t^c = (1/N) sum_{i<N} |x_{t-i}^c|`` over a sliding window of N samples; a
channel's level is ``clip((MAV - Smin) / (Smax - Smin), 0, 1)``. :func:`calibrate`
sets Smin just above the rest level and Smax at a fraction of the maximum
contraction (see :mod:`app.inputs.emg` for the whole chain).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

__all__ = ["EmgCalibration", "mean_absolute_value", "normalise", "calibrate"]


@dataclass(frozen=True)
class EmgCalibration:
    """Per-channel threshold ``s_min`` and saturation ``s_max`` of the MAV."""

    s_min: tuple[float, ...]
    s_max: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "s_min", tuple(float(x) for x in self.s_min))
        object.__setattr__(self, "s_max", tuple(float(x) for x in self.s_max))
        if len(self.s_min) != len(self.s_max) or not self.s_min:
            raise ValueError("s_min and s_max need one value per channel")
        for c, (lo, hi) in enumerate(zip(self.s_min, self.s_max, strict=True)):
            if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo < hi):
                raise ValueError(f"channel {c}: need 0 <= s_min < s_max, got {lo}, {hi}")

    @property
    def n_channels(self) -> int:
        return len(self.s_min)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> EmgCalibration:
        d = json.loads(Path(path).read_text())
        return cls(tuple(d["s_min"]), tuple(d["s_max"]))


def mean_absolute_value(x: np.ndarray, window: int = 10) -> np.ndarray:
    """Sliding MAV over ``window`` samples of (n, channels) ``x``: (n - window + 1, channels)."""
    a = np.abs(np.asarray(x, dtype=np.float64))
    if a.shape[0] < window:
        return np.zeros((0, a.shape[1]))
    c = np.concatenate([np.zeros((1, a.shape[1])), np.cumsum(a, axis=0)])
    return (c[window:] - c[:-window]) / window


def normalise(mav: np.ndarray, cal: EmgCalibration) -> np.ndarray:
    """Threshold and normalise MAV values: 0 at or below Smin, 1 at or above Smax."""
    lo, hi = np.array(cal.s_min), np.array(cal.s_max)
    return np.clip((np.asarray(mav) - lo) / (hi - lo), 0.0, 1.0)


def calibrate(rest: np.ndarray, contraction: np.ndarray, *, window: int = 10,
              rest_percentile: float = 99.0, rest_margin: float = 1.2,
              max_percentile: float = 99.0, max_fraction: float = 0.7) -> EmgCalibration:
    """Smin/Smax from raw recordings (n, channels) at rest and at maximum contraction.

    ``contraction`` may hold each site's maximum contraction in turn: the
    statistics are per channel. ``Smin = rest_margin * P_rest`` (P = the
    ``rest_percentile`` of the rest MAV: just above rest), ``Smax = max_fraction
    * P_max`` (so a comfortable, not maximal, effort gives full signal).
    """
    m_rest = mean_absolute_value(rest, window)
    m_max = mean_absolute_value(contraction, window)
    if not len(m_rest) or not len(m_max):
        raise ValueError(f"each recording needs at least {window} samples")
    s_min = rest_margin * np.percentile(m_rest, rest_percentile, axis=0)
    s_max = max_fraction * np.percentile(m_max, max_percentile, axis=0)
    for c in range(len(s_min)):
        if not s_max[c] > s_min[c]:
            raise ValueError(f"channel {c}: contraction ({s_max[c]:.4g}) not above rest ({s_min[c]:.4g}); "
                             "check the electrode or record again")
    return EmgCalibration(tuple(s_min), tuple(s_max))
