"""Every setting's range and choices agree across the dataclasses, the API schema, the CLI
and the dashboard: all four derive from one field table (app.core.fields), and this
walks every field of every table and probes each boundary."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from pydantic import ValidationError

from app.cli import main
from app.control.settings import CONTROL_FIELDS, ControlSettings
from app.core.fields import FieldSpec, fmt_number
from app.learning.settings import LEARNER_FIELDS, LearnerSettings
from app.live.emg_calibration import EMG_CALIBRATION_FIELDS, EmgCalibration
from app.live.input_arbiter import INPUT_FIELDS, InputArbiter
from app.live.schemas import EmgCalibrate
from app.live.settings import SETTINGS_FIELDS, SettingsUpdate

ALL = list(SETTINGS_FIELDS)
IDS = [s.name for s in ALL]


def _probes(spec: FieldSpec) -> list[Any]:
    """Values on, just inside and just outside every bound, plus wrong types."""
    if spec.choices is not None:
        return [*spec.choices, "nope", "", spec.choices[0].upper(), 1, None]
    if spec.type is bool:
        return [True, False, 1, 0, "true", None]
    vals: list[Any] = [math.nan, math.inf, -math.inf, "0.5", True, None]
    for b in (spec.lo, spec.hi):
        if b is not None:
            vals += [b, math.nextafter(b, -math.inf), math.nextafter(b, math.inf), b - 0.5, b + 0.5]
    if spec.lo is not None and spec.hi is not None:
        vals.append((spec.lo + spec.hi) / 2)
    return vals


def _dataclass_accepts(spec: FieldSpec, value: Any) -> bool:
    """What the settings object the loop runs on says about ``value``."""
    try:
        if spec.name in CONTROL_FIELDS:
            ControlSettings(**{spec.name: value})
        elif spec.name == "gamma":
            LearnerSettings(gamma=(value,))
        elif spec.name in LEARNER_FIELDS:
            LearnerSettings(**{spec.name: value})
        elif spec.name == "input_source":
            InputArbiter(value, 0.2)
        else:
            InputArbiter("sim", value)
    except ValueError as e:
        assert str(e).startswith(spec.public_name), e  # the message names the field ...
        if value is not None and spec.choices is None and spec.type is not bool and not isinstance(value, (str, bool)) \
                and math.isfinite(value):
            assert spec.range_text() in str(e), e  # ... and, for a number out of range, the range
        return False
    return True


def _api_accepts(spec: FieldSpec, value: Any) -> bool:
    if value is None:
        return False  # null is "may not be null" (apply_settings); the schema allows it as "unset"
    try:
        SettingsUpdate.model_validate({spec.public_name: value})
    except ValidationError:
        return False
    return True


@pytest.mark.parametrize("spec", ALL, ids=IDS)
def test_dataclass_and_api_accept_exactly_the_fields_range(spec: FieldSpec) -> None:
    for v in _probes(spec):
        expected = v is not None and spec.contains(v)
        assert _dataclass_accepts(spec, v) == expected, f"dataclass on {spec.name}={v!r}"
        assert _api_accepts(spec, v) == expected, f"API on {spec.name}={v!r}"


@pytest.mark.parametrize("spec", ALL, ids=IDS)
def test_api_schema_states_the_range(spec: FieldSpec) -> None:
    props = SettingsUpdate.model_json_schema(by_alias=True)["properties"]
    assert spec.public_name in props, f"{spec.public_name} is not in the API schema"
    prop = props[spec.public_name]
    assert spec.range_text() in prop["description"]
    options = [o for o in prop.get("anyOf", [prop]) if o.get("type") != "null"]
    if spec.choices is not None:
        assert options[0]["enum"] == list(spec.choices)
        return
    if spec.type is bool or spec.per_joint:
        return
    (num,) = options
    lo_key = "exclusiveMinimum" if spec.lo_open else "minimum"
    hi_key = "exclusiveMaximum" if spec.hi_open else "maximum"
    assert num.get(lo_key) == spec.lo and num.get(hi_key) == spec.hi, num


def test_every_api_setting_has_a_field() -> None:
    api = set(SettingsUpdate.model_fields)
    # (The assistance's parameters are tabled per strategy: tests/control/test_assist_fields.py.)
    assert api == {s.name for s in ALL} | {"assist", "assist_params", "assist_strategy", "switching"}


def _cli_actions() -> list[tuple[str, argparse.Action]]:
    """(command, action) for every option of ``experiment``, ``replay`` and ``serve``."""
    from app.cli import _experiment_parser, _serve_parser
    from app.experiment.session_commands import add_replay_parsers as _replay_parser

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    for make in (_experiment_parser, _replay_parser, _serve_parser):
        make(sub)
    choices: dict[str, argparse.ArgumentParser] = sub.choices  # type: ignore[assignment]
    return [(cmd, a) for cmd, p in choices.items() for a in p._actions]


def test_cli_options_take_type_choices_and_range_from_the_fields() -> None:
    by_name = {s.name: s for s in ALL}
    seen: set[tuple[str, str]] = set()
    for cmd, action in _cli_actions():
        spec = by_name.get(action.dest)
        if spec is None:
            continue
        seen.add((cmd, spec.name))
        if spec.choices is not None:
            assert list(action.choices or ()) == list(spec.choices), (cmd, action.dest)
        else:
            assert action.type is spec.type, (cmd, action.dest)
            assert spec.range_text() in (action.help or ""), (cmd, action.dest, action.help)
        assert action.default is None or spec.contains(action.default), (cmd, action.dest)
    assert {("experiment", "k"), ("experiment", "gamma"), ("experiment", "rate_hz"), ("replay", "gamma"),
            ("replay", "lambda_"), ("replay", "alpha"), ("serve", "rate_hz"), ("serve", "input_source")} <= seen


@pytest.mark.parametrize("argv, spec", [
    (["experiment", "--k"], CONTROL_FIELDS["k"]), (["experiment", "--gamma"], LEARNER_FIELDS["gamma"]),
    (["experiment", "--rate-hz"], CONTROL_FIELDS["rate_hz"]),
    (["replay", "nothing", "--gamma"], LEARNER_FIELDS["gamma"]),
    (["replay", "nothing", "--lambda"], LEARNER_FIELDS["lambda_"]),
    (["replay", "nothing", "--alpha"], LEARNER_FIELDS["alpha"]),
])
def test_cli_refuses_values_outside_the_range_with_the_fields_message(
        argv: list[str], spec: FieldSpec, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert spec.lo is not None and spec.hi is not None
    for bad in ([spec.lo] if spec.lo_open else []) + ([spec.hi] if spec.hi_open else []) + [spec.hi + 1]:
        out = ["--out", str(tmp_path / "x")] + (["--no-figures"] if argv[0] == "experiment" else [])
        assert main([*argv, repr(float(bad)), *out]) == 2
        err = capsys.readouterr().err
        assert f"{spec.public_name} must be in {spec.range_text()}" in err, err
    assert not (tmp_path / "x").exists()


class _Handle(SimpleNamespace):
    def on_update(self, fn: Any) -> None:
        self.callback = fn

    def on_click(self, fn: Any) -> None:
        self.callback = fn

    def on_submit(self, fn: Any) -> None:
        self.callback = fn

    def __enter__(self) -> _Handle:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


class _FakeGui:
    """Records what the dashboard's controls ask viser for."""

    def __init__(self) -> None:
        self.widgets: dict[str, _Handle] = {}

    def _add(self, kind: str, label: str, **kw: Any) -> _Handle:
        h = _Handle(kind=kind, label=label, value=kw.get("initial_value"), **kw)
        self.widgets[label] = h
        return h

    def add_dropdown(self, label: str, options: Any, **kw: Any) -> _Handle:
        return self._add("dropdown", label, options=tuple(options), **kw)

    def add_slider(self, label: str, **kw: Any) -> _Handle:
        return self._add("slider", label, **kw)

    def add_number(self, label: str, **kw: Any) -> _Handle:
        return self._add("number", label, **kw)

    def add_checkbox(self, label: str, **kw: Any) -> _Handle:
        return self._add("checkbox", label, **kw)

    def add_button_group(self, label: str, options: Any, **kw: Any) -> _Handle:
        return self._add("buttons", label, options=tuple(options), **kw)

    def add_markdown(self, content: str, **kw: Any) -> _Handle:
        return self._add("markdown", f"markdown{len(self.widgets)}", content=content, **kw)

    def add_html(self, content: str, **kw: Any) -> _Handle:
        return self._add("html", f"html{len(self.widgets)}", content=content, **kw)

    def add_text(self, label: str, **kw: Any) -> _Handle:
        return self._add("text", label, **kw)

    def add_form(self, label: str | None, **kw: Any) -> _Handle:
        return self._add("form", f"form{len(self.widgets)}", **kw)

    def add_folder(self, label: str, **kw: Any) -> _Handle:
        return self._add("folder", label, **kw)


