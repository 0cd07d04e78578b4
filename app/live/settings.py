"""The one validated path for live settings changes (HTTP API and dashboard alike).

:func:`apply_settings` takes a partial update (field -> value), validates every
field (types, ranges, enums, finiteness; unknown fields refused), builds the new
immutable settings objects off the loop thread, and swaps them in on the loop
thread between two steps. Either every field changes or none does.

The assistance strategy is a setting too: ``assist`` names a strategy or alias
(:func:`~app.control.assist.assist_names`) and ``assist_params`` its parameters.
Choosing ``assist`` starts from that name's parameters (its defaults, an alias's
overrides) with ``assist_params`` on top; ``assist_params`` alone changes the
current strategy's parameters and keeps the others. Both go through
:func:`~app.control.assist.select_assist` (the one validation path, shared with the
CLI); a refusal names the field (``assist`` or ``assist_params.<name>``, from the
strategy's field table :func:`~app.control.assist.fields.assist_fields`). The new
selection replaces the loop's (``LoopConfig.assist``: later sessions keep it) and the
session's (``Session.set_assist``) together, and is noted in full (name, strategy,
parameters) under ``assist`` in the settings event. ``assist_strategy`` is read-only
(it follows from ``assist``); a PATCH may carry it, so that the body ``GET`` returns can
be sent back to restore every setting, and it is refused unless it is the strategy
in force after the change.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator

from app.control.assist import AssistSelection, assist_names, select_assist
from app.control.assist.fields import assist_catalogue, culprit
from app.control.settings import CONTROL_FIELDS, Mode
from app.control.switching_names import SWITCHINGS, check_switching
from app.core.fields import FieldSpec
from app.learning.settings import LEARNER_FIELDS, public_name, public_names
from app.live.input_arbiter import INPUT_FIELDS, InputSource
from app.live.loop import ControlLoop

__all__ = ["SettingsUpdate", "SettingsRead", "apply_settings", "read_settings", "SettingsError", "SETTINGS_FIELDS"]

SETTINGS_FIELDS: tuple[FieldSpec, ...] = (*CONTROL_FIELDS, *LEARNER_FIELDS, *INPUT_FIELDS)
"""Every live setting, as defined by the layer that owns it. :class:`SettingsUpdate`'s
constraints are derived from these; ``tests/test_settings_fields.py`` checks that the
dataclasses, this schema, the CLI and the dashboard agree on every one."""


class SettingsError(ValueError):
    """A settings update that was refused; ``field`` names the culprit."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def _c(name: str) -> Any:
    return Field(None, **CONTROL_FIELDS[name].pydantic())


def _l(name: str, **kw: Any) -> Any:
    return Field(None, **LEARNER_FIELDS[name].pydantic(), **kw)


def _i(name: str) -> Any:
    return Field(None, **INPUT_FIELDS[name].pydantic())


def _assist_params_doc() -> str:
    """Each strategy's parameters and ranges, from their field tables (for the schema)."""
    parts = []
    for name, entry in assist_catalogue().items():
        params = ", ".join(f"{p} {d['range']}" for p, d in entry["params"].items()) or "none"
        parts.append(f"{name}: {params}")
    return ("parameters of the assistance (of `assist` if given, else of the current one); "
            "GET /api/settings/assists lists them with defaults and docs. " + "; ".join(parts))


_ASSIST_ENUM: dict[str, Any] = {"enum": assist_names()}
"""The names ``assist`` takes, for the schema (``select_assist`` is what refuses others)."""


_SWITCHING_ENUM: dict[str, Any] = {"enum": sorted(SWITCHINGS)}
"""The names ``switching`` takes, for the schema (``check_switching`` is what refuses others)."""


class SettingsUpdate(BaseModel):
    """A partial settings change; omitted fields stay as they are (ranges: :data:`SETTINGS_FIELDS`)."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True, allow_inf_nan=False, strict=True)

    mode: Mode | None = _c("mode")
    k: float | None = _c("k")
    gamma: float | list[float] | None = _l("gamma")
    lambda_: float | None = _l("lambda_", alias="lambda")
    alpha: float | None = _l("alpha")
    learning: bool | None = _l("learning")
    user_speed_rad_s: float | None = _c("user_speed_rad_s")
    hold_after_toggle_s: float | None = _c("hold_after_toggle_s")
    deadband: float | None = _c("deadband")
    automation_speed_cap_rad_s: float | None = _c("automation_speed_cap_rad_s")
    rate_hz: float | None = _c("rate_hz")
    input_source: InputSource | None = _i("input_source")
    input_timeout_s: float | None = _i("input_timeout_s")
    assist: str | None = Field(None, max_length=64, json_schema_extra=_ASSIST_ENUM,
                               description="assistance strategy of the DPCC mode (or an alias); starts from "
                                           "its default parameters")
    assist_params: dict[str, float] | None = Field(None, description=_assist_params_doc())
    switching: str | None = Field(None, max_length=64, json_schema_extra=_SWITCHING_ENUM,
                                  description="which joint a toggle reaches: " + "; ".join(
                                      f"{k}: {v}" for k, v in SWITCHINGS.items()))
    assist_strategy: str | None = Field(None, max_length=64,
                                        description="read-only (it follows from assist): accepted only if it is "
                                                    "the strategy in force after the change, so that GET's body "
                                                    "can be sent back")

    @field_validator("gamma")
    @classmethod
    def _gamma(cls, v: float | list[float] | None) -> float | list[float] | None:
        vals = [v] if isinstance(v, (int, float)) else (v or [])
        if isinstance(v, list) and not v:
            raise ValueError("needs at least one value")
        spec = LEARNER_FIELDS["gamma"]
        for x in vals:
            if not math.isfinite(x) or not spec.contains(x):
                raise ValueError(f"gamma must be in {spec.range_text()}, got {x!r}")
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
    assist: str
    """The assistance as chosen (a strategy or an alias)."""
    assist_strategy: str
    """The strategy it runs."""
    assist_params: dict[str, float]
    """All of the strategy's parameters in force."""
    switching: str
    """The switching strategy (``fixed``: the paper's cyclic toggle)."""


