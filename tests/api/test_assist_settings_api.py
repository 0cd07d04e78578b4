"""The assistance through /api/settings: choosing a strategy and its parameters, every
refusal (422 naming the field, nothing changed, not even the request's other fields),
the change landing at the next step and in the recording, and /api/settings/assists."""

from __future__ import annotations

import json
from typing import Any

import pytest

from app.control.assist import ASSISTS, assist_names, select_assist
from app.control.assist.base import param_table


def _assert_names(r: Any, *loc: str) -> None:
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert any(d["loc"][: 1 + len(loc)] == ["body", *loc] for d in detail), detail
    assert any(d["msg"].startswith(".".join(loc)) for d in detail), detail


def _settings_events(loop: Any) -> list[dict[str, Any]]:
    return [e.data for e in loop.session.events if e.kind == "settings"]


def test_get_reports_the_assistance_and_its_parameters(client: Any) -> None:
    from app.control.assist.registry import ALIASES

    strategy = ALIASES["recommended"][0]
    s = client.patch("/api/settings", json={"assist": "recommended"}).json()
    assert s["assist"] == "recommended" and s["assist_strategy"] == strategy
    names = [r["name"] for r in param_table(ASSISTS[strategy].params_type)]
    assert list(s["assist_params"]) == names
    assert s["assist_params"] == select_assist("recommended").params.to_dict()
    assert client.get("/api/settings").json() == s
    s = client.patch("/api/settings", json={"assist": "confidence", "assist_params": {"sd_horizon_steps": 120}}).json()
    assert s["assist_params"]["sd_horizon_steps"] == 120.0 and s["assist_strategy"] == "confidence"
    assert client.get("/api/settings").json() == s


def test_a_good_change_takes_effect_at_the_next_step(client: Any, loop: Any, step: Any) -> None:
    step(3)
    before = loop.session.step_index
    r = client.patch("/api/settings", json={"assist": "confidence", "assist_params": {"gain": 2.5}, "k": 0.05})
    assert r.status_code == 200, r.text
    sel = loop.session.assist.selection
    assert (sel.name, sel.params.gain, loop.session.control.k) == ("confidence", 2.5, 0.05)
    # Applied between two steps: no step ran for it; the next step runs the strategy (paper's
    # own fast step leaves no output, every other strategy's step does) and its snapshot shows it.
    assert loop.session.step_index == before and loop.session.assist.output is None
    step(1)
    assert loop.session.step_index == before + 1 and loop.session.assist.output is not None
    snap = client.get("/api/state").json()
    assert snap["assist"]["name"] == "confidence" and snap["assist"]["params"]["gain"] == 2.5
    # The settings event names the whole selection (a report reads the recording alone).
    assert _settings_events(loop)[-1] == {"k": 0.05, "assist": {"name": "confidence", "strategy": "confidence",
                                                                  "params": sel.params.to_dict()}}


def test_the_body_get_returns_can_be_sent_back(client: Any, loop: Any) -> None:
    saved = client.patch("/api/settings", json={"assist": "recommended", "assist_params": {"gain": 2.0},
                                                "k": 0.2}).json()
    client.patch("/api/settings", json={"assist": "none", "k": 0.3})
    r = client.patch("/api/settings", json=saved)  # restore everything, assist_strategy included
    assert r.status_code == 200, r.text
    assert r.json() == saved and loop.session.assist.selection == select_assist("recommended", {"gain": 2.0})


def test_a_parameter_alone_applies_to_the_current_strategy(client: Any, loop: Any) -> None:
    client.patch("/api/settings", json={"assist": "blend", "assist_params": {"threshold": 0.2}})
    s = client.patch("/api/settings", json={"assist_params": {"gain": 3.0}}).json()
    assert s["assist"] == "blend"
    assert s["assist_params"]["gain"] == 3.0 and s["assist_params"]["threshold"] == 0.2  # the others kept
    # Choosing a strategy again starts from its defaults.
    s = client.patch("/api/settings", json={"assist": "blend"}).json()
    assert s["assist_params"]["gain"] == 1.0 and s["assist_params"]["threshold"] == 0.0


BAD: list[tuple[dict[str, Any], tuple[str, ...]]] = [
    ({"assist": "bogus"}, ("assist",)),
    ({"assist": "Paper"}, ("assist",)),
    ({"assist": 3}, ("assist",)),
    ({"assist": None}, ("assist",)),
    ({"assist": "confidence", "assist_params": {"nope": 1.0}}, ("assist_params", "nope")),
    ({"assist": "confidence", "assist_params": {"gain": 4.5}}, ("assist_params", "gain")),
    ({"assist": "confidence", "assist_params": {"gain": -0.1}}, ("assist_params", "gain")),
    ({"assist": "confidence", "assist_params": {"threshold": 0.96}}, ("assist_params", "threshold")),
    ({"assist": "confidence", "assist_params": {"gain": "1"}}, ("assist_params", "gain")),
    ({"assist": "confidence", "assist_params": {"gain": True}}, ("assist_params", "gain")),
    ({"assist": "confidence", "assist_params": {"gain": [1.0]}}, ("assist_params", "gain")),
    ({"assist": "confidence", "assist_params": [1.0]}, ("assist_params",)),
    ({"assist": "confidence", "assist_params": None}, ("assist_params",)),
    ({"assist": "paper", "assist_params": {"gain": 1.0}}, ("assist_params", "gain")),  # paper has none
    ({"assist": "bogus", "assist_params": {"gain": 1.0}}, ("assist",)),
    ({"assist_params": {"gain": 1.0}}, ("assist_params", "gain")),  # the current strategy (paper) has none
    ({"assist": "multiscale", "assist_params": {"h_min_steps": 0.5}}, ("assist_params", "h_min_steps")),
    ({"assist": "recommended", "assist_strategy": "blend"}, ("assist_strategy",)),  # read-only, must agree
    ({"assist_strategy": "confidence"}, ("assist_strategy",)),  # the current one is paper
]


