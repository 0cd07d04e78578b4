"""``serve`` stops as a whole when any part dies, and always on SIGINT/SIGTERM.

Each test runs the real ``python -m app serve`` through ``serve_fault_driver.py``,
which kills one part once the API answers (or at start-up) and logs, on the
machine-wide monotonic clock, when it did and every command the arm got. The test
polls the process with a bounded deadline (no sleep-waiting on the loop) and checks:
status 1 within 2 s of the kill, one line on stderr naming the part and no
traceback, the arm held after the kill (a hold, then no motion), the recording
closed (MCAP footer written) and the learner checkpointed.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tests.waiting import wait_until

REPO = Path(__file__).resolve().parents[2]
DRIVER = Path(__file__).with_name("serve_fault_driver.py")
MCAP_MAGIC = b"\x89MCAP0\r\n"
FAILURE_EXIT_S = 2.0
SIGNAL_EXIT_S = 10.0


def _free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Run:
    """One driver process and its files."""

    def __init__(self, tmp_path: Path, part: str, extra: list[str] | None = None, dashboard: bool = True) -> None:
        self.log = tmp_path / "events.log"
        self.rec = tmp_path / "rec"
        self.ckpt = tmp_path / "ckpt" / "learner.npz"
        self.out, self.err = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
        args = ["--api-port", str(_free_port()), "--viser-port", str(_free_port()), "--record-dir", str(self.rec),
                "--checkpoint", str(self.ckpt), "--checkpoint-dir", str(tmp_path / "ckpt"), *(extra or [])]
        if not dashboard:
            args.append("--no-dashboard")
        env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
        with self.out.open("w") as out, self.err.open("w") as err:
            self.proc = subprocess.Popen([sys.executable, str(DRIVER), part, str(self.log), "--", *args],
                                         cwd=REPO, stdout=out, stderr=err, env=env)

    def events(self, kind: str) -> list[list[str]]:
        if not self.log.exists():
            return []
        return [line.split() for line in self.log.read_text().splitlines() if line.startswith(kind + " ")]

    def wait_event(self, kind: str, timeout_s: float = 60.0) -> float:
        """The time of the driver's first ``kind`` event (the process runs on the real clock)."""

        def logged() -> bool:
            if self.proc.poll() is not None and not self.events(kind):
                raise AssertionError(f"serve exited ({self.proc.returncode}) before {kind!r}: {self.stderr()}")
            return bool(self.events(kind))

        wait_until(logged, timeout_s, lambda: f"no {kind!r}: {self.stderr()}", every_s=0.02)
        return float(self.events(kind)[0][1])

    def wait_exit(self, since_s: float, timeout_s: float) -> tuple[int, float]:
        """(exit status, seconds from ``since_s`` to the exit), polling with a bounded deadline."""
        # Observe a late exit too (5 s more), so the failure message says how late.
        wait_until(lambda: self.proc.poll() is not None, max(0.0, since_s + timeout_s + 5.0 - time.monotonic()),
                   lambda: f"serve still running {timeout_s + 5} s after the event: {self.stderr()}", every_s=0.01)
        return int(self.proc.returncode), time.monotonic() - since_s

    def stderr(self) -> str:
        return self.err.read_text() if self.err.exists() else ""

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def assert_held_after(self, t_s: float) -> None:
        """A hold reached the arm after ``t_s``, and nothing moved it after that hold."""
        holds = [float(e[1]) for e in self.events("hold") if float(e[1]) >= t_s]
        assert holds, f"the arm was not held after the kill: {self.stderr()}"
        moving = [e for e in self.events("send") if float(e[1]) > holds[0] and float(e[2]) > 0.0]
        assert not moving, f"commands after the hold: {moving[:3]}"

    def assert_recording_closed(self, *, footer: bool = True) -> None:
        """The recording has rows and (``footer``) its MCAP file was finished by the writer."""
        sessions = list(self.rec.glob("session-*"))
        assert sessions, "no recording"
        mcap = (sessions[-1] / "session.mcap").read_bytes()
        assert mcap.startswith(MCAP_MAGIC)
        if footer:
            assert mcap.endswith(MCAP_MAGIC) and len(mcap) > 2 * len(MCAP_MAGIC), "session.mcap was not closed"
        assert (sessions[-1] / "steps.csv").read_text().count("\n") > 1

    def assert_one_line_reason(self, *words: str) -> None:
        err = self.stderr()
        assert "Traceback" not in err, err
        lines = [ln for ln in err.splitlines() if ln.startswith("error: ")]
        assert lines and all(w in lines[0] for w in words), err


PARTS = [
    ("loop", ["control loop died", "RuntimeError"], []),
    ("viser", ["dashboard server (viser) died"], []),
    ("dashboard", ["dashboard updates died"], []),
    ("uvicorn", ["HTTP API server (uvicorn) died"], []),
    ("recorder", ["session recorder died", "No space left"], []),
    ("backend", ["arm backend reader died", "reader killed"], None),  # arguments filled in below
]


