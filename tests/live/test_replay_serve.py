"""``serve --replay`` as a real process, and the dashboard drawing a replay in-process."""

from __future__ import annotations

import csv
import json
import re
import signal
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.core.clock import SimClock
from app.live.loop import ControlLoop, LoopConfig
from app.live.replay_source import ReplaySource
from tests.waiting import poll_until, wait_until

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two circuits of a live waypoint session on a simulated clock."""
    base = tmp_path_factory.mktemp("sessions")
    clock = SimClock()
    loop = ControlLoop(LoopConfig(task="waypoints", record_dir=base, auto_dpcc_after=1), clock=clock,
                       sleep=clock.advance)
    try:
        while len(loop.session.task.circuits) < 2:
            loop.tick()
            clock.advance(1 / 30)
            assert clock.now() < 400
        assert loop.recorder is not None
        return loop.recorder.folder
    finally:
        loop.stop(checkpoint=False)


def _request(method: str, url: str, body: dict[str, Any] | None = None) -> tuple[int, Any]:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, method=method, headers={"content-type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def test_serve_replay_answers_with_the_recorded_angles(session: Path, tmp_path: Path) -> None:
    log = tmp_path / "serve.log"
    with log.open("w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "app", "serve", "--replay", str(session), "--api-port", "0",
                                 "--viser-port", "0", "--no-dashboard"], cwd=REPO, stdout=out,
                                stderr=subprocess.STDOUT, text=True)
    try:
        def printed_url() -> str | None:  # serve starts up on the real clock and prints its URLs
            assert proc.poll() is None, log.read_text()
            m = re.search(r"API\s+(http://127\.0\.0\.1:\d+)/api", log.read_text())
            return m.group(1) if m else None

        wait_until(printed_url, 60.0, lambda: log.read_text(), every_s=0.05)
        api = printed_url()
        assert api is not None, log.read_text()
        status, state = _request("GET", f"{api}/api/state")
        with (session / "steps.csv").open() as f:
            first = next(csv.DictReader(f))
        assert status == 200 and state["input_source"] == "replay"
        np.testing.assert_allclose(state["angles_rad"], [float(first["shoulder_angle_rad"]),
                                                         float(first["elbow_angle_rad"])], atol=1e-9)
        status, body = _request("PATCH", f"{api}/api/settings", {"k": 0.5})
        assert status == 409 and "read-only" in body["detail"]
        status, body = _request("POST", f"{api}/api/input", {"signal": 1.0})
        assert status == 409
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=15) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "read-only, no arm connected" in log.read_text()


def test_serve_replay_of_a_missing_session_is_one_line_and_exit_2(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "app", "serve", "--replay", str(tmp_path / "nope"), "--api-port", "0",
                        "--viser-port", "0", "--no-dashboard"], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [f"error: --replay: no such session folder: {tmp_path / 'nope'}"]


def test_the_dashboard_draws_a_replay_with_its_live_code(session: Path) -> None:
    pytest.importorskip("viser")
    from app.live.dashboard import Dashboard
    from app.live.dashboard._replay import ReplayControls

    clock = SimClock()
    src = ReplaySource(session, clock=clock)
    dash = Dashboard(src, port=0)  # type: ignore[arg-type]
    dash.start()
    try:
        assert isinstance(dash.controls, ReplayControls)
        src.play()
        clock.advance(3.0)
        # The dashboard's own update thread runs in real time (the replay does not).
        poll_until(lambda: abs(float(dash.controls.slider.value) - src.position_s) <= 1e-6, 10.0)
        assert float(dash.controls.slider.value) == pytest.approx(3.0, abs=1 / 30)
        assert dash.controls.play_button.label == "Pause"
        ticks = dash.ticks
        poll_until(lambda: dash.ticks >= ticks + 5, 10.0)
        assert dash.errors == 0 and dash.ticks >= ticks + 5
    finally:
        dash.stop()
