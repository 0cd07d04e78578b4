"""The dashboard's settings widgets, kept in step with the loop.

Every change a user makes goes through :func:`app.live.settings.apply_settings`
(the one validated path, shared with the HTTP API). Choices (mode, assistance, input
source, learning, task) apply at once; a refused one is shown and the widget goes back to
the loop's value. Numeric settings are typed and apply when committed (Enter or a
pause), exactly as typed, or are refused with the reason next to the field, which
keeps the typed text (:mod:`._fields`). Settings changed elsewhere (the
API) are polled with :func:`read_settings` and written into the widgets.

Widget ranges and choices come from the settings' field tables
(:data:`app.control.settings.CONTROL_FIELDS`, ...), so a widget never offers a value
the settings path would refuse.

Writing ``handle.value`` from Python runs the widget's ``on_update`` callback at
once, in the writing thread. Programmatic writes therefore set a thread-local
flag that the callbacks check, so showing the loop's value never re-applies it
(and a user's change on another thread is never mistaken for one).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import viser
from pydantic import ValidationError

from app.control.settings import CONTROL_FIELDS
from app.live.input_arbiter import INPUT_FIELDS
from app.live.loop import ControlLoop
from app.live.settings import SETTINGS_FIELDS, SettingsError, apply_settings, read_settings
from app.tasks import available_layouts

from ._assist_panel import AssistControls
from ._fields import TypedField

__all__ = ["Controls", "describe_error"]

log = logging.getLogger(__name__)

_SPECS = {f.name: f for f in SETTINGS_FIELDS}
_MORE: tuple[tuple[str, str, str], ...] = (
    ("lambda_", "Trace decay λ", "True Online TD(λ) trace decay."),
    ("alpha", "Step size α", "Learning step size (divided by the 101 active features)."),
    ("user_speed_rad_s", "User speed (rad/s)", "Joint speed at full signal."),
    ("hold_after_toggle_s", "Hold after toggle (s)", "DPCC waits this long after a toggle."),
    ("deadband", "Signal deadband", "Signals smaller than this count as 0."),
    ("automation_speed_cap_rad_s", "Automation speed cap (rad/s)", "DPCC's joints move no faster than this."),
    ("rate_hz", "Loop rate (Hz)", "Control and learning steps per second."),
    ("input_timeout_s", "Input timeout (s)", "External input older than this counts as 0 (the arm holds)."),
)
"""The numeric settings in the collapsed "More settings" folder (k and γ are on top)."""

#: After a user touches a widget, the poll leaves it alone this long (the
#: change may still be on its way to the loop).
_USER_QUIET_S = 1.0


def describe_error(e: BaseException) -> str:
    """A one-line reason for a refused setting."""
    if isinstance(e, ValidationError):
        parts = []
        for err in e.errors():
            loc = ".".join(str(x) for x in err.get("loc", ()))
            parts.append(f"{loc}: {err.get('msg', '')}" if loc else str(err.get("msg", "")))
        return "; ".join(parts) or str(e)
    if isinstance(e, SettingsError):
        return f"{e.field}: {e.message}"
    return f"{type(e).__name__}: {e}" if not str(e) else str(e)


class Controls:
    """Mode, assistance, k, gamma, learning, input source, task and run controls."""

    def __init__(self, gui: viser.GuiApi, loop: ControlLoop) -> None:
        self.loop = loop
        self._quiet = threading.local()
        self._apply_lock = threading.Lock()
        self._touched: dict[str, float] = {}
        s = read_settings(loop)
        task_name = str(loop.snapshot.task.get("name", loop.config.task))
        tasks = available_layouts()
        if task_name not in tasks:
            tasks.append(task_name)

        self.mode = gui.add_dropdown("Control mode", CONTROL_FIELDS["mode"].choices or (), initial_value=s["mode"],
                                     hint="TPC: the user moves one joint at a time. DPCC: joints the user is "
                                          "not moving follow the learned predictions (Eq. 1).")
        # The assistance DPCC uses, and its parameters (:mod:`._assist_panel`).
        self.assist = AssistControls(gui, loop, self.show_error)
        self._commit_lock = threading.Lock()
        self.typed: dict[str, TypedField] = {}
        self._add_typed(gui, s, "k", "DPCC gain k", "Eq. 1 gain: the fraction of the way to the prediction per step.")
        self._add_typed(gui, s, "gamma", "GVF discount γ", "Prediction timescale: about 1/(1-γ) steps ahead "
                                                          "(0.95 = 20 steps = 0.67 s at 30 Hz); all joints.")
        self.k = self.typed["k"].text
        self.gamma = self.typed["gamma"].text
        self.learning = gui.add_checkbox("Learning", initial_value=bool(s["learning"]),
                                         hint="True Online TD(λ) updates on or off.")
        self.input_source = gui.add_dropdown("Input source", INPUT_FIELDS["input_source"].choices or (),
                                             initial_value=s["input_source"],
                                             hint="sim: the simulated user; browser: the input page; api: HTTP.")
        self.task = gui.add_dropdown("Task", tuple(tasks), initial_value=task_name,
                                     hint="Switching starts a new session (the learner starts fresh).")
        self.run = gui.add_button_group("Task run", ("Start", "Stop", "Reset task"))
        self.emg_cal = None
        self.emg_status = None
        if loop.emg is not None:
            # The paper's EMG calibration: relaxed, then each site at maximum contraction.
            self.emg_cal = gui.add_button_group("Calibrate EMG (3 s)", ("Rest", "Contraction"),
                                                hint="Record 3 s relaxed, then 3 s contracting each site in "
                                                     "turn: sets each channel's Smin/Smax (saved).")
            self.emg_status = gui.add_markdown("EMG calibration: not recorded this session")
        with gui.add_folder("More settings", expand_by_default=False):
            for name, label, hint in _MORE:
                self._add_typed(gui, s, name, label, hint)
        self.error = gui.add_markdown("", visible=False)

        self._fields: dict[str, tuple[Any, Callable[[dict[str, Any]], Any]]] = {
            "mode": (self.mode, lambda r: r["mode"]),
            "learning": (self.learning, lambda r: bool(r["learning"])),
            "input_source": (self.input_source, lambda r: r["input_source"]),
        }
        for name, (handle, _) in self._fields.items():
            handle.on_update(self._make_callback(name))
        self.task.on_update(self._on_task)
        self.run.on_click(self._on_run)
        if self.emg_cal is not None:
            self.emg_cal.on_click(self._on_emg_cal)

    def _add_typed(self, gui: viser.GuiApi, s: dict[str, Any], name: str, label: str, hint: str) -> None:
        spec = _SPECS[name]
        key = spec.public_name
        if name == "gamma":
            def read(r: dict[str, Any]) -> float:
                return float(r["gamma"][0])

            def update(v: float) -> dict[str, Any]:
                return {"gamma": [v] * len(self.loop.session.joints)}
        else:
            def read(r: dict[str, Any]) -> float:
                return float(r[key])

            def update(v: float) -> dict[str, Any]:
                return {key: v}
        self.typed[name] = TypedField(gui, self.loop, spec, label, read, update, read(s), self._commit_lock, hint=hint)

    # -- programmatic writes -------------------------------------------------------
    def _set_quietly(self, handle: Any, value: Any) -> None:
        """Show ``value`` without applying it (see module docstring)."""
        self._quiet.active = True
        try:
            handle.value = value
        finally:
            self._quiet.active = False

    def _is_quiet(self) -> bool:
        return bool(getattr(self._quiet, "active", False))

    def show_error(self, message: str | None, client: viser.ClientHandle | None = None) -> None:
        if message is None:
            self.error.visible = False
            return
        self.error.content = f'<span style="color:#e03131">**Refused** — {message}</span>'
        self.error.visible = True
        if client is not None:
            try:
                client.add_notification("Setting refused", message, color="red", auto_close_seconds=6.0)
            except Exception:  # the client may have gone
                log.debug("notification failed", exc_info=True)

    # -- user changes ------------------------------------------------------------
    def _make_callback(self, name: str) -> Callable[[viser.GuiEvent[Any]], None]:
        handle, from_settings = self._fields[name]

        def on_update(event: viser.GuiEvent[Any]) -> None:
            if self._is_quiet():
                return
            self._touched[name] = time.monotonic()
            # Serialised, and applying the widget's *current* value: while a slider is
            # dragged, callbacks may run out of order; the last one to run wins with
            # the newest value.
            with self._apply_lock:
                value = handle.value
                if name == "gamma":
                    value = [float(value)] * len(self.loop.session.joints)
                try:
                    apply_settings(self.loop, {name: value})
                except (ValidationError, SettingsError, TimeoutError, ValueError) as e:
                    self.show_error(describe_error(e), event.client)
                    self._set_quietly(handle, from_settings(read_settings(self.loop)))
                    return
            self.show_error(None)

        return on_update

    def _on_task(self, event: viser.GuiEvent[Any]) -> None:
        if self._is_quiet():
            return
        self._touched["task"] = time.monotonic()
        name = str(self.task.value)
        try:
            self.loop.call(lambda: self.loop.set_task(name), timeout_s=10.0)
        except (ValueError, TimeoutError, OSError) as e:
            self.show_error(describe_error(e), event.client)
            self._set_quietly(self.task, str(self.loop.snapshot.task.get("name", "")))
            return
        self.show_error(None)

    def _on_run(self, event: viser.GuiEvent[Any]) -> None:
        choice = event.target.value
        try:
            if choice == "Start":
                self.loop.call(lambda: self.loop.set_running(True))
            elif choice == "Stop":
                self.loop.call(lambda: self.loop.set_running(False))
            elif choice == "Reset task":
                self.loop.call(self.loop.reset_task)
        except (TimeoutError, ValueError) as e:
            self.show_error(describe_error(e), event.client)

    def _on_emg_cal(self, event: viser.GuiEvent[Any]) -> None:
        phase = "rest" if event.target.value == "Rest" else "contraction"
        try:
            self.loop.call(lambda: self.loop.start_emg_calibration(phase, 3.0))
        except (TimeoutError, ValueError) as e:
            self.show_error(describe_error(e), event.client)

    def _emg_text(self) -> str:
        st = self.loop.emg_calibration_state
        if st.get("recording"):
            return f"EMG calibration: **recording {st['recording']}** ..."
        if st.get("error"):
            return f"EMG calibration failed: {st['error']}"
        if st.get("calibration"):
            c = st["calibration"]
            pairs = ", ".join(f"{lo:.3g}-{hi:.3g}" for lo, hi in zip(c["s_min"], c["s_max"], strict=True))
            return f"EMG calibrated (Smin-Smax per channel): {pairs}"
        done = ", ".join(st.get("done", [])) or "nothing"
        return f"EMG calibration: recorded {done}"

    # -- keeping up with changes made elsewhere --------------------------------------
    def sync(self, task_name: str | None = None) -> None:
        """Write the loop's settings into widgets that differ (not ones a user just touched)."""
        if self.emg_status is not None:
            text = self._emg_text()
            if self.emg_status.content != text:
                self.emg_status.content = text
        s = read_settings(self.loop)
        self.assist.sync(s)
        for field in self.typed.values():
            field.sync(s, _USER_QUIET_S)
        now = time.monotonic()
        for name, (handle, from_settings) in self._fields.items():
            if now - self._touched.get(name, -1e9) < _USER_QUIET_S:
                continue
            value = from_settings(s)
            current = handle.value
            if isinstance(value, float) and isinstance(current, (int, float)) and abs(float(current) - value) < 1e-12:
                continue
            if current != value:
                self._set_quietly(handle, value)
        if task_name is not None and now - self._touched.get("task", -1e9) >= _USER_QUIET_S:
            if task_name not in self.task.options:
                self.task.options = (*self.task.options, task_name)
            if self.task.value != task_name:
                self._set_quietly(self.task, task_name)
