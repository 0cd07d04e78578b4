"""EMG sources and the EmgInput deadman: the synthetic stream on a fake clock, and a
real LSL outlet -> inlet round trip when pylsl is there."""

from __future__ import annotations

import threading
import time
import uuid

import numpy as np
import pytest

from app.emulators.emg_outlet import Burst, SyntheticEmg, SyntheticEmgStream, run_outlet
from app.inputs.emg import EmgCalibration, EmgDecoder, EmgDecoderConfig, EmgInput
from tests.waiting import poll_until

CAL = EmgCalibration((0.05,) * 3, (0.3,) * 3)


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_synthetic_stream_yields_the_samples_due_by_its_clock() -> None:
    clock = FakeClock()
    s = SyntheticEmgStream(SyntheticEmg(3, 200.0), clock)
    clock.t = 0.1
    assert s.pull().shape == (20, 3)
    assert s.pull().shape == (0, 3)
    clock.t = 0.25
    assert s.pull().shape == (30, 3)


def test_emg_input_drives_at_30_hz_and_holds_when_the_stream_stops() -> None:
    clock = FakeClock()
    gen = SyntheticEmg(3, 200.0, rest_std=0.02, bursts=[Burst(0, 0.5, 3.0, 0.5)], seed=5)
    stream = SyntheticEmgStream(gen, clock)
    inp = EmgInput(stream, EmgDecoder(CAL), timeout_s=0.2, clock=clock)
    out = []
    for k in range(1, 31 * 3):  # 3 s at 30 Hz
        clock.t = k / 30
        if 1.5 <= clock.t < 2.0:
            stream.paused = True  # the amplifier drops out mid-contraction
        else:
            stream.paused = False
        out.append((clock.t, inp.act().signal))
    t, u = np.array(out).T
    assert (u[t < 0.45] == 0).all()
    assert u[(t > 0.7) & (t < 1.5)].min() > 0.5
    # Within the timeout of the dropout the arm still moves; after it, it holds.
    assert (u[(t > 1.5 + 0.2 + 1e-9) & (t < 2.0)] == 0.0).all()
    assert u[(t > 2.1) & (t < 3.0)].min() > 0.5


def test_emg_input_refuses_a_mismatched_source() -> None:
    with pytest.raises(ValueError, match="channels"):
        EmgInput(SyntheticEmgStream(SyntheticEmg(2, 200.0)), EmgDecoder(CAL))
    with pytest.raises(ValueError, match="Hz"):
        EmgInput(SyntheticEmgStream(SyntheticEmg(3, 1000.0)), EmgDecoder(CAL))


def test_lsl_outlet_to_inlet_round_trip() -> None:
    pylsl = pytest.importorskip("pylsl")
    del pylsl
    from app.inputs.emg import LslEmgSource

    name = f"dpcc-test-{uuid.uuid4().hex[:8]}"
    gen = SyntheticEmg(3, 200.0, rest_std=0.02, bursts=[Burst(1, 0.3, 5.0, 0.5)], seed=6)
    stop = threading.Event()
    outlet = threading.Thread(target=run_outlet, args=(gen,), kwargs={"name": name, "stop": stop.is_set},
                              daemon=True)
    outlet.start()
    try:
        src = LslEmgSource(name=name, resolve_timeout_s=5.0)
        assert (src.n_channels, src.sample_rate_hz) == (3, 200.0)
        inp = EmgInput(src, EmgDecoder(CAL, EmgDecoderConfig(sample_rate_hz=200.0)))
        signals: list[float] = []

        def held() -> bool:  # read at the control rate until the contraction has come through
            time.sleep(1 / 30)  # the consumer's own 30 Hz pace against a real-time outlet
            signals.append(inp.act().signal)
            return len(signals) >= 5 and max(signals[-5:]) < -0.5

        # Site B (channel 1) contracts from 0.3 s on (for 5 s): a strong negative signal
        # arrives and stays (five reads in a row).
        reached = poll_until(held, 10.0, every_s=0.0)
        inp.close()
    finally:
        stop.set()
        outlet.join(timeout=2.0)
    assert reached, f"no held contraction within 10 s: {signals[-10:]}"
    assert min(signals) < -0.5 and signals[-1] < -0.5
