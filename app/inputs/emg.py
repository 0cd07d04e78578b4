"""EMG as a TPC user's input: the seed paper's signal chain.

Sherstan et al. (2015), sec. III-B: "The proportional signal was generated
using EMG recorded from two sites ... (each thresholded and normalized) at
200 Hz, calculating the mean absolute value of those signals over a 10-sample
sliding window and then taking the difference. The toggle signal was produced
using a third EMG signal." Per channel ``c`` and sample ``t``:

    MAV_t^c   = (1/N) sum_{i=0}^{N-1} |x_{t-i}^c|                       (N = 10)
    l_t^c     = clip((MAV_t^c - Smin^c) / (Smax^c - Smin^c), 0, 1)       (threshold, normalise)
    u_t       = clip(l_t^A - l_t^B, -1, 1)                               (the signal)

and a toggle when the third site's level rises through ``toggle_on``: once per
burst (it re-arms only after falling below ``toggle_off``) and not again within
``refractory_s``. Or, with ``toggle_mode="cocontraction"``, when sites A and B
both rise through ``cocontraction_on`` within ``cocontraction_window_s`` of
each other (about 150 ms, as in the lab's brachIOplexus); the signal is then 0
until both relax, so the co-contraction does not move the joint.

Smin/Smax come from :func:`calibrate`: record the user at rest, then at maximum
contraction of each site; Smin sits just above the rest level (a margin over a
high percentile of the rest MAV) and Smax at a fraction of the maximum.

Pieces: :class:`EmgDecoder` (pure: sample chunks in, (signal, toggle) out at the
control rate), sources (:class:`LslEmgSource` pulls an LSL inlet on a thread;
:class:`app.emulators.emg_outlet.SyntheticEmgStream` is a pure one for tests)
and :class:`EmgInput` (source + decoder + deadman: a stream that stops for
``timeout_s`` gives signal 0).
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal, NamedTuple, Protocol

import numpy as np

from app.control.controller import UserInput

__all__ = [
    "EmgCalibration", "EmgDecoderConfig", "EmgDecoder", "EmgOutput", "EmgSource", "EmgInput",
    "LslEmgSource", "calibrate", "mean_absolute_value", "normalise", "record",
]


# -- calibration ------------------------------------------------------------------------
@dataclass(frozen=True)
class EmgCalibration:
    """Per-channel threshold ``s_min`` and saturation ``s_max`` of the MAV."""

    s_min: tuple[float, ...]
    s_max: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "s_min", tuple(float(x) for x in self.s_min))
        object.__setattr__(self, "s_max", tuple(float(x) for x in self.s_max))
        if len(self.s_min) != len(self.s_max) or not self.s_min:
            raise ValueError("s_min and s_max need one value per channel")
        for c, (lo, hi) in enumerate(zip(self.s_min, self.s_max, strict=True)):
            if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo < hi):
                raise ValueError(f"channel {c}: need 0 <= s_min < s_max, got {lo}, {hi}")

    @property
    def n_channels(self) -> int:
        return len(self.s_min)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> EmgCalibration:
        d = json.loads(Path(path).read_text())
        return cls(tuple(d["s_min"]), tuple(d["s_max"]))


def mean_absolute_value(x: np.ndarray, window: int = 10) -> np.ndarray:
    """Sliding MAV over ``window`` samples of (n, channels) ``x``: (n - window + 1, channels)."""
    a = np.abs(np.asarray(x, dtype=np.float64))
    if a.shape[0] < window:
        return np.zeros((0, a.shape[1]))
    c = np.concatenate([np.zeros((1, a.shape[1])), np.cumsum(a, axis=0)])
    return (c[window:] - c[:-window]) / window


def normalise(mav: np.ndarray, cal: EmgCalibration) -> np.ndarray:
    """Threshold and normalise MAV values: 0 at or below Smin, 1 at or above Smax."""
    lo, hi = np.array(cal.s_min), np.array(cal.s_max)
    return np.clip((np.asarray(mav) - lo) / (hi - lo), 0.0, 1.0)


def calibrate(rest: np.ndarray, contraction: np.ndarray, *, window: int = 10,
              rest_percentile: float = 99.0, rest_margin: float = 1.2,
              max_percentile: float = 99.0, max_fraction: float = 0.7) -> EmgCalibration:
    """Smin/Smax from raw recordings (n, channels) at rest and at maximum contraction.

    ``contraction`` may hold each site's maximum contraction in turn: the
    statistics are per channel. ``Smin = rest_margin * P_rest`` (P = the
    ``rest_percentile`` of the rest MAV: just above rest), ``Smax = max_fraction
    * P_max`` (so a comfortable, not maximal, effort gives full signal).
    """
    m_rest = mean_absolute_value(rest, window)
    m_max = mean_absolute_value(contraction, window)
    if not len(m_rest) or not len(m_max):
        raise ValueError(f"each recording needs at least {window} samples")
    s_min = rest_margin * np.percentile(m_rest, rest_percentile, axis=0)
    s_max = max_fraction * np.percentile(m_max, max_percentile, axis=0)
    for c in range(len(s_min)):
        if not s_max[c] > s_min[c]:
            raise ValueError(f"channel {c}: contraction ({s_max[c]:.4g}) not above rest ({s_min[c]:.4g}); "
                             "check the electrode or record again")
    return EmgCalibration(tuple(s_min), tuple(s_max))


# -- decoding ---------------------------------------------------------------------------
@dataclass(frozen=True)
class EmgDecoderConfig:
    """Which channel does what, and the toggle detector's settings."""

    sample_rate_hz: float = 200.0
    """The stream's rate (the paper: 200 Hz); the detector's times are in samples of it."""
    window: int = 10
    """MAV window in samples (the paper: 10)."""
    site_a: int = 0
    """Channel whose contraction gives a positive signal."""
    site_b: int = 1
    """Channel whose contraction gives a negative signal."""
    toggle_site: int | None = 2
    """Channel that toggles (``toggle_mode="site"``)."""
    toggle_mode: Literal["site", "cocontraction"] = "site"
    toggle_on: float = 0.5
    """Normalised level of the toggle site that fires a toggle."""
    toggle_off: float = 0.2
    """Level below which a site counts as relaxed (re-arms the detector)."""
    refractory_s: float = 0.3
    """No second toggle within this time of one."""
    cocontraction_on: float = 0.3
    """Level both sites must reach for a co-contraction."""
    cocontraction_window_s: float = 0.15
    """Both onsets within this time of each other make a co-contraction."""

    def __post_init__(self) -> None:
        if self.toggle_mode not in ("site", "cocontraction"):
            raise ValueError(f"toggle_mode must be 'site' or 'cocontraction', got {self.toggle_mode!r}")
        if self.toggle_mode == "site" and self.toggle_site is None:
            raise ValueError("toggle_mode 'site' needs a toggle_site")
        if not 0.0 <= self.toggle_off < self.toggle_on <= 1.0:
            raise ValueError("need 0 <= toggle_off < toggle_on <= 1")
        if not self.toggle_off < self.cocontraction_on <= 1.0:
            raise ValueError("need toggle_off < cocontraction_on <= 1")
        if self.window < 1 or self.sample_rate_hz <= 0:
            raise ValueError("window and sample_rate_hz must be positive")

    def channels(self) -> list[int]:
        used = [self.site_a, self.site_b]
        return used + ([self.toggle_site] if self.toggle_mode == "site" and self.toggle_site is not None else [])


