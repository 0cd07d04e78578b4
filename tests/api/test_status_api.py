"""Health, state, the state stream, history, metrics, fault reset, recording
downloads, static files and the request size limit."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterator

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from app.live.api import create_app
from app.live.loop import ControlLoop, LoopConfig


def test_health(client: Any, loop: Any, step: Any) -> None:
    h = client.get("/api/health").json()
    assert set(h) == {"status", "step", "t_s", "fault", "viser_port", "rate_hz"}
    assert h["status"] == "ok" and h["fault"] is None and h["viser_port"] is None and h["rate_hz"] == 30.0
    step(2)
    h2 = client.get("/api/health").json()
    assert h2["step"] == h["step"] + 2 and h2["t_s"] == pytest.approx(h["t_s"] + 1 / 30)


def test_health_reports_the_dashboard_port(loop: Any, tmp_path: Path) -> None:
    with TestClient(create_app(loop, viser_port=8123, checkpoint_dir=tmp_path)) as c:
        assert c.get("/api/health").json()["viser_port"] == 8123


def test_state_is_the_full_snapshot(client: Any, loop: Any) -> None:
    s = client.get("/api/state").json()
    for key in ("angles_rad", "prediction_rad", "attended", "attended_index", "mode", "task", "timing",
                "td_error", "td_error_rms", "learner", "control", "input_source", "recording", "step"):
        assert key in s, key
    assert s["task_joints"] == ["shoulder", "elbow"] and len(s["angles_rad"]) == 2
    assert s["attended"] == s["task_joints"][s["attended_index"]]
    assert s["task"]["name"] == "waypoints" and "circuit" in s["task"]
    assert {"period_mean_ms", "lateness_p99_ms", "overruns", "step_cost_mean_ms"} <= set(s["timing"])


def test_state_stream_sends_snapshots_with_increasing_steps(client: Any, step: Any) -> None:
    steps = []
    with client.websocket_connect("/api/ws/state?hz=30") as ws:
        for _ in range(5):
            steps.append(json.loads(ws.receive_text())["step"])
            step(2)
    # The stream paces itself in real time, the loop moves only when stepped: each message
    # shows the latest snapshot, so steps never go back and do move on.
    assert steps == sorted(steps) and steps[-1] > steps[0]


@pytest.mark.parametrize("hz", ["0", "31", "fast"])
def test_state_stream_refuses_a_bad_rate(client: Any, hz: str) -> None:
    with pytest.raises(WebSocketDisconnect):
        with client.websocket_connect(f"/api/ws/state?hz={hz}") as ws:
            ws.receive_text()


def test_history_gives_equal_length_per_step_arrays(client: Any, step: Any) -> None:
    step(10)
    assert client.get("/api/history?seconds=1").json()["steps"] == 10
    step(40)
    h = client.get("/api/history?seconds=1").json()
    n = h["steps"]
    assert n == 30  # one second at 30 Hz
    assert h["joints"] == ["shoulder", "elbow"]
    for key in ("t_s", "signal", "attended", "toggle", "dpcc_engaged"):
        assert len(h[key]) == n, key
    for key in ("angles_rad", "prediction_rad", "td_error"):
        assert set(h[key]) == {"shoulder", "elbow"} and all(len(v) == n for v in h[key].values())
    assert h["t_s"] == sorted(h["t_s"])


@pytest.mark.parametrize("seconds", ["0", "-1", "nan", "x"])
def test_history_refuses_bad_seconds(client: Any, seconds: str) -> None:
    r = client.get(f"/api/history?seconds={seconds}")
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "seconds"]


def test_metrics(client: Any, loop: Any, step: Any) -> None:
    step(10)
    assert loop.recorder.flush()
    m = client.get("/api/metrics").json()
    t = m["timing"]
    # On the simulated clock the ticks are exactly on the 30 Hz grid.
    assert t["ticks"] == 10 and t["rate_hz"] == 30.0 and t["window"] == 9
    assert t["period_mean_ms"] == pytest.approx(1000 / 30) and t["lateness_p99_ms"] == 0.0 and t["overruns"] == 0
    assert {"lateness_p99_ms", "overruns", "step_cost_mean_ms", "step_cost_p99_ms"} <= set(t)
    assert m["circuits"]["count"] == 0
    assert set(m["circuits"]["phases"]) == {"tpc", "dpcc"}
    assert set(m["circuits"]["phases"]["tpc"]) == {"circuits", "toggles", "time_s", "contacts"}
    lr = m["learner"]
    assert lr["joints"] == ["shoulder", "elbow"] and len(lr["td_error_rms"]) == 2
    assert len(lr["weight_norm"]) == 2 and all(w > 0 and math.isfinite(w) for w in lr["weight_norm"])
    assert lr["settings"]["alpha"] == 0.3
    assert m["recording"]["enabled"] and m["recording"]["rows"] == 10 and m["recording"]["dropped"] == 0
    p = m["process"]
    assert p["rss_bytes"] > 10 * 2**20 and p["max_rss_bytes"] >= p["rss_bytes"] // 2
    assert p["cpu_time_s"] > 0 and p["threads"] >= 2 and p["uptime_s"] >= 0


def test_fault_reset_clears_a_latched_fault(client: Any, loop: Any, step: Any) -> None:
    loop.call(lambda: setattr(loop.session, "fault", "injected by test"))
    step(1)
    assert client.get("/api/health").json()["fault"] == "injected by test"
    step(3)
    assert client.get("/api/health").json()["fault"] == "injected by test"  # latched
    r = client.post("/api/fault/reset")
    assert r.status_code == 200 and r.json() == {"fault": None}
    step(1)
    assert client.get("/api/state").json()["fault"] is None


def test_recording_status_and_downloads(client: Any, loop: Any, step: Any) -> None:
    client.patch("/api/settings", json={"k": 0.05})  # an event for events.jsonl
    step(5)
    assert loop.recorder.flush()  # the writer thread has written what the 5 ticks queued
    rec = client.get("/api/recording").json()
    assert rec["enabled"] and Path(rec["folder"]).is_dir() and rec["rows"] == 5 and rec["dropped"] == 0
    r = client.get("/api/recording/steps.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert "attachment" in r.headers["content-disposition"]
    assert int(r.headers["content-length"]) == len(r.content)
    lines = r.text.splitlines()
    assert lines[0].startswith("step,t_s,phase,circuit,attended,signal")
    assert "shoulder_angle_rad" in lines[0]
    assert len(lines) == 6 and r.text.endswith("\n")  # the header and the 5 steps, complete lines only
    assert all(len(ln.split(",")) == len(lines[0].split(",")) for ln in lines[1:])

    ev = client.get("/api/recording/events.jsonl")
    assert ev.status_code == 200
    events = [json.loads(ln) for ln in ev.text.splitlines()]
    assert any(e["kind"] == "settings" and e["data"].get("k") == 0.05 for e in events)


@pytest.fixture
def unrecorded_client(tmp_path: Path) -> Iterator[TestClient]:
    lp = ControlLoop(LoopConfig(task="waypoints", record_dir=None))  # not started: reads only
    with TestClient(create_app(lp, checkpoint_dir=tmp_path)) as c:
        yield c
    lp.stop()


def test_recording_downloads_are_404_when_not_recording(unrecorded_client: TestClient) -> None:
    assert unrecorded_client.get("/api/recording").json() == {"enabled": False, "folder": None, "rows": 0,
                                                              "dropped": 0}
    for name in ("steps.csv", "events.jsonl"):
        r = unrecorded_client.get(f"/api/recording/{name}")
        assert r.status_code == 404 and "not being recorded" in r.json()["detail"]


def test_static_page_and_root_redirect(loop: Any, tmp_path: Path) -> None:
    static = tmp_path / "static"
    static.mkdir()
    (static / "index.html").write_text("<!doctype html><title>input</title>")
    with TestClient(create_app(loop, static_dir=static, checkpoint_dir=tmp_path)) as c:
        r = c.get("/", follow_redirects=False)
        assert r.status_code in (302, 307) and r.headers["location"] == "/static/index.html"
        page = c.get("/")
        assert page.status_code == 200 and "<title>input</title>" in page.text


def test_no_static_mount_without_the_folder(loop: Any, tmp_path: Path) -> None:
    with TestClient(create_app(loop, static_dir=tmp_path / "missing", checkpoint_dir=tmp_path)) as c:
        assert c.get("/static/index.html").status_code == 404


def test_huge_body_is_refused_with_413_and_changes_nothing(client: Any) -> None:
    before = client.get("/api/settings").json()
    big = '{"k": 0.5, "pad": "' + "x" * (70 * 1024) + '"}'
    r = client.patch("/api/settings", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413
    r = client.post("/api/input", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413

    def chunks() -> Iterator[bytes]:  # no Content-Length: the streamed size counts
        yield b'{"k": 0.5, "pad": "'
        for _ in range(80):
            yield b"x" * 1024
        yield b'"}'

    r = client.patch("/api/settings", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert client.get("/api/settings").json() == before
    # Just under the limit is fine (and then refused only for its unknown field).
    ok = '{"k": 0.5, "pad": "' + "x" * (60 * 1024) + '"}'
    r = client.patch("/api/settings", content=ok, headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "pad"]