_CONTROL = frozenset(CONTROL_FIELDS.names)
_LEARNER = frozenset(LEARNER_FIELDS.names)


def read_settings(loop: ControlLoop) -> dict[str, Any]:
    """The full settings as a JSON-ready dict (``lambda`` spelled as in the API)."""
    s = loop.session
    c, lr = s.control, s.learner_settings
    return SettingsRead(
        mode=c.mode, k=c.k, gamma=list(lr.gamma), lambda_=lr.lambda_, alpha=lr.alpha, learning=lr.learning,
        user_speed_rad_s=c.user_speed_rad_s, hold_after_toggle_s=c.hold_after_toggle_s, deadband=c.deadband,
        automation_speed_cap_rad_s=c.automation_speed_cap_rad_s, rate_hz=c.rate_hz,
        input_source=loop.input_source, input_timeout_s=loop.input_timeout_s,
        assist=s.assist.selection.name, assist_strategy=s.assist.selection.strategy_name,
        assist_params=s.assist.selection.params.to_dict(), switching=s.switching.name,
    ).model_dump(by_alias=True)


def _new_assist(current: AssistSelection, changes: dict[str, Any]) -> AssistSelection | None:
    """The selection ``changes`` ask for (None: they do not touch the assistance);
    SettingsError naming the field if :func:`select_assist` refuses it."""
    if "assist" not in changes and "assist_params" not in changes:
        return None
    given = dict(changes.get("assist_params") or {})
    if "assist" in changes:
        name, params = changes["assist"], given
    else:
        name, params = current.name, {**current.params.to_dict(), **given}
    try:
        return select_assist(name, params)
    except ValueError as e:
        raise SettingsError(culprit(name, given) if "assist" in changes or given else "assist_params",
                            str(e)) from None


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
            raise SettingsError(public_name(name), "may not be null")

    def swap() -> dict[str, Any]:
        s = loop.session
        want_strategy = changes.pop("assist_strategy", None)  # read-only: a check, never a change
        new_assist = _new_assist(s.assist.selection, changes)
        after = new_assist or s.assist.selection
        if want_strategy is not None and after.strategy_name != want_strategy:
            raise SettingsError("assist_strategy", f"is set by assist: {after.name!r} runs "
                                                   f"{after.strategy_name!r}, not {want_strategy!r}")
        if "switching" in changes:
            try:
                check_switching(changes["switching"])
            except ValueError as e:
                raise SettingsError("switching", str(e)) from None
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
                raise SettingsError(
                    "gamma", f"give 1 value or {len(s.joints)} (one per joint {list(s.joints)}), got {len(g)}")
            lrn["gamma"] = g
        try:
            new_l = s.learner_settings.replace(**lrn) if lrn else s.learner_settings
        except ValueError as e:
            raise SettingsError(next(iter(lrn)), str(e)) from None
        # EMG is refused when none is configured; selecting it (below, once nothing else can
        # refuse) drops stale samples.
        if changes.get("input_source") == "emg" and loop.emg is None:
            raise SettingsError("input_source", "no EMG input configured (serve --emg-calibration ...)")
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
        if changes.get("input_source") == "emg":
            loop.select_emg()
        if "input_source" in changes:
            loop.input_source = changes["input_source"]
            loop.release_input(loop.input_source)
        if "input_timeout_s" in changes:
            loop.input_timeout_s = float(changes["input_timeout_s"])
        if new_assist is not None:
            loop.config = replace(loop.config, assist=new_assist)  # later sessions start with it
            s.set_assist(new_assist)
        if "switching" in changes:
            loop.config = replace(loop.config, switching=changes["switching"])  # later sessions too
            s.set_switching(changes["switching"])
        if changes:
            from app.session.session import SessionEvent

            data = public_names({k: v for k, v in changes.items() if k != "assist_params"})
            if new_assist is not None:
                data["assist"] = new_assist.to_dict()
            s.events.append(SessionEvent("settings", loop.clock.now(), s.step_index, "update", data))
        return read_settings(loop)

    return loop.call(swap)

