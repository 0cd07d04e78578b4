"""Task control: layouts, switching (only to built-in names), start/stop/reset, circuits."""

from __future__ import annotations

from typing import Any

import pytest

from app.tasks import CircuitResult, available_layouts


def _circuit(i: int, phase: str, toggles: int, time_s: float, contacts: int = 0) -> CircuitResult:
    return CircuitResult(index=i, phase=phase, toggles=toggles, time_s=time_s, contacts=contacts,
                         t_start_s=0.0, t_end_s=time_s)


def test_list_layouts(client: Any) -> None:
    r = client.get("/api/tasks").json()
    assert r["layouts"] == available_layouts() and r["current"] == "waypoints"
    assert {"waypoints", "maze"} <= set(r["layouts"])


def test_get_task_gives_layout_and_progress(client: Any) -> None:
    t = client.get("/api/task").json()
    assert t["name"] == "waypoints" and t["kind"] == "waypoints" and t["joints"] == ["shoulder", "elbow"]
    assert t["running"] is True and t["mode"] == "tpc"
    assert set(t["layout"]["waypoints"]) == {"1", "2", "3"}
    assert "circuit" in t["progress"] and "target" in t["progress"]


def test_switch_task(client: Any, loop: Any, run_until: Any) -> None:
    client.patch("/api/settings", json={"mode": "dpcc"})
    r = client.put("/api/task", json={"name": "maze"})
    assert r.status_code == 200, r.text
    assert r.json()["name"] == "maze" and r.json()["kind"] == "maze"
    assert r.json()["mode"] == "tpc"  # a new session starts with training
    assert client.get("/api/task").json()["name"] == "maze"
    run_until(lambda: client.get("/api/state").json()["task"]["name"] == "maze")
    assert client.get("/api/tasks").json()["current"] == "maze"
    assert client.get("/api/settings").json()["k"] == pytest.approx(0.1)  # the paper's maze gain


@pytest.mark.parametrize("name", ["nope", "/etc/passwd", "../tasks/layouts/maze.json",
                                  "app/tasks/layouts/maze.json", ""])
def test_unknown_task_is_refused_and_nothing_changes(client: Any, loop: Any, name: str) -> None:
    session = loop.session
    r = client.put("/api/task", json={"name": name})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "name"]
    assert loop.session is session and client.get("/api/task").json()["name"] == "waypoints"


@pytest.mark.parametrize("body", [{}, {"name": 3}, {"name": "maze", "x": 1}])
def test_malformed_task_body_is_refused(client: Any, body: dict[str, Any]) -> None:
    assert client.put("/api/task", json=body).status_code == 422
    assert client.get("/api/task").json()["name"] == "waypoints"


def test_stop_and_start(client: Any, step: Any, run_until: Any) -> None:
    r = client.post("/api/task/stop")
    assert r.status_code == 200 and r.json() == {"running": False}
    run_until(lambda: client.get("/api/state").json()["running"] is False)
    # Stopped: the simulated user's input is ignored, the arm holds.
    s1 = client.get("/api/state").json()
    step(5)
    s2 = client.get("/api/state").json()
    assert s2["step"] == s1["step"] + 5
    assert s2["angles_rad"] == pytest.approx(s1["angles_rad"], abs=1e-9) and s2["signal"] == 0.0
    assert client.get("/api/task").json()["running"] is False
    assert client.post("/api/task/start").json() == {"running": True}
    run_until(lambda: client.get("/api/state").json()["running"] is True)


def test_circuits_and_reset(client: Any, loop: Any) -> None:
    done = [_circuit(0, "tpc", 2, 30.0), _circuit(1, "tpc", 4, 20.0, 1), _circuit(2, "dpcc", 1, 10.0)]
    loop.call(lambda: loop.session.task.circuits.extend(done))
    c = client.get("/api/circuits").json()
    assert [x["toggles"] for x in c["circuits"]] == [2, 4, 1]
    tpc, dpcc = c["phases"]["tpc"], c["phases"]["dpcc"]
    assert tpc["circuits"] == 2 and tpc["toggles"] == {"mean": 3.0, "std": pytest.approx(2 ** 0.5), "min": 2}
    assert tpc["time_s"]["mean"] == 25.0 and tpc["time_s"]["min"] == 20.0 and tpc["contacts"]["mean"] == 0.5
    assert dpcc["circuits"] == 1 and dpcc["toggles"]["std"] == 0.0
    assert client.get("/api/metrics").json()["circuits"]["count"] == 3

    r = client.post("/api/task/reset")
    assert r.status_code == 200 and r.json()["name"] == "waypoints"
    c = client.get("/api/circuits").json()
    assert c["circuits"] == [] and c["phases"]["tpc"]["circuits"] == 0
