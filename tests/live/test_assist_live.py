"""The assistance in the live service: ``serve --assist`` (refused before anything starts),
the loop keeping its choice across task and backend changes, the recording naming it,
and the snapshot carrying what it does (strength, confidence, horizon, target).

The loop runs no thread: each test ticks it on a simulated clock."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.control.assist import select_assist
from app.core.clock import SimClock
from app.live.loop import ControlLoop, LoopConfig
from app.live.serve_options import add_serve_arguments, loop_config, validate_assist_args
from app.live.settings import apply_settings

REPO = Path(__file__).resolve().parents[2]


def _parse(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_serve_arguments(p)
    return p.parse_args(list(argv))


def _loop(clock: SimClock, **kw: object) -> ControlLoop:
    return ControlLoop(LoopConfig(task="waypoints", **kw), clock=clock, sleep=clock.advance)  # type: ignore[arg-type]


def _tick_until(loop: ControlLoop, clock: SimClock, cond: object, max_ticks: int = 900) -> None:
    for _ in range(max_ticks):
        loop.tick()
        clock.advance(1.0 / loop.session.control.rate_hz)
        if cond():  # type: ignore[operator]
            return
    raise AssertionError("condition not met")


# -- serve --assist ------------------------------------------------------------------------

@pytest.mark.parametrize("argv, words", [
    (["--assist", "bogus"], "unknown assist 'bogus'"),
    (["--assist", "confidence", "--assist-param", "gain=9"], "gain must be in [0, 4], got 9"),
    (["--assist", "confidence", "--assist-param", "nope=1"], "no parameter(s) ['nope']"),
    (["--assist", "confidence", "--assist-param", "gain=nan"], "gain must be a finite number"),
    (["--assist", "paper", "--assist-param", "gain=1"], "its parameters: none"),
    (["--assist-param", "gain"], "--assist-param needs NAME=VALUE"),
    (["--assist", "blend", "--assist-param", "gain=x"], "'x' is not a number"),
])
def test_serve_refuses_a_bad_assistance_in_one_line(argv: list[str], words: str) -> None:
    problem = validate_assist_args(_parse(*argv))
    assert problem is not None and words in problem and "--assist" in problem, problem


def test_serve_assist_builds_the_loop_config() -> None:
    assert validate_assist_args(_parse()) is None
    assert loop_config(_parse()).assist == select_assist("paper")  # the reproduction default
    cfg = loop_config(_parse("--assist", "recommended", "--assist-param", "gain=2"))
    assert cfg.assist == select_assist("recommended", {"gain": 2.0})


def test_serve_with_a_bad_assistance_exits_2_before_starting() -> None:
    r = subprocess.run([sys.executable, "-m", "app", "serve", "--checkpoint", "none", "--record-dir", "none",
                        "--assist", "confidence", "--assist-param", "threshold=2"],
                       cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --assist: ") and "threshold" in lines[0], r.stderr
    assert r.stdout == ""  # nothing started


# -- the loop keeps it ------------------------------------------------------------------------

def test_the_loop_starts_with_the_configured_assistance_and_keeps_a_change(tmp_path: Path) -> None:
    clock = SimClock()
    loop = _loop(clock, assist=select_assist("blend", {"gain": 2.0}), record_dir=tmp_path)
    try:
        assert loop.session.assist.selection == select_assist("blend", {"gain": 2.0})
        apply_settings(loop, {"assist": "multiscale", "assist_params": {"h_max_steps": 60.0}})
        chosen = select_assist("multiscale", {"h_max_steps": 60.0})
        assert loop.session.assist.selection == chosen and loop.config.assist == chosen
        loop.call(lambda: loop.set_task("maze"))  # a new session ...
        assert loop.session.task.name == "maze" and loop.session.assist.selection == chosen  # ... same assistance
        for _ in range(3):  # (AssistHook.prepare_load refuses a bank that never stepped: its v_old is NaN)
            loop.tick()
            clock.advance(1 / 30)
        loop.call(lambda: loop.set_backend("sim"))
        assert loop.session.assist.selection == chosen
        # Each new recording says at its start which assistance runs.
        assert loop.recorder is not None and loop.recorder.flush()
        start = [json.loads(line) for line in (loop.recorder.folder / "events.jsonl").read_text().splitlines()
                 if '"start"' in line]
        assert start and start[0]["data"]["assist"] == chosen.to_dict()
    finally:
        loop.stop()


# -- the snapshot ---------------------------------------------------------------------------------

def test_paper_snapshot_assists_the_unattended_joint_fully_at_the_gvf_horizon() -> None:
    clock = SimClock()
    loop = _loop(clock, auto_dpcc_after=0)  # DPCC from the start
    try:
        v0 = loop.snapshot.assist
        assert v0 is not None and v0.name == "paper" and v0.strength == (0.0, 0.0)
        _tick_until(loop, clock, lambda: loop.snapshot.dpcc_engaged)
        snap = loop.snapshot
        view = snap.assist
        assert view is not None
        att = snap.attended_index
        other = 1 - att
        assert view.strength[att] == 0.0 and view.strength[other] == 1.0
        assert view.confidence is None and view.target_rad is None  # paper has neither
        assert view.horizon_steps[other] == pytest.approx(20.0) and view.horizon_s[other] == pytest.approx(20 / 30)
        assert view.ghost_rad == snap.prediction_rad  # the ghost is the raw prediction
    finally:
        loop.stop()


def test_a_strategy_snapshot_carries_its_output_and_the_ghost_goes_to_its_target() -> None:
    clock = SimClock()
    # multiscale assists from the start (its weights need no learned confidence to be non-zero).
    loop = _loop(clock, auto_dpcc_after=0, assist=select_assist("multiscale"))
    try:
        def assisting() -> bool:
            v = loop.snapshot.assist
            return v is not None and max(v.strength) > 0
        _tick_until(loop, clock, assisting)
        snap = loop.snapshot
        view, out = snap.assist, loop.session.assist.output
        assert view is not None and out is not None
        np.testing.assert_allclose(view.strength, out.strength)
        np.testing.assert_allclose(view.horizon_steps, out.horizon_steps)
        np.testing.assert_allclose(view.horizon_s, np.asarray(out.horizon_steps) / 30.0)
        assert view.confidence is not None and view.target_rad is not None
        np.testing.assert_allclose(view.confidence, out.confidence)
        np.testing.assert_allclose(view.target_rad, out.target_rad)
        j = int(np.argmax(view.strength))
        assert j != snap.attended_index and 0 < view.strength[j] <= 1 and view.horizon_steps[j] > 0
        assert view.ghost_rad[j] == view.target_rad[j] != snap.prediction_rad[j]
        assert view.ghost_rad[snap.attended_index] == snap.prediction_rad[snap.attended_index]
        # In the JSON of /api/state as well.
        d = snap.to_dict()["assist"]
        assert d["strategy"] == "multiscale" and d["strength"][j] == view.strength[j]
    finally:
        loop.stop()


def test_a_resting_user_shows_no_assistance_and_the_raw_prediction() -> None:
    clock = SimClock()
    loop = _loop(clock, auto_dpcc_after=0, assist=select_assist("blend"), input_source="api")
    try:
        for _ in range(5):  # no input: the gate stays closed
            loop.tick()
            clock.advance(1 / 30)
        view = loop.snapshot.assist
        assert view is not None and not loop.snapshot.dpcc_engaged
        assert view.strength == (0.0, 0.0) and view.confidence == (0.0, 0.0) and view.horizon_steps == (0.0, 0.0)
        assert view.ghost_rad == loop.snapshot.prediction_rad
    finally:
        loop.stop()
