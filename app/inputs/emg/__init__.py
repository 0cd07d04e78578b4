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

Pieces, one module each:

* :mod:`.calibration`: :class:`EmgCalibration` (Smin/Smax per channel, saved as
  JSON), :func:`mean_absolute_value`, :func:`normalise`, :func:`calibrate`;
* :mod:`.decoder`: :class:`EmgDecoder` (pure: sample chunks in, (signal, toggle)
  out at the control rate) and its :class:`EmgDecoderConfig`;
* :mod:`.sources`: where samples come from (:class:`LslEmgSource` pulls an LSL
  inlet on a thread; :class:`app.emulators.emg_outlet.SyntheticEmgStream` is a
  pure one for tests), :class:`EmgInput` (source + decoder + deadman: a stream
  that stops for ``timeout_s`` gives signal 0) and :func:`record`;
* ``python -m app.inputs.emg`` (:mod:`.__main__`): the calibration routine.
"""

from app.inputs.emg.calibration import EmgCalibration, calibrate, mean_absolute_value, normalise
from app.inputs.emg.decoder import EmgDecoder, EmgDecoderConfig, EmgOutput
from app.inputs.emg.sources import EmgInput, EmgSource, LslEmgSource, record

__all__ = [
    "EmgCalibration", "EmgDecoderConfig", "EmgDecoder", "EmgOutput", "EmgSource", "EmgInput",
    "LslEmgSource", "calibrate", "mean_absolute_value", "normalise", "record",
]
