"""Where raw EMG comes from, and EMG as the loop's user input.

:class:`EmgSource` is the interface (new samples on every pull); :class:`LslEmgSource`
pulls a Lab Streaming Layer inlet on its own thread; :class:`EmgInput` joins a source
and an :class:`~app.inputs.emg.decoder.EmgDecoder` with a deadman (no samples for
``timeout_s``: signal 0); :func:`record` collects raw samples for calibration.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Protocol

import numpy as np

from app.control.controller import UserInput
from app.inputs.emg.decoder import EmgDecoder

__all__ = ["EmgSource", "LslEmgSource", "EmgInput", "record"]


class EmgSource(Protocol):
    """Where raw EMG comes from: new samples on every pull."""

    n_channels: int
    sample_rate_hz: float

    def pull(self) -> np.ndarray:
        """All samples that arrived since the last pull, (n, channels); n may be 0."""
        ...

    def close(self) -> None: ...


class LslEmgSource:
    """An LSL inlet pulled on its own thread (needs ``pylsl``, which bundles liblsl).

    Resolves a stream by ``name`` (or the first of ``stream_type``); keeps at
    most ``max_buffer_s`` of samples between pulls (older ones are dropped and
    counted: a stalled control loop must not act on old muscle activity).
    """

    def __init__(self, *, name: str | None = None, stream_type: str = "EMG", resolve_timeout_s: float = 5.0,
                 max_buffer_s: float = 1.0) -> None:
        try:
            import pylsl
        except ImportError:
            raise RuntimeError("the LSL EMG source needs pylsl: pip install pylsl") from None
        prop, value = ("name", name) if name else ("type", stream_type)
        found = pylsl.resolve_byprop(prop, value, timeout=resolve_timeout_s)
        if not found:
            raise RuntimeError(f"no LSL stream with {prop}={value!r} found within {resolve_timeout_s} s")
        info = found[0]
        self.name = info.name()
        self.n_channels = info.channel_count()
        self.sample_rate_hz = info.nominal_srate()
        if self.sample_rate_hz <= 0:
            raise RuntimeError(f"LSL stream {self.name!r} has no nominal rate; the MAV window needs one")
        self._inlet = pylsl.StreamInlet(info, max_buflen=max(1, int(np.ceil(max_buffer_s))))
        self._inlet.open_stream(timeout=resolve_timeout_s)
        self._chunks: deque[np.ndarray] = deque()
        self._buffered = 0
        self._max = int(max_buffer_s * self.sample_rate_hz)
        self.dropped = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lsl-emg", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self._inlet.pull_chunk(timeout=0.05)
            except Exception:  # the stream was lost: the deadman in EmgInput takes over
                time.sleep(0.05)
                continue
            if not data:
                continue
            x = np.asarray(data, dtype=np.float64).reshape(-1, self.n_channels)
            with self._lock:
                self._chunks.append(x)
                self._buffered += len(x)
                while self._buffered > self._max and len(self._chunks) > 1:
                    old = self._chunks.popleft()
                    self._buffered -= len(old)
                    self.dropped += len(old)

    def pull(self) -> np.ndarray:
        with self._lock:
            chunks = list(self._chunks)
            self._chunks.clear()
            self._buffered = 0
        return np.concatenate(chunks) if chunks else np.zeros((0, self.n_channels))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._inlet.close_stream()


class EmgInput:
    """A source and a decoder as the loop's user input, with a deadman.

    :meth:`act` pulls what arrived, decodes it and returns the
    :class:`UserInput` for this step; when no sample arrived for ``timeout_s``
    the signal is 0 (the arm holds) until samples flow again.
    """

    def __init__(self, source: EmgSource, decoder: EmgDecoder, *, timeout_s: float = 0.2,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if source.n_channels != decoder.cal.n_channels:
            raise ValueError(f"source has {source.n_channels} channels, calibration {decoder.cal.n_channels}")
        if abs(source.sample_rate_hz - decoder.config.sample_rate_hz) > 1e-6 * source.sample_rate_hz:
            raise ValueError(f"source runs at {source.sample_rate_hz} Hz, decoder is set for "
                             f"{decoder.config.sample_rate_hz} Hz")
        self.source = source
        self.decoder = decoder
        self.timeout_s = float(timeout_s)
        self._clock = clock
        self._last_sample_t: float | None = None

    @property
    def age_s(self) -> float | None:
        """Time since samples last arrived (None: never)."""
        return None if self._last_sample_t is None else self._clock() - self._last_sample_t

    def act(self) -> UserInput:
        x = self.source.pull()
        if len(x):
            self._last_sample_t = self._clock()
        out = self.decoder.step(x)
        age = self.age_s
        if age is None or age > self.timeout_s:
            return UserInput(0.0, False)
        return UserInput(out.signal, out.toggle)

    def close(self) -> None:
        self.source.close()


def record(source: EmgSource, duration_s: float, *, sleep: Callable[[float], None] = time.sleep,
           clock: Callable[[], float] = time.monotonic) -> np.ndarray:
    """Collect ``duration_s`` of raw samples from ``source`` (for :func:`calibrate`)."""
    source.pull()  # drop what was waiting: the recording starts now
    chunks: list[np.ndarray] = []
    t_end = clock() + duration_s
    while clock() < t_end:
        sleep(0.02)
        chunks.append(source.pull())
    chunks.append(source.pull())
    return np.concatenate(chunks)
