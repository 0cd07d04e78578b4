"""The one place every command passes before it reaches a backend.

:meth:`SafetyFilter.apply` turns a velocity command over all of the arm's joints
into one that is safe to send:

* non-finite commands (NaN/inf anywhere) become hold (all zeros) and are counted;
* each joint's speed is capped (``speed_cap_rad_s``);
* each joint's velocity is limited so that one period ``dt_s`` of motion keeps
  the joint inside ``[lo, hi]`` (the limits already include the margin): a joint
  at a limit can only move away from it.

Backends receive only what this returns, and the session logs that, not the
request.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field

import numpy as np

__all__ = ["SafetyFilter"]

_le = operator.le


@dataclass
class SafetyFilter:
    """Clamps every command (see the module docstring). The limits and caps are read
    once, at construction; ``dt_s`` may change between calls."""

    lo_rad: np.ndarray
    hi_rad: np.ndarray
    speed_cap_rad_s: np.ndarray
    dt_s: float
    rejected_nonfinite: int = field(default=0)
    """How many commands were replaced by hold because they were not finite."""
    clamped: int = field(default=0)
    """How many commands were changed by a speed or position clamp."""

    def __post_init__(self) -> None:
        cap = np.broadcast_to(np.asarray(self.speed_cap_rad_s, dtype=np.float64), np.shape(self.lo_rad))
        # Per-joint constants as plain floats: with a handful of joints a Python loop
        # costs a fraction of a dozen numpy calls, and the arithmetic is the same.
        self._limits = list(zip(np.asarray(self.lo_rad, dtype=np.float64).tolist(),
                                np.asarray(self.hi_rad, dtype=np.float64).tolist(), cap.tolist(), strict=True))
        self._n = len(self._limits)
        self._lo_f = [lim[0] for lim in self._limits]
        self._hi_f = [lim[1] for lim in self._limits]

    def apply(self, velocity_rad_s: np.ndarray, angles_rad: np.ndarray) -> np.ndarray:
        """The safe version of ``velocity_rad_s`` at the measured ``angles_rad``."""
        v = np.asarray(velocity_rad_s, dtype=np.float64)
        q = np.asarray(angles_rad, dtype=np.float64)
        n = self._n
        if v.shape != (n,) or q.shape != (n,):
            self.rejected_nonfinite += 1
            return np.zeros(n)
        return self.apply_floats(v.tolist(), q.tolist())

    def apply_floats(self, velocity_rad_s: list[float], angles_rad: list[float]) -> np.ndarray:
        """:meth:`apply` for plain floats, one per joint (the session's hot path: it
        already holds the reading as floats). Lists of the wrong length are refused
        like wrong shapes (hold)."""
        n = self._n
        if len(velocity_rad_s) != n or len(angles_rad) != n:
            self.rejected_nonfinite += 1
            return np.zeros(n)
        inv_dt = 1.0 / self.dt_s
        if all(map(_le, self._lo_f, angles_rad)) and all(map(_le, angles_rad, self._hi_f)):
            # Every joint inside its limits (NaN fails the test; the usual case): the joints
            # at rest keep their command as it is, the others take the full path below.
            out = velocity_rad_s  # copied at the first change (the caller's list stays as it was)
            changed = False
            limits = self._limits
            for j, vi in enumerate(velocity_rad_s):
                if vi == 0.0:
                    continue
                if not math.isfinite(vi):
                    self.rejected_nonfinite += 1
                    return np.zeros(n)
                lo, hi, cap = limits[j]
                qi = angles_rad[j]
                up = (hi - qi) * inv_dt
                up = 0.0 if up < 0.0 else (cap if up > cap else up)
                down = (lo - qi) * inv_dt
                down = -cap if down < -cap else (0.0 if down > 0.0 else down)
                o = up if vi > up else (down if vi < down else vi)
                if o != vi:
                    if not changed:
                        out = list(velocity_rad_s)
                        changed = True
                    out[j] = o
            if changed:
                self.clamped += 1
            return np.array(out)
        out = []
        changed = False
        for vi, qi, (lo, hi, cap) in zip(velocity_rad_s, angles_rad, self._limits, strict=True):
            if vi == 0.0 and lo <= qi <= hi:
                # At rest inside the limits (most joints, most steps): nothing to clamp.
                # (A NaN position fails the range test and takes the full path.)
                out.append(vi)
                continue
            # NaN/inf in a command or in a position (without a trustworthy position no
            # motion is safe either): hold everything.
            if not (math.isfinite(vi) and math.isfinite(qi)):
                self.rejected_nonfinite += 1
                return np.zeros(n)
            # Largest speeds that keep q + v dt within [lo, hi] (never pushing further
            # out of them), within the speed cap: up in [0, cap], down in [-cap, 0].
            up = (hi - qi) * inv_dt
            up = 0.0 if up < 0.0 else (cap if up > cap else up)
            down = (lo - qi) * inv_dt
            down = -cap if down < -cap else (0.0 if down > 0.0 else down)
            o = up if vi > up else (down if vi < down else vi)
            changed = changed or o != vi
            out.append(o)
        if changed:
            self.clamped += 1
        return np.array(out)