def test_dashboard_widgets_offer_exactly_the_fields_values() -> None:
    from app.live.dashboard._controls import Controls
    from app.live.loop import ControlLoop, LoopConfig

    loop = ControlLoop(LoopConfig(task="waypoints"))
    try:
        gui = _FakeGui()
        Controls(gui, loop)  # type: ignore[arg-type]
    finally:
        loop.stop()
    widgets = {"Control mode": CONTROL_FIELDS["mode"], "DPCC gain k": CONTROL_FIELDS["k"],
               "GVF discount γ": LEARNER_FIELDS["gamma"], "Learning": LEARNER_FIELDS["learning"],
               "Input source": INPUT_FIELDS["input_source"]}
    for label, spec in widgets.items():
        w = gui.widgets[label]
        if spec.choices is not None:
            assert w.kind == "dropdown" and w.options == spec.choices, label
        elif spec.type is bool:
            assert w.kind == "checkbox", label
        elif w.kind == "text":  # typed numbers: the hint states the field's range; the value is inside it
            assert spec.range_text() in w.hint, label
            assert spec.contains(float(w.value)), label
            continue
        else:
            assert (w.min, w.max, w.step) == spec.widget_range(), label
            # Every value the widget offers is allowed, and it reaches to within a step of each bound.
            n = round((w.max - w.min) / w.step)
            assert all(spec.contains(w.min + i * w.step) for i in range(n + 1)), label
            assert not spec.contains(w.min - w.step) or w.min - w.step < spec.lo, label  # type: ignore[operator]
            assert not spec.contains(w.max + w.step) or w.max + w.step > spec.hi, label  # type: ignore[operator]
        assert spec.contains(w.value), label


