"""The input arbiter: only the selected source drives, the deadman, toggles once each."""

from __future__ import annotations

import math

import pytest

from app.control.controller import UserInput
from app.live.input_arbiter import INPUT_SOURCES, InputArbiter


def _never() -> UserInput:
    raise AssertionError("the simulated user was asked although it does not drive")


def test_external_input_is_used_until_it_is_older_than_the_timeout() -> None:
    arb = InputArbiter("api", 0.2)
    assert arb.post(0.5, False, "api", now_s=10.0)
    assert arb.read(10.1, sim=_never) == (UserInput(0.5, False), pytest.approx(0.1))
    assert arb.read(10.2, sim=_never)[0].signal == 0.5  # exactly the timeout: still used
    inp, age = arb.read(10.21, sim=_never)
    assert inp.signal == 0.0 and age == pytest.approx(0.21)  # older: signal 0 (the arm holds)


def test_input_from_another_source_is_refused_and_release_stops_at_once() -> None:
    arb = InputArbiter("browser", 5.0)
    assert not arb.post(1.0, True, "api", now_s=0.0)
    assert arb.read(0.0, sim=_never)[0] == UserInput(0.0, False)
    arb.post(1.0, False, "browser", now_s=0.0)
    arb.release("api")  # another source's release changes nothing
    assert arb.read(0.01, sim=_never)[0].signal == 1.0
    arb.release("browser")
    assert arb.read(0.02, sim=_never) == (UserInput(0.0, False), None)


def test_toggles_are_delivered_once_each_and_signals_are_clipped() -> None:
    arb = InputArbiter("api", 1.0)
    arb.post(3.0, True, "api", now_s=0.0)
    arb.post(math.nan, True, "api", now_s=0.0)
    a, b, c = (arb.read(0.0, sim=_never)[0] for _ in range(3))
    assert (a.toggle, b.toggle, c.toggle) == (True, True, False)
    assert a.signal == 0.0  # the NaN (latest) became 0
    arb.post(-7.0, False, "api", now_s=0.0)
    assert arb.read(0.0, sim=_never)[0].signal == -1.0


def test_sim_and_emg_sources() -> None:
    arb = InputArbiter("sim", 0.2)
    assert arb.read(0.0, sim=lambda: UserInput(0.3, True)) == (UserInput(0.3, True), None)
    arb.source = "emg"
    emg = type("E", (), {"act": lambda self: UserInput(0.7, False), "age_s": 0.01})()
    assert arb.read(0.0, sim=_never, emg=emg) == (UserInput(0.7, False), 0.01)
    assert arb.read(0.0, sim=_never, emg=emg, emg_busy=True) == (UserInput(0.0, False), None)  # calibrating
    assert arb.read(0.0, sim=_never, emg=None)[0] == UserInput(0.0, False)


def test_bad_source_or_timeout_is_refused() -> None:
    assert INPUT_SOURCES == ("sim", "browser", "api", "emg")
    with pytest.raises(ValueError, match="input_source must be one of"):
        InputArbiter("keyboard", 0.2)
    with pytest.raises(ValueError, match=r"input_timeout_s must be in \(0, 5\]"):
        InputArbiter("api", 0.0)
