"""The live session driving an emulated real arm, shared by the brachIOplexus and the
Dynamixel session tests (tests/arms/test_*_session.py): the simulated user drives the
arm in real time through the real backend until the elbow has moved, then lets go; the
checks every backend must pass are here, the protocol's own in each test."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.arms.config import load_arm_config
from app.emulators.harness import BackendRecorder, path_error
from app.live.loop import ControlLoop
from tests.waiting import poll_until

CFG = load_arm_config("bento_arm")
TICK = CFG.rad_per_tick
M = CFG.limit_margin_ticks
LO = np.array([j.min_tick + M for j in CFG.joints])
HI = np.array([j.max_tick - M for j in CFG.joints])
UNUSED = [i for i, j in enumerate(CFG.joints) if j.name not in ("shoulder", "elbow")]
"""The joints the waypoint task does not use: held where they started, all along."""

DRIVE_TIMEOUT_S = 20.0
"""At most this long the simulated user drives the emulated arm (it is done once it has
driven the elbow 0.1 rad, over at least 120 ticks and 140 commands: about 4-5 s)."""


def allowance_ticks(sends: list[tuple[float, np.ndarray]], t: float, lag_s: float) -> float:
    """2 ticks, plus how far the fastest joint commanded around ``t`` moves in ``lag_s``."""
    recent = [np.abs(v).max() for ts, v in sends if t - lag_s - 0.1 <= ts <= t]
    return 2.0 + (max(recent) if recent else 0.0) * lag_s / TICK


@dataclass
class Drive:
    """What :func:`drive_then_let_go` saw."""

    samples: list[tuple[float, float, np.ndarray, np.ndarray]]
    """(wall time, age of the loop's snapshot, the emulator's true angles, the loop's view)."""
    snap: Any
    """The loop's snapshot once the elbow was driven."""
    timing: Any
    """The loop's timing then."""
    settled: np.ndarray
    """|truth - the loop's view| per joint after letting go."""


def drive_then_let_go(loop: ControlLoop, rec: BackendRecorder, true_angles: Callable[[], np.ndarray],
                      n_commands: Callable[[], int]) -> Drive:
    """Run ``loop`` (started) in DPCC with its simulated user until the elbow has been
    driven 0.1 rad over at least 120 ticks and 140 commands reached the emulator, sampling
    the loop's view against the emulator's truth every 0.1 s; then stop the user (every
    joint holds) and wait up to 0.4 s for the view and the truth to agree."""
    loop.call(lambda: loop.session.set_control(loop.session.control.replace(mode="dpcc")))
    samples = []
    # The simulated user first holds the start waypoint for 3 s, then reacts and
    # drives the elbow 0.1 rad about 4.1 s in (seed 0, measured headless).
    elbow = CFG.index("elbow")

    def driven() -> bool:  # what the checks need, and no longer
        q = [a[elbow] for _, a in list(rec.reads)]
        return len(q) > 1 and max(q) - min(q) > 0.1 and loop.timing().ticks >= 120 and n_commands() >= 140

    t_end = time.monotonic() + DRIVE_TIMEOUT_S
    while not driven() and time.monotonic() < t_end:
        time.sleep(0.1)  # one sample of the loop's view against the emulator's truth per 0.1 s
        snap = loop.snapshot
        age_s = loop.clock.now() - snap.t_s
        samples.append((time.monotonic(), age_s, true_angles(), np.array(snap.angles_all_rad)))
    snap = loop.snapshot
    timing = loop.timing()
    loop.call(lambda: loop.set_running(False))  # the user lets go: every joint holds

    def gap() -> np.ndarray:
        return np.abs(true_angles() - np.array(loop.snapshot.angles_all_rad))

    poll_until(lambda: gap().max() <= 1.0 * TICK, 0.4)  # held within 0.4 s (checked below)
    return Drive(samples, snap, timing, gap())


def check_drive(drive: Drive, rec: BackendRecorder) -> None:
    """What every real-arm backend must show after :func:`drive_then_let_go`."""
    assert drive.snap.fault is None and drive.snap.mode == "dpcc"
    assert drive.timing.ticks >= 120
    err = np.array([np.abs(truth - seen).max() for _, _, truth, seen in drive.samples]) / TICK
    allowed = [allowance_ticks(rec.sends, t, age + 0.03) for t, age, _, _ in drive.samples]
    # The loop's view is the reading taken at its last tick: it lags the truth by what
    # the joints moved since (plus a state packet's age). At rest they agree exactly.
    assert np.median(err) <= 1.0 and (err <= allowed).all(), (err.max(), max(allowed))
    assert drive.settled.max() <= 1.0 * TICK
    q = np.array([a for _, a in rec.reads])
    assert np.ptp(q[:, CFG.index("elbow")]) > 0.1  # the user really drove the arm
    # Over each second the joints follow the integral of what was sent within a few ticks.
    follow = path_error(rec.reads, rec.sends, horizon_s=1.0) / TICK
    assert follow.max() <= 6.0, follow.max()


def check_commands(goals: np.ndarray, speeds: np.ndarray, start_unused: list[int]) -> None:
    """The commands the emulator got (one row per command, one column per joint): at
    least 140, every speed at least 1, every goal within the limits less the margin, the unused joints held at their start."""
    assert len(goals) >= 140
    assert (speeds >= 1).all() and (goals >= LO).all() and (goals <= HI).all()
    assert (goals[:, UNUSED] == start_unused).all()
