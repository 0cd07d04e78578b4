"""Who drives the arm: the input arbiter of the control loop.

One input source is selected at a time (:data:`InputSource`): the simulated user
(``sim``), the browser input page (``browser``), an HTTP/WebSocket client (``api``)
or EMG (``emg``). External input (browser, api) is posted from other threads; on
the loop thread :meth:`InputArbiter.read` turns the selected source into this
step's :class:`~app.control.controller.UserInput`:

* input from a source that is not selected is refused (it never drives the arm);
* the deadman: external input older than ``timeout_s`` counts as signal 0, and a
  streaming client that goes away is released at once, so the arm holds whenever a
  client stops talking;
* toggles posted between two steps are each delivered once, one per step;
* a non-finite signal is 0 and any signal is clipped to [-1, 1].
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any

from app.control.controller import UserInput
from app.live.input_fields import EXTERNAL_SOURCES, INPUT_FIELDS, INPUT_SOURCES, ExternalSource, InputSource

__all__ = ["InputSource", "ExternalSource", "INPUT_SOURCES", "EXTERNAL_SOURCES", "INPUT_FIELDS", "InputArbiter"]


_NO_INPUT = UserInput(0.0, False)


class InputArbiter:
    """The selected input source, the latest external input and the deadman."""

    def __init__(self, source: str, timeout_s: float) -> None:
        INPUT_FIELDS.check("input_source", source)
        INPUT_FIELDS.check("input_timeout_s", timeout_s)
        self.source: str = source
        self.timeout_s = float(timeout_s)
        self._lock = threading.Lock()
        self._signal = 0.0
        self._time_s: float | None = None
        self._toggles = 0

    def post(self, signal: float, toggle: bool, source: str, now_s: float) -> bool:
        """External input (thread-safe). Returns False if ``source`` is not the selected one."""
        if source != self.source:
            return False
        s = float(signal)
        if not math.isfinite(s):
            s = 0.0
        with self._lock:
            self._signal = min(1.0, max(-1.0, s))
            self._time_s = now_s
            if toggle:
                self._toggles += 1
        return True

    def release(self, source: str) -> None:
        """A streaming client went away: its input stops driving the arm at once."""
        if source == self.source:
            with self._lock:
                self._signal = 0.0
                self._time_s = None

    def read(self, now_s: float, *, sim: Callable[[], UserInput], emg: Any = None,
             emg_busy: bool = False) -> tuple[UserInput, float | None]:
        """This step's input and its age in seconds (None: no age, e.g. the simulated user).

        ``sim()`` is asked only when the simulated user drives; ``emg`` is the EMG input
        (None: not configured), which does not drive while ``emg_busy`` (calibrating).
        """
        if self.source == "sim":
            return sim(), None
        if self.source == "emg":
            if emg is None or emg_busy:
                return _NO_INPUT, None
            return emg.act(), emg.age_s
        with self._lock:
            age = None if self._time_s is None else now_s - self._time_s
            sig = self._signal if age is not None and age <= self.timeout_s else 0.0
            tog = self._toggles > 0
            if tog:
                self._toggles -= 1
        return UserInput(sig, tog), age
