"""A checkpoint's switching strategy, restored into a running loop, stays for the sessions
the loop builds later (a task change), as a PATCH's does (issue 10)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.live.loop import ControlLoop, LoopConfig
from app.session.checkpoint import CheckpointError


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


def _loop(switching: str) -> tuple[ControlLoop, FakeClock]:
    clock = FakeClock()
    loop = ControlLoop(LoopConfig(task="corridor3", switching=switching), clock=clock, sleep=lambda s: None)
    return loop, clock


def test_a_restored_switching_strategy_survives_a_task_change(tmp_path: Path) -> None:
    a, clock = _loop("adaptive")
    for _ in range(60):
        a.tick()
        clock.t += 1 / 30
    saved = a.save_checkpoint(tmp_path / "c.npz")
    assert saved is not None
    a.stop(checkpoint=False)

    b, _ = _loop("fixed")
    b.load_checkpoint(saved)
    assert b.session.switching.name == "adaptive"
    assert b.config.switching == "adaptive"
    b.set_task("corridor3")  # a new session, built from the loop's config
    assert b.session.switching.name == "adaptive" and b.session.switching.usage is not None
    b.stop(checkpoint=False)


def test_a_refused_checkpoint_leaves_the_loop_switching_as_it_was(tmp_path: Path) -> None:
    a, clock = _loop("adaptive")
    a.tick()
    saved = a.save_checkpoint(tmp_path / "c.npz")
    assert saved is not None
    a.stop(checkpoint=False)
    with np.load(saved) as z:
        data = {k: z[k] for k in z.files}
    data["switch_w"] = np.full_like(data["switch_w"], np.nan)
    np.savez(tmp_path / "bad.npz", **data)
    b, _ = _loop("fixed")
    with pytest.raises(CheckpointError):
        b.load_checkpoint(tmp_path / "bad.npz")
    assert b.config.switching == "fixed" and b.session.switching.name == "fixed"
    b.stop(checkpoint=False)
