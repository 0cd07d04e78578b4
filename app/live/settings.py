"""The one validated path for live settings changes (HTTP API and dashboard alike).

:func:`apply_settings` takes a partial update (field -> value), validates every
field (types, ranges, enums, finiteness; unknown fields refused), builds the new
immutable settings objects off the loop thread, and swaps them in on the loop
thread between two steps. Either every field changes or none does.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from app.live.loop import INPUT_SOURCES, ControlLoop

__all__ = ["SettingsUpdate", "SettingsRead", "apply_settings", "read_settings", "SettingsError"]


class SettingsError(ValueError):
    """A settings update that was refused; ``field`` names the culprit."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def _finite(v: float | None) -> float | None:
    if v is not None and not math.isfinite(v):
        raise ValueError("must be a finite number")
    return v


class SettingsUpdate(BaseModel):
    """A partial settings change; omitted fields stay as they are."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True, allow_inf_nan=False, strict=True)

    mode: Literal["tpc", "dpcc"] | None = Field(None, description="tpc: user alone; dpcc: unattended joints follow predictions")
    k: float | None = Field(None, gt=0.0, le=1.0, description="DPCC gain (Eq. 1), 0 < k <= 1")
    gamma: float | list[float] | None = Field(
        None, description="GVF discount in [0, 1): one value for all GVFs or one per controlled joint")
    lambda_: float | None = Field(None, alias="lambda", ge=0.0, le=1.0, description="trace decay lambda in [0, 1]")
    alpha: float | None = Field(None, ge=1e-6, le=2.0,
                                description="normalised step size in [1e-6, 2] (alpha / active features per update)")
    learning: bool | None = Field(None, description="learning on/off")
    user_speed_rad_s: float | None = Field(None, gt=0.0, le=5.0, description="attended joint speed at full signal")
    hold_after_toggle_s: float | None = Field(None, ge=0.0, le=10.0, description="unattended joints held after a toggle")
    deadband: float | None = Field(None, ge=0.0, lt=1.0, description="|signal| at or below this is no movement")
    automation_speed_cap_rad_s: float | None = Field(None, gt=0.0, le=10.0, description="speed cap of automated joints")
    rate_hz: float | None = Field(None, ge=1.0, le=200.0, description="loop and Eq. 1 update rate")
    input_source: Literal["sim", "browser", "api", "emg"] | None = Field(
        None, description="who drives the arm (emg: only when serve was given an EMG calibration)")
    input_timeout_s: float | None = Field(None, gt=0.0, le=5.0, description="deadman: input older than this is signal 0")

    @field_validator("gamma")
    @classmethod
    def _gamma(cls, v: float | list[float] | None) -> float | list[float] | None:
        vals = [v] if isinstance(v, (int, float)) else (v or [])
        if isinstance(v, list) and not v:
            raise ValueError("needs at least one value")
        for x in vals:
            if not math.isfinite(x) or not 0.0 <= x < 1.0:
                raise ValueError(f"gamma must be in [0, 1), got {x!r}")
        return v


class SettingsRead(BaseModel):
    """All live settings."""

    mode: str
    k: float
    gamma: list[float]
    lambda_: float = Field(serialization_alias="lambda")
    alpha: float
    learning: bool
    user_speed_rad_s: float
    hold_after_toggle_s: float
    deadband: float
    automation_speed_cap_rad_s: float
    rate_hz: float
    input_source: str
    input_timeout_s: float


_CONTROL = {"mode", "k", "user_speed_rad_s", "hold_after_toggle_s", "deadband", "automation_speed_cap_rad_s", "rate_hz"}
_LEARNER = {"gamma", "lambda_", "alpha", "learning"}


def read_settings(loop: ControlLoop) -> dict[str, Any]:
    """The full settings as a JSON-ready dict (``lambda`` spelled as in the API)."""
    s = loop.session
    c, lr = s.control, s.learner_settings
    return SettingsRead(
        mode=c.mode, k=c.k, gamma=list(lr.gamma), lambda_=lr.lambda_, alpha=lr.alpha, learning=lr.learning,
        user_speed_rad_s=c.user_speed_rad_s, hold_after_toggle_s=c.hold_after_toggle_s, deadband=c.deadband,
        automation_speed_cap_rad_s=c.automation_speed_cap_rad_s, rate_hz=c.rate_hz,
        input_source=loop.input_source, input_timeout_s=loop.input_timeout_s,
    ).model_dump(by_alias=True)


def apply_settings(loop: ControlLoop, update: SettingsUpdate | dict[str, Any]) -> dict[str, Any]:
    """Validate and apply a partial update atomically; return the full settings.

    Raises pydantic's ValidationError (bad types, ranges, unknown fields) or
    SettingsError (a rule that spans fields, e.g. gamma's length); in both cases
    nothing has changed.
    """
    upd = update if isinstance(update, SettingsUpdate) else SettingsUpdate.model_validate(update)
    changes = upd.model_dump(exclude_unset=True, by_alias=False)
    for name, value in changes.items():
        if value is None:
            raise SettingsError(name if name != "lambda_" else "lambda", "may not be null")

    def swap() -> dict[str, Any]:
        s = loop.session
        ctrl = {k: v for k, v in changes.items() if k in _CONTROL}
        lrn = {k: v for k, v in changes.items() if k in _LEARNER}
        try:
            new_c = s.control.replace(**ctrl) if ctrl else s.control
        except ValueError as e:
            raise SettingsError(next(iter(ctrl)), str(e)) from None
        if "gamma" in lrn:
            g = lrn["gamma"]
            g = tuple(g) if isinstance(g, list) else (g,)
            if len(g) not in (1, len(s.joints)):
                raise SettingsError("gamma", f"give 1 value or {len(s.joints)} (one per joint {list(s.joints)}), got {len(g)}")
            lrn["gamma"] = g
        try:
            new_l = s.learner_settings.replace(**lrn) if lrn else s.learner_settings
        except ValueError as e:
            raise SettingsError(next(iter(lrn)), str(e)) from None
        # (Selecting EMG drops stale samples; refused when no EMG is configured.)
        if changes.get("input_source") == "emg":
            try:
                loop.select_emg()
            except ValueError as e:
                raise SettingsError("input_source", str(e)) from None
        # All validated: apply together, between two steps. The learner goes first:
        # its step-size check is the only one left that can refuse, and it changes
        # nothing when it does.
        if lrn:
            try:
                s.set_learner(new_l)
            except ValueError as e:
                raise SettingsError(next(iter(lrn)), str(e)) from None
        if ctrl:
            s.set_control(new_c)
        if "input_source" in changes:
            loop.input_source = changes["input_source"]
            loop.release_input(loop.input_source)
        if "input_timeout_s" in changes:
            loop.input_timeout_s = float(changes["input_timeout_s"])
        if changes:
            from app.session.session import SessionEvent

            s.events.append(SessionEvent("settings", loop.clock.now(), s.step_index, "update",
                                         {k if k != "lambda_" else "lambda": v for k, v in changes.items()}))
        return read_settings(loop)

    return loop.call(swap)


assert set(INPUT_SOURCES) == {"sim", "browser", "api", "emg"}
