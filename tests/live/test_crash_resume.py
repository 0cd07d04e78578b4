"""SIGKILL ``python -m app serve`` mid-session: the recording loses at most the last ~1 s,
and ``--resume`` restores the learner from the checkpoint exactly.

1. serve (checkpoint every 1 s) runs ~3 s; the test reads ``/api/state``, freezes the
   process (SIGSTOP: every thread stops where it is) and kills it with SIGKILL. It
   kills at a moment when the checkpoint on disk is no newer than the step the API
   reported and the recording on disk already holds a step after the checkpoint's
   (else it lets the process go on for 0.2 s and tries again): the checks below are
   then exact, whatever the machine's load did to the threads' timing.
2. ``session.mcap`` (and ``steps.csv``) read back; the rows missing relative to the
   step count the API reported just before the kill are at most ~1 s worth.
3. The checkpoint left on disk is at most ~1 s behind and is exactly the live
   learner at its step: loaded offline into a Session, it replays the recorded
   angles of the steps after it to every recorded prediction (a fresh learner does
   not). (Its prediction is compared by replay, not by one ``predict``: the paper's
   features carry a decaying trace of the angles, so a feature vector depends on
   the steps before it as well.)
4. serve ``--resume`` runs ~2 s and is stopped cleanly. Replaying its recorded
   angles offline through a Session loaded from the same checkpoint reproduces
   every recorded prediction and ends at the weights of the resumed process's
   final checkpoint: the resumed learner started from exactly the checkpoint's
   state (the learner is deterministic given the same state and inputs). A
   fresh learner replayed the same way does not match (the check can fail).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.arms.base import ArmReading
from app.arms.config import load_arm_config
from app.control.controller import UserInput
from app.live.recorder import read_mcap, read_steps
from app.session.checkpoint import load_checkpoint
from app.session.clock import SimClock
from app.session.session import Session
from app.tasks import load_task
from tests.waiting import wait_until

REPO = Path(__file__).resolve().parents[2]
RATE_HZ = 30.0
RUN_S = 3.0
"""Seconds of steps before the kill: three checkpoints (every 1 s) and recorder fsyncs, so
"at most ~1 s lost" is measured against a run three times as long."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get_json(url: str) -> Any:
    with urllib.request.urlopen(url, timeout=5) as r:
        return json.loads(r.read())


def _start(args: list[str], log: Path) -> subprocess.Popen[Any]:
    return subprocess.Popen([sys.executable, "-m", "app", "serve", *args], cwd=REPO, stdout=log.open("w"),
                            stderr=subprocess.STDOUT)


def _wait_healthy(base: str, proc: subprocess.Popen[Any], log: Path, timeout_s: float = 30.0) -> None:
    """Until the process (starting up on the real clock) answers its health check."""

    def healthy() -> bool:
        assert proc.poll() is None, f"serve exited with {proc.returncode}:\n{log.read_text()}"
        try:
            return bool(_get_json(f"{base}/api/health")["status"] == "ok")
        except (urllib.error.URLError, ConnectionError, TimeoutError, OSError):
            return False

    wait_until(healthy, timeout_s, lambda: f"serve did not answer:\n{log.read_text()}", every_s=0.05)


class ReplayArm:
    """A backend that reads back recorded angles (the other joints stay where the sim arm starts)."""

    def __init__(self, used: np.ndarray) -> None:
        self.config = load_arm_config("bento_arm")
        lo, hi = self.config.limits_rad(margin=False)
        self.q = np.clip(np.zeros(self.config.n_joints), lo, hi)
        self.used = used
        self.t = 0.0

    def set(self, q_used: list[float]) -> None:
        self.q[self.used] = q_used

    def read(self) -> ArmReading:
        self.t += 1.0 / RATE_HZ
        return ArmReading(self.q.copy(), np.zeros(self.config.n_joints), self.t)

    def send(self, v: np.ndarray) -> np.ndarray:
        return np.asarray(v, dtype=np.float64)

    def hold(self) -> np.ndarray:
        return np.zeros(self.config.n_joints)


