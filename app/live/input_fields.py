"""The input sources and the arbiter's live settings, defined once.

Kept apart from :mod:`app.live.input_arbiter` (which needs the controller, hence
numpy) so that ``serve``'s option parser can read the choices without heavy imports.
"""

from __future__ import annotations

from typing import Literal, get_args

from app.core.fields import FieldSpec, FieldTable

__all__ = ["InputSource", "ExternalSource", "INPUT_SOURCES", "EXTERNAL_SOURCES", "INPUT_FIELDS"]

ExternalSource = Literal["browser", "api"]
"""Sources whose input is posted by a client (the input page, an HTTP/WebSocket client)."""
InputSource = Literal["sim", ExternalSource, "emg"]
"""Every source: the simulated user, the external ones, EMG."""
INPUT_SOURCES: tuple[str, ...] = get_args(InputSource)
EXTERNAL_SOURCES: tuple[str, ...] = get_args(ExternalSource)

INPUT_FIELDS = FieldTable((
    FieldSpec("input_source", str, choices=INPUT_SOURCES,
              doc="who drives the arm: sim (the simulated user), browser (the input page), api (HTTP), "
                  "emg (only when serve was given an EMG calibration)"),
    FieldSpec("input_timeout_s", float, lo=0.0, hi=5.0, lo_open=True, step=0.05,
              doc="deadman: external input older than this is signal 0"),
))
"""The arbiter's live settings (range and choices; see :mod:`app.core.fields`)."""