def test_range_text_and_messages_read_as_before() -> None:
    assert fmt_number(1e-6) == "1e-6" and fmt_number(0.0) == "0" and fmt_number(200.0) == "200"
    with pytest.raises(ValueError, match=r"^k must be in \(0, 1\], got 0$"):
        ControlSettings(k=0)
    with pytest.raises(ValueError, match=r"^alpha must be in \[1e-6, 2\], got 0$"):
        LearnerSettings(alpha=0)
    with pytest.raises(ValueError, match=r"^lambda must be in \[0, 1\], got 1.5$"):
        LearnerSettings(lambda_=1.5)
    with pytest.raises(ValueError, match=r"^input_source must be one of \['sim', 'browser', 'api', 'emg'\]"):
        InputArbiter("keyboard", 0.2)


@pytest.mark.parametrize("spec", list(EMG_CALIBRATION_FIELDS), ids=lambda s: s.name)
def test_emg_calibration_request_and_routine_agree(spec: FieldSpec) -> None:
    emg = SimpleNamespace(source=SimpleNamespace(pull=lambda: []))
    base = {"phase": "rest", "seconds": 3.0}
    for v in _probes(spec):
        if v is None:
            continue
        expected = spec.contains(v)
        body = {**base, spec.name: v}
        try:
            EmgCalibration(emg).start(body["phase"], body["seconds"], now_s=0.0)
            routine = True
        except ValueError as e:
            assert str(e).startswith(spec.name), e
            routine = False
        try:
            EmgCalibrate.model_validate(body)
            api = True
        except ValidationError:
            api = False
        assert routine == api == expected, (spec.name, v)


def test_the_sources_a_client_speaks_for_are_input_sources() -> None:
    from typing import get_args

    from app.live.input_arbiter import EXTERNAL_SOURCES, INPUT_SOURCES
    from app.live.schemas import InputUpdate

    assert set(EXTERNAL_SOURCES) == {"browser", "api"} and set(EXTERNAL_SOURCES) < set(INPUT_SOURCES)
    schema = InputUpdate.model_json_schema()["properties"]["source"]
    assert tuple(schema["enum"]) == EXTERNAL_SOURCES
    assert get_args(InputUpdate.model_fields["source"].annotation) == EXTERNAL_SOURCES