def _offline_session(checkpoint: Path | None) -> tuple[Session, ReplayArm]:
    task = load_task("waypoints")
    cfg = load_arm_config("bento_arm")
    arm = ReplayArm(np.array([cfg.index(j) for j in task.joints]))
    session = Session(arm, task, SimClock())  # type: ignore[arg-type]
    if checkpoint is not None:
        load_checkpoint(session, checkpoint)
    return session, arm


def _replay(checkpoint: Path | None, steps: list[dict[str, Any]]) -> tuple[np.ndarray, Session]:
    """Predictions (steps x joints) of a learner started from ``checkpoint`` fed the recorded angles."""
    session, arm = _offline_session(checkpoint)
    preds = []
    for row in steps:
        arm.set(row["angle_rad"])
        rec = session.step(UserInput(0.0, False))
        preds.append(rec.prediction_rad.copy())
    return np.array(preds), session


def _session_dirs(rec: Path) -> list[Path]:
    return sorted(p for p in rec.glob("session-*") if (p / "session.mcap").exists())


def _checkpoint_step(path: Path) -> int:
    with np.load(path) as z:
        return int(json.loads(bytes(z["meta"]).decode())["step"])


def _freeze_when_consistent(proc: subprocess.Popen[Any], base: str, ck: Path, rec: Path,
                            timeout_s: float = 30.0) -> dict[str, Any]:
    """SIGSTOP serve at a moment when the checkpoint on disk is no newer than the step
    ``/api/state`` reported just before and the recording holds a row after the
    checkpoint's step; that state. (The process, not the loop, is waited for: it is a
    real serve on the real clock.)"""
    frozen: list[dict[str, Any]] = []

    def consistent() -> bool:
        """Read the state, freeze; stay frozen (True) if the files on disk fit it, else go on."""
        state = _get_json(f"{base}/api/state")
        os.kill(proc.pid, signal.SIGSTOP)
        dirs = _session_dirs(rec)
        if ck.exists() and dirs:
            n_ck = _checkpoint_step(ck)
            rows = len(read_mcap(dirs[0] / "session.mcap")[0])
            if n_ck <= int(state["step"]) and rows > n_ck:
                frozen.append(state)
                return True
        os.kill(proc.pid, signal.SIGCONT)
        return False

    wait_until(consistent, timeout_s, "no consistent moment to kill serve", every_s=0.2)
    return frozen[0]


