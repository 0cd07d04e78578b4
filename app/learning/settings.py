"""Learner settings (paper defaults), validated once at the boundary."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from app.core.fields import FieldSpec, FieldTable

__all__ = ["LearnerSettings", "LEARNER_FIELDS", "public_name", "public_names"]

LEARNER_FIELDS = FieldTable((
    FieldSpec("gamma", float, lo=0.0, hi=1.0, hi_open=True, step=0.001, per_joint=True,
              doc="GVF discount: one value for all GVFs or one per controlled joint"),
    FieldSpec("lambda_", float, lo=0.0, hi=1.0, label="lambda", step=0.01, doc="trace decay lambda"),
    FieldSpec("alpha", float, lo=1e-6, hi=2.0, step=0.01,
              doc="normalised step size (alpha / active features per update)"),
    FieldSpec("learning", bool, doc="learning on/off"),
))
"""Range of every learner setting: the one definition the dataclass, the API schema,
the CLI and the dashboard derive theirs from (:mod:`app.core.fields`)."""


def public_name(name: str) -> str:
    """How the API, the recordings and the CLI spell setting ``name``: ``lambda_`` (a Python
    keyword with a trailing underscore) is ``lambda``; every other name is itself."""
    return LEARNER_FIELDS[name].public_name if name in LEARNER_FIELDS else name


def public_names(values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` keyed by :func:`public_name` (settings of other layers pass through)."""
    return {public_name(k): v for k, v in values.items()}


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
        g = self.gamma
        if isinstance(g, (int, float)):
            g = (g,)
        if not isinstance(g, (tuple, list)) or len(g) == 0:
            raise ValueError(f"gamma needs at least one value, got {self.gamma!r}")
        for x in g:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not LEARNER_FIELDS["gamma"].contains(x):
                raise ValueError(f"gamma must be in {LEARNER_FIELDS['gamma'].range_text()}, got {x!r}")
        object.__setattr__(self, "gamma", tuple(float(x) for x in g))
        for spec in LEARNER_FIELDS:
            if spec.name != "gamma":
                spec.check(getattr(self, spec.name))  # ValueError naming the field and its range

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
