"""The strategies' parameters as field specs agree with select_assist (the one validation
path) on every parameter of every strategy, are read from the strategies' tables each
time (a parameter or strategy added later appears), and name the refused field."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import pytest

from app.control.assist import ASSISTS, assist_names, select_assist
from app.control.assist.base import AssistParams, Strategy, param, param_table
from app.control.assist.fields import assist_catalogue, assist_fields, culprit, strategy_of, widget_step
from app.control.assist.none import NONE

CASES = [(name, spec) for name in assist_names() for spec in assist_fields(name)]


def _probes(lo: float, hi: float) -> list[Any]:
    return [lo, hi, (lo + hi) / 2, math.nextafter(lo, -math.inf), math.nextafter(hi, math.inf), lo - 1, hi + 1,
            math.nan, math.inf, True, "0.5"]


@pytest.mark.parametrize("name,spec", CASES, ids=[f"{n}.{s.name}" for n, s in CASES])
def test_field_specs_agree_with_select_assist(name: str, spec: Any) -> None:
    assert spec.name in {r["name"] for r in param_table(ASSISTS[strategy_of(name)].params_type)}
    assert spec.lo is not None and spec.hi is not None
    for v in _probes(spec.lo, spec.hi):
        try:
            select_assist(name, {spec.name: v})
            accepted = True
        except ValueError as e:
            accepted = False
            assert spec.name in str(e)  # the message names the parameter
            assert culprit(name, {spec.name: v}) == f"assist_params.{spec.name}"
        assert accepted == spec.contains(v), (name, spec.name, v)
    lo, hi, step = spec.widget_range()  # every slider value is allowed, the default is on the grid
    assert spec.contains(lo) and spec.contains(hi) and 0 < step <= (hi - lo)
    default = assist_catalogue()[name]["params"][spec.name]["default"]
    assert abs(round((default - lo) / step) * step + lo - default) < 1e-9 * max(1.0, abs(default))


def test_widget_step_resolves_the_default() -> None:
    assert widget_step(0.0, 1.0, 0.03) == 0.001
    assert widget_step(0.0, 1e6, 30.0) == 1.0  # not 1000: the default would be off the grid
    assert widget_step(0.0, 1000.0, 0.0) == 1.0
    assert widget_step(0.0, 4.0, 1.0) == 0.001


def test_culprit_names_the_field() -> None:
    assert culprit("bogus", {"gain": 1.0}) == "assist"
    assert culprit("confidence", {"gain": 1.0, "nope": 2.0}) == "assist_params.nope"
    assert culprit("confidence", {"gain": 9.0}) == "assist_params.gain"
    assert culprit("paper", {"gain": 1.0}) == "assist_params.gain"
    with pytest.raises(ValueError, match="unknown assist 'bogus'"):
        strategy_of("bogus")


@dataclass(frozen=True)
class _NewParams(AssistParams):
    reach_rad: float = param(0.2, 0.0, 0.5, "a parameter added after this module was written")


def test_a_strategy_added_later_is_read_from_its_own_table(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(ASSISTS, "newer", Strategy("newer", "added later", _NewParams, NONE.step,
                                                   needs_signals=False))
    assert assist_fields("newer").names == ("reach_rad",)
    assert assist_fields("newer")["reach_rad"].range_text() == "[0, 0.5]"
    entry = assist_catalogue()["newer"]
    assert entry["params"]["reach_rad"]["default"] == 0.2 and entry["summary"] == "added later"


def test_an_alias_starts_from_its_overrides(monkeypatch: pytest.MonkeyPatch) -> None:
    from app.control.assist.registry import ALIASES

    strategy, over = ALIASES["recommended"]
    cat = assist_catalogue()
    assert cat["recommended"]["strategy"] == strategy
    for name, value in over.items():
        assert cat["recommended"]["params"][name]["default"] == value
    # An alias with an override (the earlier recommended): the catalogue shows the alias's value.
    monkeypatch.setitem(ALIASES, "gated", ("confidence", {"sd_horizon_steps": 120.0}))
    cat = assist_catalogue()
    assert cat["gated"]["strategy"] == "confidence"
    assert cat["gated"]["params"]["sd_horizon_steps"]["default"] == 120.0
    assert cat["confidence"]["params"]["sd_horizon_steps"]["default"] == 0.0
