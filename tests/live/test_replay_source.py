"""Replay of a recorded session: the snapshots the loop published come back from the
recording; seek, play, pause and speed on a simulated clock; the read-only API."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.core.clock import SimClock
from app.live.loop import ControlLoop, LoopConfig
from app.live.publisher import Snapshot
from app.live.replay_api import READ_ONLY_MESSAGE, create_replay_app
from app.live.replay_source import ReplaySource
from app.live.settings import apply_settings


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Snapshot]]:
    """A live waypoint session of 3 circuits (DPCC after 1, k changed in the third) and
    every snapshot the loop published for it."""
    base = tmp_path_factory.mktemp("sessions")
    clock = SimClock()
    loop = ControlLoop(LoopConfig(task="waypoints", record_dir=base, auto_dpcc_after=1, seed=2),
                       clock=clock, sleep=clock.advance)
    snaps: list[Snapshot] = []
    changed = False
    try:
        while len(loop.session.task.circuits) < 3:
            loop.tick()
            snaps.append(loop.snapshot)
            clock.advance(1 / 30)
            if not changed and len(loop.session.task.circuits) == 2:
                apply_settings(loop, {"k": 0.05})
                changed = True
            assert clock.now() < 600
        assert loop.recorder is not None
        folder = loop.recorder.folder
    finally:
        loop.stop(checkpoint=False)
    return folder, snaps


def _at(src: ReplaySource, i: int) -> Snapshot:
    src.seek(float(src.t_s[i] - src.t_s[0]))
    assert src.index == i
    return src.snapshot


def test_replayed_snapshots_match_what_the_loop_published(recorded: tuple[Path, list[Snapshot]]) -> None:
    folder, live = recorded
    src = ReplaySource(folder, clock=SimClock())
    assert src.n_steps == len(live)
    for i in list(range(0, len(live), 23)) + [len(live) - 1]:
        got, want = _at(src, i), live[i]
        assert got.step == want.step and got.t_s == pytest.approx(want.t_s, abs=1e-4)
        np.testing.assert_allclose(got.angles_rad, want.angles_rad, atol=1e-6)
        np.testing.assert_allclose(got.angles_all_rad, want.angles_all_rad, atol=1e-6)
        np.testing.assert_allclose(got.prediction_rad, want.prediction_rad, atol=1e-6)
        np.testing.assert_allclose(got.command_rad_s, want.command_rad_s, atol=1e-6)
        assert (got.mode, got.attended, got.attended_index, got.dpcc_engaged, got.fault) == \
            (want.mode, want.attended, want.attended_index, want.dpcc_engaged, want.fault)
        assert got.signal == pytest.approx(want.signal, abs=1e-4)
        assert got.joints == want.joints and got.task_joints == want.task_joints
        # The task's progress is rebuilt from the recorded angles and toggles, as the session ran it.
        assert got.task == want.task, i
        assert [c["index"] for c in got.circuits] == [c["index"] for c in want.circuits]
        assert got.control["k"] == want.control["k"] and got.control["mode"] == want.control["mode"]
        assert list(got.learner["gamma"]) == list(want.learner["gamma"])


def test_seek_clamps_and_going_back_rebuilds_the_task(recorded: tuple[Path, list[Snapshot]]) -> None:
    folder, live = recorded
    src = ReplaySource(folder, clock=SimClock())
    end = len(live) - 1
    src.seek(1e9)
    assert src.index == end and src.snapshot.task == live[end].task
    src.seek(-5.0)
    assert src.index == 0 and src.snapshot.task == live[0].task
    mid = len(live) // 2
    src.seek(float(src.t_s[mid] - src.t_s[0]))
    assert src.snapshot.task == live[mid].task and len(src.snapshot.circuits) == len(live[mid].circuits)


def test_play_pause_and_speed_follow_the_clock(recorded: tuple[Path, list[Snapshot]]) -> None:
    folder, _ = recorded
    clock = SimClock()
    src = ReplaySource(folder, clock=clock)
    assert not src.playing and src.position_s == 0.0
    clock.advance(5.0)
    assert src.position_s == 0.0  # paused: the clock moving does nothing
    src.play()
    clock.advance(2.0)
    assert src.position_s == pytest.approx(2.0, abs=1 / 30)
    assert src.snapshot.running
    src.set_speed(4.0)
    clock.advance(1.0)
    assert src.position_s == pytest.approx(6.0, abs=1 / 30)
    src.pause()
    at = src.position_s
    clock.advance(10.0)
    assert src.position_s == at and not src.snapshot.running
    src.set_speed(0.5)
    src.play()
    clock.advance(2.0)
    assert src.position_s == pytest.approx(at + 1.0, abs=1 / 30)
    with pytest.raises(ValueError):
        src.set_speed(0.0)
    src.set_speed(8.0)
    clock.advance(src.duration_s)  # past the end: stops on the last step
    assert not src.playing and src.index == src.n_steps - 1
    src.play()  # from the end: starts again
    assert src.playing and src.index == 0


def test_history_is_the_recording_up_to_the_position(recorded: tuple[Path, list[Snapshot]]) -> None:
    folder, _ = recorded
    src = ReplaySource(folder, clock=SimClock())
    i = 400
    _at(src, i)
    h = src.history(5.0)
    assert len(h["t_s"]) == 150 and h["t_s"][-1] == src.t_s[i]
    np.testing.assert_array_equal(h["angles_rad"], src.angles[i - 149:i + 1])
    assert set(h) == {"t_s", "angles_rad", "prediction_rad", "td_error", "attended", "toggle", "signal",
                      "dpcc_engaged"}
    assert len(src.history()["t_s"]) == i + 1


def test_the_replay_api_reads_and_refuses_every_change(recorded: tuple[Path, list[Snapshot]]) -> None:
    folder, live = recorded
    src = ReplaySource(folder, clock=SimClock())
    _at(src, 300)
    client = TestClient(create_replay_app(src))
    state = client.get("/api/state").json()
    np.testing.assert_allclose(state["angles_rad"], live[300].angles_rad, atol=1e-6)
    assert state["input_source"] == "replay" and state["step"] == live[300].step
    assert client.get("/api/replay").json()["index"] == 300
    assert client.get("/api/health").json()["mode"] == "replay"
    assert client.get("/api/settings").json()["k"] == live[300].control["k"]
    for method, path, body in (("PATCH", "/api/settings", {"k": 0.5}), ("POST", "/api/input", {"signal": 1.0}),
                               ("POST", "/api/task/start", None), ("PUT", "/api/backend", {"backend": "sim"}),
                               ("POST", "/api/fault/reset", None)):
        r = client.request(method, path, json=body)
        assert r.status_code == 409 and r.json()["detail"] == READ_ONLY_MESSAGE, (method, path)
    assert client.get("/api/replay").json()["index"] == 300  # nothing moved
    r = TestClient(create_replay_app(src, viser_port=8123)).get("/", follow_redirects=False)
    assert r.status_code == 307 and r.headers["location"] == "http://testserver:8123/"


def test_a_folder_that_is_not_a_session_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not a recorded session"):
        ReplaySource(tmp_path)
