"""What every assistance strategy shares: its inputs, its outputs, its parameters.

A strategy is a pure function ``(AssistInputs, params) -> AssistOutput``: the joint
velocities it wants for the unattended joints, and what the dashboard shows about it
(per joint how strongly it assists, 0 to 1; why: its confidence; the horizon in use;
where it is taking the joint). The paper's rules (move only while the user moves;
hold after a toggle) are applied around every strategy by
:func:`app.control.assist.step.assist_step`, and every command still passes the
session's :class:`~app.control.safety.SafetyFilter`.

Parameters are a frozen dataclass per strategy whose fields carry their range in
``metadata`` (``param(default, lo, hi, doc)``): validation, the CLI's help and (later)
the API schema all read that one table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple
from collections.abc import Callable

import numpy as np

from app.control.settings import ControlSettings
from app.core.signals import AssistSignals

__all__ = ["AssistInputs", "AssistOutput", "AssistParams", "Strategy", "param", "param_table", "idle_output"]


class AssistInputs(NamedTuple):
    """Everything a strategy may look at, for one step."""

    angles_rad: np.ndarray
    """Angles of the controlled joints."""
    prediction_rad: np.ndarray
    """The session's own GVF predictions (the paper's, one per joint)."""
    paper_horizon_steps: np.ndarray
    """Horizon of those predictions per joint, ``1 / (1 - gamma)`` steps."""
    signals: AssistSignals | None
    """The learned bank predictions and confidence terms (None: not learned)."""
    attended: int
    """The joint the user drives."""
    signal: float
    """The user's signal as used (clipped, deadband applied)."""
    settings: ControlSettings
    """Control settings (k, rate, caps)."""


class AssistOutput(NamedTuple):
    """A strategy's answer. The attended joint's entries are ignored by the gate."""

    velocity_rad_s: np.ndarray
    """Requested velocity of every joint (before the automation cap and safety)."""
    strength: np.ndarray
    """How strongly each joint is assisted now, 0 (plain TPC) to 1 (fully)."""
    confidence: np.ndarray
    """Why: the strategy's confidence in its prediction for each joint, 0 to 1."""
    horizon_steps: np.ndarray
    """Horizon in use per joint, in steps (the blend's weighted mean)."""
    target_rad: np.ndarray
    """Where the strategy is taking each joint."""


def idle_output(angles_rad: np.ndarray) -> AssistOutput:
    """No assistance: nothing moves, the joints stay where they are."""
    n = angles_rad.shape[0]
    return AssistOutput(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), angles_rad.copy())


def param(default: float, lo: float, hi: float, doc: str) -> Any:
    """A strategy parameter with its range ``[lo, hi]`` (the one place it is written)."""
    return field(default=default, metadata={"lo": lo, "hi": hi, "doc": doc})


@dataclass(frozen=True)
class AssistParams:
    """Base of every strategy's parameters: validates each field against its range."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            lo, hi = f.metadata["lo"], f.metadata["hi"]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{f.name} must be a finite number, got {v!r}")
            if not lo <= v <= hi:
                raise ValueError(f"{f.name} must be in [{lo:g}, {hi:g}], got {v!r}")
            object.__setattr__(self, f.name, float(v))

    def to_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def param_table(params_type: type[AssistParams]) -> list[dict[str, Any]]:
    """name, default, lo, hi, doc of each parameter (for the CLI help and API schemas)."""
    return [{"name": f.name, "default": f.default, "lo": f.metadata["lo"], "hi": f.metadata["hi"],
             "doc": f.metadata["doc"]} for f in fields(params_type)]


@dataclass(frozen=True)
class Strategy:
    """One assistance strategy, as registered in :data:`app.control.assist.ASSISTS`."""

    name: str
    summary: str
    """One line for ``--list-assists`` and the dashboard's selector."""
    params_type: type[AssistParams]
    step: Callable[[AssistInputs, Any], AssistOutput]
    needs_signals: bool
    """Needs the learned bank and confidence terms (the session then learns them)."""
    drives: bool = True
    """False for ``none``: the assisted phase stays TPC."""
    arbiter_policy: Callable[[Any, float], dict[str, float]] | None = None
    """For a strategy that lets the learned arbiter (:mod:`app.learning.arbiter`) choose
    its ingredient: ``(params, rate_hz) -> ArbiterPolicy's fields`` (None: no arbiter)."""
