"""The EMG calibration routine of the live loop, as a small state machine.

The paper's calibration: record the EMG ``rest`` (relaxed), then ``contraction``
(each site at maximum contraction in turn); from the two recordings
:func:`app.inputs.emg.calibrate` computes each channel's Smin/Smax. States:

* idle (``recording`` None): nothing is being recorded;
* recording a phase: :meth:`EmgCalibration.tick` collects the samples that arrived
  since the last tick until the phase's time is up; then the phase is done;
* both phases done: the new calibration replaces the decoder's, is saved over the
  calibration file (if there is one) and the routine is idle again with nothing
  recorded. A calibration that cannot be computed (e.g. no contraction above rest)
  is reported in ``state["error"]`` and the old one stays.

While a phase records, EMG does not drive the arm (:attr:`EmgCalibration.busy`).
Everything here runs on the loop thread; :attr:`EmgCalibration.state` is replaced,
never mutated, so other threads may read it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, get_args

import numpy as np

from app.core.fields import FieldSpec, FieldTable

if TYPE_CHECKING:
    from app.live.loop_config import LoopConfig

__all__ = ["EmgCalibration", "EmgPhase", "PHASES", "EMG_CALIBRATION_FIELDS", "LoopEmg", "open_emg"]

EmgPhase = Literal["rest", "contraction"]
PHASES: tuple[str, ...] = get_args(EmgPhase)

EMG_CALIBRATION_FIELDS = FieldTable((
    FieldSpec("phase", str, choices=PHASES, doc="rest (relaxed), then contraction (each site at maximum in turn)"),
    FieldSpec("seconds", float, lo=0.5, hi=30.0, doc="how long the phase records (s)"),
))
"""What one calibration request may ask for (used by the routine and the API schema)."""


class EmgCalibration:
    """Records the two calibration phases from ``emg`` (an :class:`app.inputs.emg.EmgInput`)."""

    def __init__(self, emg: Any, save_to: Path | None = None) -> None:
        self.emg = emg
        self.save_to = save_to
        self._current: dict[str, Any] | None = None
        self._recorded: dict[str, np.ndarray] = {}
        self.state: dict[str, Any] = {"recording": None, "done": []}
        """Progress for the API and dashboard: ``recording`` (phase or None), ``done``
        (phases recorded), and after both ``calibration`` (s_min, s_max) or ``error``."""

    @property
    def busy(self) -> bool:
        """A phase is being recorded (EMG must not drive the arm)."""
        return self._current is not None

    def start(self, phase: str, seconds: float, now_s: float) -> None:
        """Record ``seconds`` of EMG for ``phase`` from now (ValueError for a bad phase or duration)."""
        EMG_CALIBRATION_FIELDS.check("phase", phase)  # ValueError naming the field
        EMG_CALIBRATION_FIELDS.check("seconds", seconds)
        self.emg.source.pull()  # start from fresh samples
        self._current = {"phase": phase, "until": now_s + seconds, "chunks": []}
        self.state = {"recording": phase, "done": sorted(self._recorded)}

    def tick(self, now_s: float) -> dict[str, Any] | None:
        """Collect this tick's samples; the new :attr:`state` when a phase has just finished
        (for the session's event log), else None."""
        cur = self._current
        if cur is None:
            return None
        cur["chunks"].append(self.emg.source.pull())
        if now_s < cur["until"]:
            return None
        from app.inputs.emg import EmgDecoder, calibrate

        chunks = [c for c in cur["chunks"] if len(c)]
        self._recorded[cur["phase"]] = np.concatenate(chunks) if chunks else np.zeros((0, 1))
        self._current = None
        state: dict[str, Any] = {"recording": None, "done": sorted(self._recorded)}
        if set(PHASES) <= set(self._recorded):
            try:
                new_cal = calibrate(self._recorded["rest"], self._recorded["contraction"],
                                    window=self.emg.decoder.config.window)
            except ValueError as e:
                state["error"] = str(e)
            else:
                self.emg.decoder = EmgDecoder(new_cal, self.emg.decoder.config)
                if self.save_to is not None:
                    new_cal.save(self.save_to)
                state["calibration"] = {"s_min": list(new_cal.s_min), "s_max": list(new_cal.s_max)}
                self._recorded.clear()
                state["done"] = []
        self.state = state
        return dict(state)


class LoopEmg:
    """The loop's EMG: its input (None when none is configured) and the calibration routine.

    Every method runs on the loop thread; :attr:`state` may be read from any."""

    _NONE = "no EMG input configured (serve --emg-calibration ...)"

    def __init__(self, emg: Any | None, save_to: Path | None = None) -> None:
        self.input = emg
        """An :class:`app.inputs.emg.EmgInput`, or None."""
        self.calibration = None if emg is None else EmgCalibration(emg, save_to)

    @property
    def state(self) -> dict[str, Any]:
        """Progress of the calibration routine (for the API and dashboard)."""
        return {"recording": None, "done": []} if self.calibration is None else self.calibration.state

    def select(self) -> None:
        """EMG becomes the input source: stale buffered samples are dropped (ValueError: no EMG)."""
        if self.input is None:
            raise ValueError(self._NONE)
        self.input.source.pull()
        self.input.decoder.reset()

    def start_calibration(self, phase: str, seconds: float, now_s: float) -> None:
        """Record ``seconds`` of one phase from ``now_s`` (ValueError: no EMG, a bad phase or duration)."""
        if self.calibration is None:
            raise ValueError(self._NONE)
        self.calibration.start(phase, seconds, now_s)

    def tick(self, now_s: float) -> tuple[dict[str, Any] | None, bool]:
        """(the new state when a phase has just finished, else None; whether a phase records:
        then EMG must not drive the arm)."""
        if self.calibration is None:
            return None, False
        return self.calibration.tick(now_s), self.calibration.busy

    def close(self) -> None:
        if self.input is not None:
            self.input.close()


def open_emg(config: LoopConfig) -> Any:
    """The EMG input ``config`` asks for: its calibration file, an LSL stream (``emg_stream``,
    or the first of type EMG) and the paper's decoding chain (needs ``pip install -e '.[emg]'``)."""
    from app.inputs.emg import EmgCalibration as Calibration
    from app.inputs.emg import EmgDecoder, EmgDecoderConfig, EmgInput, LslEmgSource

    if config.emg_calibration is None:
        raise ValueError("no EMG calibration file given (emg_calibration)")
    cal = Calibration.load(config.emg_calibration)
    src = LslEmgSource(name=config.emg_stream)
    dec = EmgDecoder(cal, EmgDecoderConfig(sample_rate_hz=src.sample_rate_hz,
                                           toggle_mode=config.emg_toggle))  # type: ignore[arg-type]
    return EmgInput(src, dec, timeout_s=config.input_timeout_s)
