"""Learner settings (paper defaults), validated once at the boundary."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

__all__ = ["LearnerSettings"]


@dataclass(frozen=True)
class LearnerSettings:
    """True Online TD(lambda) settings shared by the session's GVFs."""

    gamma: tuple[float, ...] = (0.95,)
    """Discount per GVF (one per controlled joint; one value is broadcast).
    0.95 = 1 - 1/20: predictions about 20 steps (0.67 s at 30 Hz) ahead."""
    lambda_: float = 0.95
    """Trace decay (paper: 0.95)."""
    alpha: float = 0.3
    """Normalised step size in [1e-6, 2]: each update uses ``alpha / n_active`` (paper: 0.3).
    Tinier values would underflow towards subnormal floats and learn nothing."""
    learning: bool = True
    """Learning on (the paper kept it on in every phase)."""

    def __post_init__(self) -> None:
        g = self.gamma if isinstance(self.gamma, tuple) else (self.gamma,)
        if isinstance(self.gamma, (int, float)):
            object.__setattr__(self, "gamma", (float(self.gamma),))
            g = self.gamma
        if len(g) == 0:
            raise ValueError("gamma needs at least one value")
        for x in g:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or not 0.0 <= x < 1.0:
                raise ValueError(f"gamma must be in [0, 1), got {x!r}")
        object.__setattr__(self, "gamma", tuple(float(x) for x in g))
        lam = self.lambda_
        if isinstance(lam, bool) or not isinstance(lam, (int, float)) or not math.isfinite(lam) or not 0.0 <= lam <= 1.0:
            raise ValueError(f"lambda must be in [0, 1], got {lam!r}")
        a = self.alpha
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) or not 1e-6 <= a <= 2.0:
            raise ValueError(f"alpha must be in [1e-6, 2], got {a!r}")
        if not isinstance(self.learning, bool):
            raise ValueError(f"learning must be true or false, got {self.learning!r}")

    def gammas(self, n: int) -> tuple[float, ...]:
        """Gamma for each of ``n`` GVFs (a single value is broadcast)."""
        if len(self.gamma) == 1:
            return self.gamma * n
        if len(self.gamma) != n:
            raise ValueError(f"gamma has {len(self.gamma)} values for {n} GVFs")
        return self.gamma

    def replace(self, **changes: Any) -> LearnerSettings:
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(f"unknown learner setting(s) {unknown}; known: {sorted(known)}")
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["gamma"] = list(self.gamma)
        return d
