"""The EMG input source wired into the loop: bursts drive the attended joint."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.emulators.emg_outlet import Burst, SyntheticEmg, SyntheticEmgStream
from app.inputs.emg import EmgCalibration, EmgDecoder, EmgDecoderConfig, EmgInput
from app.live.loop import ControlLoop, LoopConfig
from app.live.settings import SettingsError, apply_settings


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


def _emg_loop(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, gen: SyntheticEmg) -> tuple[ControlLoop, _Clock]:
    """A loop on a test clock with EMG as its input: ``gen``'s samples through the paper's chain."""
    clock = _Clock()
    stream = SyntheticEmgStream(gen, clock=clock.now)
    EmgCalibration(s_min=(0.05, 0.05, 0.05), s_max=(0.35, 0.35, 0.35)).save(tmp_path / "cal.json")
    monkeypatch.setattr(ControlLoop, "_make_emg", staticmethod(
        lambda cfg: EmgInput(stream, EmgDecoder(EmgCalibration.load(cfg.emg_calibration), EmgDecoderConfig()),
                             clock=clock.now)))
    loop = ControlLoop(LoopConfig(task="waypoints", input_source="emg", emg_calibration=tmp_path / "cal.json"),
                       clock=clock, sleep=lambda s: None)
    return loop, clock


def test_emg_source_moves_the_attended_joint_and_toggles(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Site A contracts from 0.5 s to 1.5 s (positive signal), the toggle site at 2 s.
    gen = SyntheticEmg(3, 200.0, bursts=[Burst(0, 0.5, 1.0, 0.5), Burst(2, 2.0, 0.3, 0.6)], seed=1)
    loop, clock = _emg_loop(tmp_path, monkeypatch, gen)
    j = loop.session.state.attended
    q0 = loop.session.angles[j]
    recs = []
    for _ in range(90):  # 3 s
        recs.append(loop.tick())
        clock.t += 1 / 30
    loop.stop()
    assert max(r.signal for r in recs[20:45]) > 0.5  # during the burst on site A
    assert all(r.signal == 0.0 for r in recs[:10])  # rest
    assert loop.session.angles[j] > q0 + 0.05
    assert sum(r.toggle for r in recs) == 1  # one toggle for the one burst on the toggle site
    assert loop.session.state.attended != j


def test_selecting_emg_without_a_calibration_is_refused() -> None:
    loop = ControlLoop(LoopConfig(task="waypoints"))
    try:
        with pytest.raises(SettingsError, match="input_source"):
            apply_settings(loop, {"input_source": "emg", "k": 0.05})
        assert loop.input_source == "sim" and loop.session.control.k != 0.05  # nothing changed
    finally:
        loop.stop()
    with pytest.raises(ValueError, match="EMG calibration"):
        ControlLoop(LoopConfig(task="waypoints", input_source="emg"))


def test_calibration_routine_rest_then_contraction(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    clock = _Clock()
    bursts = [Burst(c, 1.5, 1.2, 0.8) for c in range(3)]  # every site contracts during phase 2
    stream = SyntheticEmgStream(SyntheticEmg(3, 200.0, bursts=bursts, seed=2), clock=clock.now)
    start = EmgCalibration(s_min=(0.3, 0.3, 0.3), s_max=(0.9, 0.9, 0.9))  # a poor starting calibration
    start.save(tmp_path / "cal.json")
    monkeypatch.setattr(ControlLoop, "_make_emg", staticmethod(
        lambda cfg: EmgInput(stream, EmgDecoder(EmgCalibration.load(cfg.emg_calibration), EmgDecoderConfig()),
                             clock=clock.now)))
    loop = ControlLoop(LoopConfig(task="waypoints", input_source="emg", emg_calibration=tmp_path / "cal.json"),
                       clock=clock, sleep=lambda s: None)

    def run(seconds: float) -> list:  # type: ignore[type-arg]
        out = []
        for _ in range(int(seconds * 30)):
            out.append(loop.tick())
            clock.t += 1 / 30
        return out

    loop.start_emg_calibration("rest", 1.0)
    recs = run(1.2)
    assert all(r.signal == 0.0 for r in recs)  # EMG does not drive while recording
    assert loop.emg_calibration_state["done"] == ["rest"]
    loop.start_emg_calibration("contraction", 1.5)
    run(1.7)
    state = loop.emg_calibration_state
    loop.stop()
    cal = state["calibration"]
    assert all(lo < hi for lo, hi in zip(cal["s_min"], cal["s_max"]))
    assert max(cal["s_min"]) < 0.1  # just above the rest level (rest noise 0.02)
    saved = EmgCalibration.load(tmp_path / "cal.json")
    assert saved.s_min == tuple(cal["s_min"]) and loop.emg.decoder.cal == saved
    with pytest.raises(ValueError, match="phase"):
        loop.start_emg_calibration("sleep", 1.0)


def test_a_refused_patch_leaves_the_emg_decoder_alone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Selecting EMG resets the decoder and drops buffered samples, so it must come after every
    check that can refuse the PATCH (21e8b3d: it ran before the learner's own step-size check,
    so a refused change of ``alpha`` together with ``input_source=emg`` reset a decoder the
    user was driving with)."""
    gen = SyntheticEmg(3, 200.0, bursts=[Burst(0, 0.2, 2.0, 0.5)], seed=3)  # site A held from 0.2 s
    loop, clock = _emg_loop(tmp_path, monkeypatch, gen)
    try:
        for _ in range(30):  # 1 s: the decoder has taken samples and site A's level is up
            loop.tick()
            clock.t += 1 / 30
        decoder = loop.emg.decoder
        samples, levels = decoder.samples, decoder.levels.copy()
        assert samples > 0 and levels[0] > 0.5
        alpha = loop.session.learner_settings.alpha

        def refuse(settings: object) -> None:  # the learner's own check refuses (the last one left)
            raise ValueError("alpha refused by the learner")

        monkeypatch.setattr(loop.session, "set_learner", refuse)
        clock.t += 0.1  # new samples wait in the stream: a select would drop them
        with pytest.raises(SettingsError, match="alpha"):
            apply_settings(loop, {"input_source": "emg", "alpha": 0.2})
        assert loop.emg.decoder is decoder and decoder.samples == samples
        assert (decoder.levels == levels).all(), "a refused PATCH reset the EMG decoder"
        assert loop.session.learner_settings.alpha == alpha
        monkeypatch.undo()
        rec = loop.tick()  # the waiting samples were not dropped: the signal goes on
        assert decoder.samples > samples and rec.signal > 0.5
    finally:
        loop.stop()
