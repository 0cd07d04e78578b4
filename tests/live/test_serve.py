"""``python -m app serve`` as a real process: it answers, it stops cleanly on SIGINT,
and a taken port is an error rather than a silent move."""

from __future__ import annotations

import importlib
import importlib.util
import json
import signal
import socket
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from tests.waiting import wait_until

REPO = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(url: str, timeout_s: float = 2.0) -> tuple[int, bytes]:
    with urllib.request.urlopen(url, timeout=timeout_s) as r:
        return r.status, r.read()


def _wait_for(url: str, proc: subprocess.Popen[Any], timeout_s: float) -> tuple[int, bytes]:
    answer: list[tuple[int, bytes]] = []

    def answered() -> bool:  # the process starts up on the real clock
        if proc.poll() is not None:
            raise AssertionError(f"serve exited early with {proc.returncode}")
        try:
            answer.append(_get(url))
            return True
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            return False

    wait_until(answered, timeout_s, f"{url} did not answer", every_s=0.05)
    return answer[0]


def _serve(args: list[str], out: Path) -> subprocess.Popen[Any]:
    log = out.open("w")
    if "--checkpoint" not in args:
        args = [*args, "--checkpoint", "none"]  # never write into the repo
    return subprocess.Popen([sys.executable, "-m", "app", "serve", *args], cwd=REPO, stdout=log,
                            stderr=subprocess.STDOUT, text=True)


@pytest.mark.slow  # real serve processes: seconds each (the module is sorted early, tests/conftest.py)
def test_serve_answers_and_stops_cleanly_on_sigint(tmp_path: Path) -> None:
    api, viser = _free_port(), _free_port()
    rec = tmp_path / "rec"
    log = tmp_path / "serve.log"
    proc = _serve(["--api-port", str(api), "--viser-port", str(viser), "--record-dir", str(rec),
                   "--checkpoint-dir", str(tmp_path / "ckpt")], log)
    try:
        status, body = _wait_for(f"http://127.0.0.1:{api}/api/health", proc, timeout_s=30)
        health = json.loads(body)
        assert status == 200 and health["status"] == "ok"
        if importlib.util.find_spec("app.live.dashboard") is not None and hasattr(
                importlib.import_module("app.live.dashboard"), "Dashboard"):
            assert health["viser_port"] == viser
            status, _ = _wait_for(f"http://127.0.0.1:{viser}/", proc, timeout_s=10)
            assert status == 200
        else:
            assert health["viser_port"] is None  # serve still works before the dashboard exists
        assert _get(f"http://127.0.0.1:{api}/docs")[0] == 200
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = log.read_text()
    assert f"http://127.0.0.1:{api}/docs" in text  # the URLs were printed
    steps = list(rec.glob("session-*/steps.csv"))
    assert steps and steps[0].read_text().startswith("step,")  # the recording was closed with data


@pytest.mark.slow
def test_serve_stops_cleanly_on_sigterm(tmp_path: Path) -> None:
    api, viser = _free_port(), _free_port()
    log = tmp_path / "serve.log"
    proc = _serve(["--api-port", str(api), "--viser-port", str(viser), "--record-dir", "none"], log)
    try:
        _wait_for(f"http://127.0.0.1:{api}/api/health", proc, timeout_s=30)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("which", ["api", "viser"])
def test_a_taken_port_is_an_error(tmp_path: Path, which: str) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        other = _free_port()
        api, viser = (port, other) if which == "api" else (other, port)
        r = subprocess.run([sys.executable, "-m", "app", "serve", "--checkpoint", "none",
                            "--api-port", str(api), "--viser-port", str(viser),
                            "--record-dir", "none"], cwd=REPO, capture_output=True, text=True, timeout=30)
    assert r.returncode != 0
    assert str(port) in r.stderr and "--" + ("api" if which == "api" else "viser") + "-port" in r.stderr


class _MovedDashboard:
    """Stands in for the viser dashboard when viser silently took another port."""

    instances: list["_MovedDashboard"] = []

    def __init__(self, loop: Any, *, host: str, port: int) -> None:
        self.requested = port
        self.started = self.stopped = False
        _MovedDashboard.instances.append(self)

    def start(self) -> None:
        self.started = True

    @property
    def port(self) -> int:
        return self.requested + 1

    def stop(self) -> None:
        self.stopped = True


def test_a_dashboard_that_moved_port_is_an_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    import argparse
    import types

    from app.live.serve import add_serve_arguments, run_serve

    fake = types.ModuleType("app.live.dashboard")
    fake.Dashboard = _MovedDashboard  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "app.live.dashboard", fake)
    parser = argparse.ArgumentParser()
    add_serve_arguments(parser)
    viser = _free_port()
    args = parser.parse_args(["--api-port", str(_free_port()), "--viser-port", str(viser),
                              "--record-dir", str(tmp_path / "rec")])
    assert run_serve(args) == 2
    err = capsys.readouterr().err
    assert f"dashboard port {viser}" in err and "moved" in err
    d = _MovedDashboard.instances[-1]
    assert d.started and d.stopped


def test_a_corrupt_start_checkpoint_is_an_error_and_is_left_alone(tmp_path: Path) -> None:
    bad = tmp_path / "learner.npz"
    bad.write_bytes(b"not a checkpoint")
    r = subprocess.run([sys.executable, "-m", "app", "serve", "--api-port", str(_free_port()),
                        "--viser-port", str(_free_port()), "--record-dir", "none", "--checkpoint", str(bad),
                        "--resume"],
                       cwd=REPO, capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "corrupt" in r.stderr
    assert bad.read_bytes() == b"not a checkpoint"  # not overwritten by the save at exit
