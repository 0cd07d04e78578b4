"""/api/settings: reads, atomic multi-field updates, and every validation rule
(422 naming the field, and nothing changed)."""

from __future__ import annotations

import json
from typing import Any

import pytest


def _patch_raw(client: Any, text: str) -> Any:
    return client.patch("/api/settings", content=text, headers={"content-type": "application/json"})


def _assert_names(r: Any, field: str) -> None:
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert any(d["loc"][:2] == ["body", field] for d in detail), detail
    assert any(d["msg"].startswith(field) for d in detail), detail


def test_get_settings_has_every_field(client: Any) -> None:
    s = client.get("/api/settings").json()
    assert set(s) == {"mode", "k", "gamma", "lambda", "alpha", "learning", "user_speed_rad_s",
                      "hold_after_toggle_s", "deadband", "automation_speed_cap_rad_s", "rate_hz",
                      "input_source", "input_timeout_s", "assist", "assist_strategy", "assist_params",
                      "switching"}
    assert s["mode"] == "tpc" and s["input_source"] == "sim"
    assert (s["assist"], s["assist_strategy"], s["assist_params"]) == ("paper", "paper", {})  # the reproduction
    assert s["switching"] == "fixed"  # the paper's cyclic toggle
    assert s["k"] == pytest.approx(0.025)  # the paper's gain for the waypoint task
    assert s["gamma"] == [0.95, 0.95]  # one per controlled joint


def test_patch_applies_several_fields_at_once(client: Any, loop: Any) -> None:
    body = {"mode": "dpcc", "k": 0.5, "gamma": [0.9, 0.8], "lambda": 0.7, "alpha": 0.1, "learning": False,
            "input_source": "api", "input_timeout_s": 0.5, "deadband": 0.1}
    r = client.patch("/api/settings", json=body)
    assert r.status_code == 200, r.text
    for got in (r.json(), client.get("/api/settings").json()):
        for k, v in body.items():
            assert got[k] == pytest.approx(v), k
    s = loop.session
    assert (s.control.mode, s.control.k, s.learner_settings.lambda_, s.learner_settings.learning) == ("dpcc", 0.5, 0.7, False)
    assert s.learner_settings.gamma == (0.9, 0.8) and loop.input_source == "api"
    # One gamma is broadcast to every GVF.
    assert client.patch("/api/settings", json={"gamma": 0.5}).json()["gamma"] == [0.5, 0.5]


def test_patch_with_nothing_changes_nothing(client: Any) -> None:
    before = client.get("/api/settings").json()
    r = client.patch("/api/settings", json={})
    assert r.status_code == 200 and r.json() == before


BAD_JSON: list[tuple[dict[str, Any], str]] = [
    ({"k": 0}, "k"),
    ({"k": -0.1}, "k"),
    ({"k": 1.5}, "k"),
    ({"k": 1.0000001}, "k"),
    ({"gamma": 1.0}, "gamma"),
    ({"gamma": -0.1}, "gamma"),
    ({"gamma": [0.9, 1.0]}, "gamma"),
    ({"gamma": [0.9, 0.9, 0.9]}, "gamma"),  # the task has two joints
    ({"gamma": []}, "gamma"),
    ({"lambda": 1.1}, "lambda"),
    ({"lambda": -0.1}, "lambda"),
    ({"alpha": 0}, "alpha"),
    ({"alpha": -1}, "alpha"),
    ({"rate_hz": 0.5}, "rate_hz"),
    ({"deadband": 1.0}, "deadband"),
    ({"input_timeout_s": 0}, "input_timeout_s"),
    ({"mode": "auto"}, "mode"),
    ({"mode": 3}, "mode"),
    ({"input_source": "joystick"}, "input_source"),
    ({"speed": 1.0}, "speed"),  # unknown field
    ({"k": "0.5"}, "k"),  # wrong types, no coercion
    ({"k": True}, "k"),
    ({"k": [0.5]}, "k"),
    ({"learning": "yes"}, "learning"),
    ({"learning": 1}, "learning"),
    ({"gamma": "0.9"}, "gamma"),
    ({"k": None}, "k"),
]


@pytest.mark.parametrize("body,field", BAD_JSON, ids=[json.dumps(b) for b, _ in BAD_JSON])
def test_invalid_field_is_refused_and_nothing_changes(client: Any, body: dict[str, Any], field: str) -> None:
    before = client.get("/api/settings").json()
    r = client.patch("/api/settings", json={"alpha": 0.2, **body} if field != "alpha" else body)
    _assert_names(r, field)
    assert client.get("/api/settings").json() == before


BAD_TEXT = [
    ('{"k": NaN}', "k"),
    ('{"alpha": Infinity}', "alpha"),
    ('{"lambda": -Infinity}', "lambda"),
    ('{"gamma": [0.9, NaN]}', "gamma"),
    ('{"k": 0.5, "rate_hz": NaN}', "rate_hz"),
]


@pytest.mark.parametrize("text,field", BAD_TEXT, ids=[t for t, _ in BAD_TEXT])
def test_non_finite_numbers_are_refused(client: Any, text: str, field: str) -> None:
    before = client.get("/api/settings").json()
    _assert_names(_patch_raw(client, text), field)
    assert client.get("/api/settings").json() == before


def test_a_rule_checked_on_the_loop_thread_also_leaves_everything_unchanged(client: Any, loop: Any) -> None:
    # gamma's length is checked against the session (a SettingsError), after k passed.
    before = client.get("/api/settings").json()
    _assert_names(client.patch("/api/settings", json={"k": 0.5, "mode": "dpcc", "gamma": [0.9] * 3}), "gamma")
    assert client.get("/api/settings").json() == before
    assert loop.session.control.k == before["k"]


@pytest.mark.parametrize("text", ["[1, 2]", '"k"', "{", "", "null"])
def test_body_that_is_not_an_object_is_refused(client: Any, text: str) -> None:
    before = client.get("/api/settings").json()
    r = _patch_raw(client, text)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"][0] == "body"
    assert client.get("/api/settings").json() == before


def test_openapi_documents_the_settings_body(client: Any) -> None:
    spec = client.get("/openapi.json").json()
    op = spec["paths"]["/api/settings"]["patch"]
    ref = op["requestBody"]["content"]["application/json"]["schema"]["$ref"]
    assert ref.endswith("/SettingsUpdate")
    props = spec["components"]["schemas"]["SettingsUpdate"]["properties"]
    assert {"k", "gamma", "lambda", "alpha", "mode", "input_source"} <= set(props)
    assert client.get("/docs").status_code == 200