@pytest.mark.slow
@pytest.mark.parametrize(("part", "words", "extra"), PARTS, ids=[p[0] for p in PARTS])
def test_a_part_that_dies_stops_the_whole_service(tmp_path: Path, part: str, words: list[str],
                                                  extra: list[str] | None) -> None:
    if extra is None:  # a real arm backend with a reader thread, against its emulator
        extra = ["--backend", "brachioplexus", "--backend-option", f"command_port={_free_port(socket.SOCK_DGRAM)}",
                 "--backend-option", f"state_port={_free_port(socket.SOCK_DGRAM)}"]
    run = Run(tmp_path, part, extra, dashboard=part in ("viser", "dashboard"))
    try:
        t_kill = run.wait_event("kill")
        rc, elapsed_s = run.wait_exit(t_kill, FAILURE_EXIT_S)
    finally:
        run.close()
    print(f"{part}: exit {rc} {elapsed_s:.2f} s after the kill")
    assert rc == 1, run.stderr()
    assert elapsed_s < FAILURE_EXIT_S, f"{part}: exit took {elapsed_s:.2f} s"
    run.assert_one_line_reason(*words)
    run.assert_held_after(t_kill)
    # A dead recorder cannot write the MCAP footer (its writer thread does that): what it
    # wrote until then is kept, and fsynced every second.
    run.assert_recording_closed(footer=part != "recorder")
    assert run.ckpt.is_file(), "the learner was not checkpointed"


@pytest.mark.slow
def test_viser_dying_at_start_up_stops_the_service(tmp_path: Path) -> None:
    """The original bug: viser's thread died in start-up and the process hung, deaf to signals."""
    run = Run(tmp_path, "viser-start")
    try:
        t_kill = run.wait_event("kill")
        rc, elapsed_s = run.wait_exit(t_kill, FAILURE_EXIT_S)
    finally:
        run.close()
    print(f"viser at start-up: exit {rc} {elapsed_s:.2f} s after the kill")
    assert rc == 1 and elapsed_s < FAILURE_EXIT_S, (rc, elapsed_s, run.stderr())
    run.assert_one_line_reason("dashboard's start-up", "OverflowError")
    run.assert_held_after(t_kill)
    run.assert_recording_closed()


@pytest.mark.slow
def test_the_orderly_stop_hanging_after_a_failure_is_cut_short(tmp_path: Path) -> None:
    """The loop dies and the arm's disconnect then never returns: the supervisor ends the
    process within 2 s anyway (the hold has been sent before the disconnect)."""
    run = Run(tmp_path, "loop+hang-stop", dashboard=False)
    try:
        t_kill = run.wait_event("kill")
        rc, elapsed_s = run.wait_exit(t_kill, FAILURE_EXIT_S)
    finally:
        run.close()
    print(f"loop + hanging stop: exit {rc} {elapsed_s:.2f} s after the kill")
    assert rc == 1 and elapsed_s < FAILURE_EXIT_S, (rc, elapsed_s, run.stderr())
    assert "did not stop in time" in run.stderr()
    run.assert_held_after(t_kill)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_a_start_up_that_hangs(tmp_path: Path, sig: int) -> None:
    """viser never gets ready (its start-up waits without a timeout): a signal still stops serve."""
    run = Run(tmp_path, "viser-start-hang")
    try:
        run.wait_event("kill")  # viser's server thread now hangs: start-up waits for it forever
        t_sig = time.monotonic()
        run.proc.send_signal(sig)
        rc, elapsed_s = run.wait_exit(t_sig, SIGNAL_EXIT_S)
    finally:
        run.close()
    print(f"{signal.Signals(sig).name} during a hung start-up: exit {rc} after {elapsed_s:.2f} s")
    assert rc == 0 and elapsed_s < SIGNAL_EXIT_S, (rc, elapsed_s, run.stderr())
    assert "Traceback" not in run.stderr()


@pytest.mark.slow
def test_a_signal_stops_a_shutdown_that_hangs(tmp_path: Path) -> None:
    """SIGTERM while the arm's disconnect never returns: the process still ends within 10 s."""
    run = Run(tmp_path, "hang-stop", dashboard=False)
    try:
        t_ready = run.wait_event("ready")
        t_sig = time.monotonic()
        run.proc.send_signal(signal.SIGTERM)
        rc, elapsed_s = run.wait_exit(t_sig, SIGNAL_EXIT_S)
    finally:
        run.close()
    print(f"SIGTERM with a hanging shutdown: exit {rc} after {elapsed_s:.2f} s")
    assert rc == 1 and elapsed_s < SIGNAL_EXIT_S, (rc, elapsed_s, run.stderr())
    assert "did not stop in time" in run.stderr()
    run.assert_held_after(t_ready)


@pytest.mark.parametrize("args", [
    ["--api-port", "99999"], ["--api-port", "65536"], ["--viser-port", "70000"], ["--api-port", "-1"],
    ["--host", "999.1.1.1"], ["--host", "not a host"], ["--host", ""], ["--host", "[::1]"],
    ["--host", "nosuch.invalid"], ["--api-port", "8123", "--viser-port", "8123"],
])
def test_bad_ports_and_hosts_are_one_line_and_exit_2(args: list[str]) -> None:
    r = subprocess.run([sys.executable, "-m", "app", "serve", "--checkpoint", "none", "--record-dir", "none", *args],
                       cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert ("--api-port" in lines[0] or "--viser-port" in lines[0]) if "port" in " ".join(args) else (
        "--host" in lines[0])
    assert r.stdout == ""  # nothing started


def test_validation_imports_nothing_heavy() -> None:
    code = ("import sys, argparse; from app.live.serve_options import add_serve_arguments, validate_network_args;"
            "p = argparse.ArgumentParser(); add_serve_arguments(p);"
            "print(validate_network_args(p.parse_args(['--api-port', '99999'])));"
            "print(sorted(m for m in ('fastapi', 'uvicorn', 'viser', 'numpy', 'app.live.loop') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.stdout.splitlines() == ["--api-port must be a port number in 0..65535, got 99999", "[]"], r.stderr