@pytest.mark.slow
def test_sigkill_loses_at_most_a_second_and_resume_restores_the_learner(tmp_path: Path) -> None:
    ck = tmp_path / "ck.npz"
    rec = tmp_path / "rec"
    api = _free_port()
    base = f"http://127.0.0.1:{api}"
    common = ["--api-port", str(api), "--viser-port", str(_free_port()), "--no-dashboard", "--checkpoint", str(ck),
              "--checkpoint-every-s", "1", "--record-dir", str(rec), "--checkpoint-dir", str(tmp_path / "ckd"),
              "--rate-hz", str(RATE_HZ)]

    # 1. Run, read the state, SIGKILL.
    log1 = tmp_path / "serve1.log"
    proc = _start(common, log1)
    try:
        _wait_healthy(base, proc, log1)
        # serve runs on the real clock: let it record and checkpoint for RUN_S worth of steps.
        wait_until(lambda: int(_get_json(f"{base}/api/state")["step"]) >= RUN_S * RATE_HZ, 10 * RUN_S,
                   lambda: f"serve reached no {RUN_S * RATE_HZ:g} steps: {log1.read_text()[-2000:]}", every_s=0.2)
        state = _freeze_when_consistent(proc, base, ck, rec)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=10) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    kill_ck = tmp_path / "ck-at-kill.npz"
    shutil.copy(ck, kill_ck)  # the resumed process overwrites ck.npz within a second

    # 2. The recording: at most ~1 s of rows missing, none torn, none out of order.
    (first,) = _session_dirs(rec)
    steps, _events = read_mcap(first / "session.mcap")
    reported = int(state["step"])  # steps done when the API answered, just before the kill
    assert reported >= RUN_S * RATE_HZ * 0.8
    assert [s["step"] for s in steps] == list(range(len(steps)))
    lost = reported - len(steps)
    _, csv_rows = read_steps(first / "steps.csv")
    print(f"\nSIGKILL after {reported} steps reported by the API: session.mcap has {len(steps)} rows "
          f"({lost} lost), steps.csv {len(csv_rows)} rows ({reported - len(csv_rows)} lost)")
    assert lost <= RATE_HZ * 1.0 + 1, f"{lost} rows lost on SIGKILL"
    assert reported - len(csv_rows) <= RATE_HZ * 1.0 + 1

    # 3. The checkpoint on disk is at most ~1 s behind and is the live learner at its step:
    # the steps recorded after it replay from it exactly (as in 4, within one process).
    n_ck = _checkpoint_step(kill_ck)
    behind = reported - n_ck
    assert 0 <= behind <= RATE_HZ * 1.0 + 5, f"checkpoint {behind} steps behind the kill"
    assert len(steps) > n_ck >= 1  # the moment of the kill was chosen so (see _freeze_when_consistent)
    recorded = np.array([r["prediction_rad"] for r in steps[n_ck:]])
    after, _ = _replay(kill_ck, steps[n_ck:])
    np.testing.assert_allclose(after, recorded, rtol=0, atol=1e-9)
    fresh_after, _ = _replay(None, steps[n_ck:])
    assert float(np.abs(fresh_after[0] - recorded[0]).max()) > 1e-3  # the check can fail
    print(f"checkpoint {behind} steps behind the kill: the {len(steps) - n_ck} steps recorded after it replay "
          f"from it to {float(np.abs(after - recorded).max()):.1e} rad; a fresh learner is off by "
          f"{float(np.abs(fresh_after[0] - recorded[0]).max()):.3f} rad")

    # 4. Resume; stop cleanly; replay offline from the same checkpoint: identical learner.
    log2 = tmp_path / "serve2.log"
    proc = _start([*common, "--resume"], log2)
    try:
        _wait_healthy(base, proc, log2)
        s0 = int(_get_json(f"{base}/api/state")["step"])  # the resumed serve runs 2 s worth of steps
        wait_until(lambda: int(_get_json(f"{base}/api/state")["step"]) >= s0 + 2 * RATE_HZ, 30.0,
                   lambda: f"the resumed serve made no {2 * RATE_HZ:g} steps: {log2.read_text()[-2000:]}",
                   every_s=0.2)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15) == 0, log2.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "resumed the learner" in log2.read_text()
    second = [d for d in _session_dirs(rec) if d != first]
    assert len(second) == 1
    resumed, _ = read_mcap(second[0] / "session.mcap")
    assert len(resumed) >= RATE_HZ and [s["step"] for s in resumed] == list(range(len(resumed)))
    live = np.array([s["prediction_rad"] for s in resumed])

    replayed, offline = _replay(kill_ck, resumed)
    np.testing.assert_allclose(replayed, live, rtol=0, atol=1e-9)
    with np.load(ck) as z:  # the resumed process's checkpoint at exit (after all recorded steps)
        final_w, final_e = z["td_w"], z["td_e"]
        assert json.loads(bytes(z["meta"]).decode())["step"] == len(resumed)
    np.testing.assert_allclose(offline.td.w, final_w, rtol=0, atol=1e-12)
    np.testing.assert_allclose(offline.td.e, final_e, rtol=0, atol=1e-12)

    # The same replay from a fresh learner does not match: the check above can fail.
    fresh, _ = _replay(None, resumed)
    assert float(np.abs(fresh[0] - live[0]).max()) > 1e-3
    print(f"resume: {len(resumed)} steps replayed from the checkpoint match to "
          f"{float(np.abs(replayed - live).max()):.1e} rad; a fresh learner is off by "
          f"{float(np.abs(fresh[0] - live[0]).max()):.3f} rad at the first step")
