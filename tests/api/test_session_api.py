"""A clinician's session through the API: start a protocol (training, then assisted),
its progress, pause/resume/stop, the "what to do now" line, bad input refused, the report."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import pytest

START = {"participant": "P01", "session": "visit-1", "task": "waypoints", "train_circuits": 1,
         "assisted_circuits": 1}


def test_a_short_protocol_runs_training_then_assisted_then_stops(client: Any, loop: Any, run_until: Any,
                                                                 tmp_path: Path) -> None:
    r = client.post("/api/session", json=START)
    assert r.status_code == 200, r.text
    plan = r.json()["plan"]
    assert plan["state"] == "running" and plan["phase"] == "training"
    assert plan["progress"] == "training: circuit 1 of 1"
    folder = Path(plan["folder"])
    assert folder.parent == tmp_path / "rec" / "P01" and folder.name.startswith("visit-1-")
    assert client.get("/api/settings").json()["mode"] == "tpc"
    assert client.post("/api/session", json=START).status_code == 409  # one at a time
    run_until(lambda: loop.plan.circuits_done >= 1, max_s=120.0)
    s = client.get("/api/session").json()
    assert s["plan"]["phase"] == "assisted" and s["plan"]["progress"] == "assisted: circuit 1 of 1"
    assert client.get("/api/settings").json()["mode"] == "dpcc"
    client.patch("/api/settings", json={"k": 0.05})
    run_until(lambda: loop.plan.state == "done", max_s=120.0)
    s = client.get("/api/session").json()
    assert s["plan"]["progress"].startswith("finished: 2 circuits")
    assert s["next_step"].startswith("Session finished")
    assert client.get("/api/task").json()["running"] is False  # the arm holds
    # Each circuit names the settings it ran with.
    circuits = loop.snapshot.circuits
    assert [(c["phase"], c["mode"]) for c in circuits] == [("tpc", "tpc"), ("dpcc", "dpcc")]
    assert circuits[0]["k"] == pytest.approx(0.025) and circuits[1]["k"] == pytest.approx(0.05)
    api = client.get("/api/circuits").json()["circuits"]
    assert [(c["mode"], c["k"]) for c in api] == [("tpc", pytest.approx(0.025)), ("dpcc", pytest.approx(0.05))]
    assert (folder / "steps.csv").is_file()


def test_pause_resume_stop(client: Any, loop: Any, step: Any) -> None:
    assert client.post("/api/session/pause").status_code == 409  # nothing under way
    client.post("/api/session", json=START)
    r = client.post("/api/session/pause").json()
    assert r["plan"]["state"] == "paused" and loop.running is False
    assert r["next_step"].startswith("Paused")
    step(3)
    r = client.post("/api/session/resume").json()
    assert r["plan"]["state"] == "running" and loop.running is True
    r = client.post("/api/session/stop").json()
    assert r["plan"]["state"] == "stopped" and loop.running is False
    assert client.post("/api/session", json=START).status_code == 200  # a new one may start


@pytest.mark.parametrize("change", [
    {"participant": "../etc"}, {"participant": ""}, {"session": "a/b"}, {"session": ".hidden"},
    {"task": "/etc/passwd"}, {"train_circuits": -1}, {"assisted_circuits": 501},
    {"train_circuits": 0, "assisted_circuits": 0}, {"train_circuits": 1.5}, {"extra": 1},
])
def test_bad_sessions_are_refused_and_change_nothing(client: Any, loop: Any, change: dict[str, Any]) -> None:
    session = loop.session
    r = client.post("/api/session", json={**START, **change})
    assert r.status_code == 422, r.text
    assert loop.plan is None and loop.session is session


def test_next_step_follows_the_task_not_the_predictions(client: Any, loop: Any, step: Any) -> None:
    client.post("/api/session", json=START)
    step(2)
    line = client.get("/api/session").json()["next_step"]
    # At the start pose: the start waypoint is reached, so hold; or a joint to move.
    assert line.startswith(("Hold still at", "Move the", "Switch to the")), line
    client.post("/api/fault/inject", json={"fault": "nan"})
    step(3)
    assert "Reset fault" in client.get("/api/session").json()["next_step"]


def test_report_without_a_report_yet_is_404(client: Any) -> None:
    assert client.get("/api/session/report/index.html").status_code == 404
    assert client.get("/api/session").json()["report"] is None


@pytest.mark.skipif(importlib.util.find_spec("app.experiment.report") is None,
                    reason="app.experiment.report (report14) is not merged yet: complete at merge")
def test_report_is_written_and_served(client: Any, loop: Any, run_until: Any) -> None:
    client.post("/api/session", json=START)
    run_until(lambda: loop.plan.state == "done", max_s=120.0)
    r = client.post("/api/session/report")
    assert r.status_code == 200, r.text
    assert client.get("/api/session").json()["report"] == r.json()["url"]
    page = client.get(r.json()["url"])
    assert page.status_code == 200 and "<html" in page.text.lower()
    assert client.get("/api/session/report/..%2Fsteps.csv").status_code == 404


def test_report_unavailable_is_a_clear_409(client: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "app.experiment.report", None)  # import fails
    r = client.post("/api/session/report")
    assert r.status_code == 409 and "report not available" in r.json()["detail"]


def test_favicon(client: Any) -> None:
    r = client.get("/favicon.ico")
    assert r.status_code == 200 and r.headers["content-type"].startswith("image/svg")