@pytest.mark.parametrize("body,loc", BAD, ids=[json.dumps(b) for b, _ in BAD])
def test_a_bad_assistance_is_refused_and_nothing_changes(client: Any, loop: Any, body: dict[str, Any],
                                                         loc: tuple[str, ...]) -> None:
    before = client.get("/api/settings").json()
    events = len(_settings_events(loop))
    # With good fields beside it: those must not change either.
    r = client.patch("/api/settings", json={"k": 0.5, "mode": "dpcc", "lambda": 0.5, **body})
    _assert_names(r, *loc)
    assert client.get("/api/settings").json() == before
    assert loop.session.control.k == before["k"] and loop.session.assist.selection.name == before["assist"]
    assert len(_settings_events(loop)) == events


def test_a_bad_parameter_of_the_current_strategy_changes_nothing(client: Any, loop: Any) -> None:
    client.patch("/api/settings", json={"assist": "confidence", "assist_params": {"gain": 2.0}})
    before = client.get("/api/settings").json()
    for body, loc in [({"assist_params": {"gain": 9.0}, "k": 0.5}, ("assist_params", "gain")),
                      ({"assist_params": {"gain": 1.5, "nope": 1.0}}, ("assist_params", "nope")),
                      ({"assist_params": {"gain": 1.5, "threshold": 1.0}}, ("assist_params", "threshold"))]:
        _assert_names(client.patch("/api/settings", json=body), *loc)
        assert client.get("/api/settings").json() == before


@pytest.mark.parametrize("text", ['{"assist": "confidence", "assist_params": {"gain": NaN}}',
                                  '{"assist_params": {"gain": Infinity}, "k": 0.5}',
                                  '{"assist": "blend", "assist_params": {"threshold": -Infinity}}'])
def test_non_finite_parameters_are_refused(client: Any, text: str) -> None:
    before = client.get("/api/settings").json()
    r = client.patch("/api/settings", content=text, headers={"content-type": "application/json"})
    _assert_names(r, "assist_params")
    assert client.get("/api/settings").json() == before


def test_the_catalogue_lists_every_name_with_its_parameter_ranges(client: Any) -> None:
    cat = client.get("/api/settings/assists").json()["assists"]
    assert list(cat) == assist_names()
    for name, entry in cat.items():
        rows = param_table(ASSISTS[entry["strategy"]].params_type)
        assert list(entry["params"]) == [r["name"] for r in rows], name
        for r in rows:
            p = entry["params"][r["name"]]
            assert (p["lo"], p["hi"]) == (r["lo"], r["hi"]) and p["lo"] <= p["default"] <= p["hi"]
    from app.control.assist.registry import ALIASES

    assert cat["recommended"]["strategy"] == ALIASES["recommended"][0]
    # A value the catalogue offers is one the API takes.
    p = cat["multiscale"]["params"]["h_max_steps"]
    r = client.patch("/api/settings", json={"assist": "multiscale", "assist_params": {"h_max_steps": p["hi"]}})
    assert r.status_code == 200, r.text


def test_openapi_documents_the_assistance(client: Any) -> None:
    props = client.get("/openapi.json").json()["components"]["schemas"]["SettingsUpdate"]["properties"]
    assert props["assist"]["enum"] == assist_names()
    doc = props["assist_params"]["description"]
    assert "confidence: sd_scale_rad [0, 1]" in doc and "paper: none" in doc


def test_the_switching_strategy_is_a_setting(client: Any, loop: Any) -> None:
    """``switching`` changes the running session's and later sessions' strategy; a bad name
    is a 422 naming the field, with nothing else of the request changed."""
    before = client.get("/api/settings").json()
    assert before["switching"] == "fixed"
    r = client.patch("/api/settings", json={"switching": "nope", "k": 0.5})
    _assert_names(r, "switching")
    assert client.get("/api/settings").json() == before
    r = client.patch("/api/settings", json={"switching": "adaptive"})
    assert r.status_code == 200, r.text
    assert r.json()["switching"] == "adaptive" and loop.session.switching.name == "adaptive"
    assert loop.config.switching == "adaptive"
    assert _settings_events(loop)[-1] == {"switching": "adaptive"}