class EmgOutput(NamedTuple):
    signal: float
    """u in [-1, 1]."""
    toggle: bool
    levels: np.ndarray
    """Normalised level of every channel at the latest sample."""


class EmgDecoder:
    """The chain of the module docstring, fed chunks of raw samples (pure: no clock, no I/O)."""

    def __init__(self, calibration: EmgCalibration, config: EmgDecoderConfig = EmgDecoderConfig()) -> None:
        bad = [c for c in config.channels() if not 0 <= c < calibration.n_channels]
        if bad:
            raise ValueError(f"channel(s) {bad} not in the calibration's {calibration.n_channels} channels")
        self.cal = calibration
        self.config = config
        self._lo = np.array(calibration.s_min)
        self._span = np.array(calibration.s_max) - self._lo
        self.reset()

    def reset(self) -> None:
        n, w = self.cal.n_channels, self.config.window
        self._tail = np.zeros((w - 1, n))
        self.levels = np.zeros(n)
        self.samples = 0
        self.pending_toggles = 0
        self.toggles = 0
        self._armed = True
        self._last_toggle = -np.inf
        self._onset: list[float | None] = [None, None]  # co-contraction: onset time of sites A and B
        self._suppress = False

    def push(self, samples: np.ndarray) -> None:
        """Process raw samples, (n, channels)."""
        x = np.asarray(samples, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.cal.n_channels:
            raise ValueError(f"expected (n, {self.cal.n_channels}) samples, got shape {x.shape}")
        if not len(x):
            return
        x = np.where(np.isfinite(x), x, 0.0)
        a = np.concatenate([self._tail, np.abs(x)])
        w = self.config.window
        c = np.concatenate([np.zeros((1, a.shape[1])), np.cumsum(a, axis=0)])
        mav = (c[w:] - c[:-w]) / w
        if w > 1:
            self._tail = a[-(w - 1):]
        lv = np.clip((mav - self._lo) / self._span, 0.0, 1.0)
        t0 = self.samples
        self.samples += len(x)
        if self.config.toggle_mode == "site":
            self._detect_site(lv[:, self.config.toggle_site], t0)
        else:
            self._detect_cocontraction(lv[:, self.config.site_a], lv[:, self.config.site_b], t0)
        self.levels = lv[-1]

    def _fire(self, t_s: float) -> None:
        if t_s - self._last_toggle >= self.config.refractory_s:
            self._last_toggle = t_s
            self.pending_toggles += 1
            self.toggles += 1

    def _detect_site(self, lv: np.ndarray, t0: int) -> None:
        cfg = self.config
        k, n = 0, len(lv)
        while k < n:  # jump from one state change to the next
            if self._armed:
                hits = np.flatnonzero(lv[k:] >= cfg.toggle_on)
                if not hits.size:
                    return
                k += int(hits[0])
                self._armed = False  # this burst is used up, even if refractory blocks it
                self._fire((t0 + k) / cfg.sample_rate_hz)
            else:
                hits = np.flatnonzero(lv[k:] <= cfg.toggle_off)
                if not hits.size:
                    return
                k += int(hits[0])
                self._armed = True

    def _detect_cocontraction(self, la: np.ndarray, lb: np.ndarray, t0: int) -> None:
        cfg = self.config
        rate = cfg.sample_rate_hz
        for k in range(len(la)):
            t = (t0 + k) / rate
            for i, lvl in enumerate((la[k], lb[k])):
                if lvl >= cfg.cocontraction_on and self._onset[i] is None:
                    self._onset[i] = t
                elif lvl <= cfg.toggle_off:
                    self._onset[i] = None
            a, b = self._onset
            if self._armed and a is not None and b is not None and abs(a - b) <= cfg.cocontraction_window_s:
                self._armed = False
                self._suppress = True
                self._fire(t)
            elif not self._armed and a is None and b is None:
                self._armed = True
                self._suppress = False

    def output(self) -> EmgOutput:
        """The signal at the latest sample and whether a toggle fired (one per call)."""
        cfg = self.config
        lv = self.levels
        u = 0.0 if self._suppress else float(np.clip(lv[cfg.site_a] - lv[cfg.site_b], -1.0, 1.0))
        toggle = self.pending_toggles > 0
        if toggle:
            self.pending_toggles -= 1
        return EmgOutput(u, toggle, lv.copy())

    def step(self, samples: np.ndarray) -> EmgOutput:
        """:meth:`push` then :meth:`output`: one control step."""
        self.push(samples)
        return self.output()


# -- sources ----------------------------------------------------------------------------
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


def _calibrate_cli(argv: Sequence[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m app.inputs.emg",
                                description="Calibrate EMG thresholds (Smin/Smax) from an LSL stream.")
    p.add_argument("--stream", default=None, help="LSL stream name (default: the first of type EMG)")
    p.add_argument("--rest", type=float, default=5.0, help="seconds of rest to record")
    p.add_argument("--contraction", type=float, default=5.0, help="seconds per site of maximum contraction")
    p.add_argument("--sites", type=int, default=3, help="how many sites to contract in turn")
    p.add_argument("--out", default="emg_calibration.json")
    a = p.parse_args(argv)
    src = LslEmgSource(name=a.stream)
    try:
        input(f"Stream {src.name!r}: {src.n_channels} channels at {src.sample_rate_hz:g} Hz. "
              f"Relax completely, then press Enter ({a.rest:g} s)...")
        rest = record(src, a.rest)
        parts = []
        for site in range(a.sites):
            input(f"Contract site {site} as hard as you can, then press Enter ({a.contraction:g} s)...")
            parts.append(record(src, a.contraction))
        cal = calibrate(rest, np.concatenate(parts))
    finally:
        src.close()
    cal.save(a.out)
    print(f"saved {a.out}: s_min {cal.s_min}, s_max {cal.s_max}")
    return 0


if __name__ == "__main__":
    raise SystemExit(_calibrate_cli())
