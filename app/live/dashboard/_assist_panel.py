"""The assistance on the dashboard: what it does now, and how to choose it.

* :func:`assist_html` / :class:`AssistPanel`: per unattended joint, a meter 0..1 of how
  strongly it is assisted right now (``strength``), the strategy's confidence (why),
  and the horizon in use in steps and seconds. A pure function of the snapshot's
  :class:`~app.live.publisher.AssistView` (the panel reads snapshots only).
* :func:`ghost_rad`: where the ghost arm and the joint-space marker put each joint:
  the strategy's target where it assists now, else the raw prediction (``paper``
  heads for the raw prediction, so it always shows that).
* :class:`AssistControls`: a selector of the assistance (names from
  :func:`~app.control.assist.assist_names`) and a slider per parameter of the current
  strategy (ranges and steps from :func:`~app.control.assist.fields.assist_fields`,
  rebuilt when the strategy changes). Everything goes through
  :func:`app.live.settings.apply_settings`, the HTTP API's validated path.

Sliders and :mod:`._fields`' decision (no sliders for numeric settings): a viser
slider reports every value it passes while dragged and nothing on release. So a
parameter slider here applies nothing while it moves: its value is committed
:data:`DEBOUNCE_S` after the last movement (or at once by :meth:`ParamSlider.commit`),
and a marker under it says ``pending``, ``applied`` or ``refused``. The number box
viser draws beside every slider takes exact values.
"""

from __future__ import annotations

import html
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import viser
from pydantic import ValidationError

from app.control.assist import assist_names
from app.control.assist.fields import assist_catalogue, assist_fields
from app.core.fields import FieldSpec
from app.live.loop import ControlLoop, Snapshot
from app.live.publisher import AssistView
from app.live.settings import SettingsError, apply_settings, read_settings

__all__ = ["AssistControls", "AssistPanel", "ParamSlider", "assist_html", "ghost_rad", "DEBOUNCE_S"]

log = logging.getLogger(__name__)

DEBOUNCE_S = 0.8
"""A slider still this long after its last movement commits its value."""

_QUIET_S = 1.0
"""After a person touches a widget, following the loop leaves it alone this long."""

_METER = "#15aabf"
"""The prediction's cyan: the meter shows how far the joint follows it."""


def ghost_rad(snap: Snapshot) -> tuple[float, ...]:
    """Where the dashboard draws each task joint's future (see module docstring)."""
    return snap.assist.ghost_rad if snap.assist is not None else snap.prediction_rad


def _meter(value: float) -> str:
    v = max(0.0, min(1.0, value)) if math.isfinite(value) else 0.0
    return ('<div style="height:8px;border-radius:4px;background:#e9ecef;margin:2px 0 2px 0">'
            f'<div data-meter="{v:.2f}" style="width:{100 * v:.1f}%;height:8px;border-radius:4px;'
            f'background:{_METER}"></div></div>')


def assist_html(view: AssistView | None, joints: Sequence[str], attended: int, mode: str) -> str:
    """The panel's HTML for one snapshot (see module docstring)."""
    if view is None:
        return '<div style="font-size:12.5px;color:#868e96">Assistance: not known (not recorded)</div>'
    params = ", ".join(f"{k} {v:g}" for k, v in view.params.items())
    head = (f'<div style="font-size:12.5px"><b>Assistance</b> {html.escape(view.name)}'
            + (f" ({html.escape(view.strategy)})" if view.strategy != view.name else "")
            + (f'<div style="color:#868e96;font-size:11.5px">{html.escape(params)}</div>' if params else "")
            + "</div>")
    if mode != "dpcc":
        return head + ('<div style="font-size:12px;color:#868e96">TPC: no assistance until the mode is DPCC '
                       '(the user moves one joint at a time).</div>')
    rows = []
    for i, joint in enumerate(joints):
        if i == attended:
            rows.append(f'<div data-joint="{html.escape(joint)}" style="font-size:12px;color:#868e96;margin-top:4px">'
                        f"{html.escape(joint)}: attended (the user drives it)</div>")
            continue
        strength = view.strength[i]
        if view.confidence is None:
            why = "always trusts its prediction" if view.strategy == "paper" else "never assists"
        else:
            why = f"confidence {view.confidence[i]:.2f}"
        horizon = (f"horizon {view.horizon_steps[i]:.0f} steps · {view.horizon_s[i]:.2f} s"
                   if view.horizon_steps[i] > 0 else "no horizon in use")
        rows.append(f'<div data-joint="{html.escape(joint)}" style="font-size:12px;margin-top:4px">'
                    f"<b>{html.escape(joint)}</b>: assisted {strength:.2f} · {why} · {horizon}"
                    f"{_meter(strength)}</div>")
    return head + "".join(rows)


class AssistPanel:
    """The panel: one HTML element, resent only when its text changes."""

    def __init__(self, gui: viser.GuiApi, *, order: float | None = None) -> None:
        self.html = gui.add_html("", order=order)
        self._text = ""

    def update(self, snap: Snapshot) -> None:
        text = assist_html(snap.assist, snap.task_joints, snap.attended_index, snap.mode)
        if text != self._text:
            self._text = text
            self.html.content = text


def _reason(e: BaseException) -> str:
    if isinstance(e, ValidationError):
        return "; ".join(f"{'.'.join(str(x) for x in err.get('loc', ()))}: {err.get('msg', '')}"
                         for err in e.errors()) or str(e)
    if isinstance(e, SettingsError):
        return f"{e.field}: {e.message}"
    return str(e) or type(e).__name__


class ParamSlider:
    """One parameter of the current strategy as a slider committed after a pause."""

    def __init__(self, gui: viser.GuiApi, loop: ControlLoop, spec: FieldSpec, value: float, lock: threading.Lock,
                 *, debounce_s: float = DEBOUNCE_S) -> None:
        self.loop = loop
        self.spec = spec
        self.name = spec.name
        self.debounce_s = float(debounce_s)
        self._lock = lock
        self._quiet = threading.local()
        self._timer: threading.Timer | None = None
        self._timer_lock = threading.Lock()
        self.state = "idle"
        """idle | pending | applied | refused"""
        self.last_move_s = -math.inf
        lo, hi, step = spec.widget_range()
        self.slider = gui.add_slider(spec.name, min=lo, max=hi, step=step, initial_value=min(max(value, lo), hi),
                                     hint=f"{spec.doc}. Range {spec.range_text()}; applied when the slider rests.")
        self.marker = gui.add_html("", visible=False)
        self.slider.on_update(self._on_move)

    def _show(self, state: str, text: str, color: str) -> None:
        self.state = state
        self.marker.content = (f'<div data-param="{html.escape(self.name)}" data-state="{state}" '
                               f'style="font-size:11.5px;color:{color};margin:-4px 0 4px 0">{html.escape(text)}</div>')
        self.marker.visible = True

    def _on_move(self, _event: Any) -> None:
        if getattr(self._quiet, "active", False):
            return
        self.last_move_s = time.monotonic()
        with self._timer_lock:
            if self._timer is not None:
                self._timer.cancel()
            self._timer = threading.Timer(self.debounce_s, self.commit)
            self._timer.daemon = True
            self._timer.start()
        self._show("pending", "pending: applied when the slider rests", "#f08c00")

    def commit(self) -> None:
        """Apply the slider's value to the current strategy (or show why not)."""
        with self._timer_lock:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
        with self._lock:
            value = float(self.slider.value)
            try:
                applied = apply_settings(self.loop, {"assist_params": {self.name: value}})
            except (ValidationError, SettingsError, TimeoutError, ValueError) as e:
                self._show("refused", f"refused (nothing changed): {_reason(e)}", "#e03131")
                return
            now = applied["assist_params"].get(self.name, value)
            self._show("applied", f"applied: {self.name} = {now:g}", "#2f9e44")

    def show(self, value: float) -> None:
        """Show the loop's value (unless the person is moving the slider)."""
        if self.state == "pending" or time.monotonic() - self.last_move_s < max(_QUIET_S, self.debounce_s + 0.5):
            return
        if float(self.slider.value) == value:
            return
        self._quiet.active = True
        handle: Any = self.slider  # (viser's typing marks value read-only; it is assignable)
        try:
            handle.value = value
        finally:
            self._quiet.active = False
        if self.state == "refused":
            self.state = "idle"
            self.marker.visible = False

    def remove(self) -> None:
        with self._timer_lock:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
        self.slider.remove()
        self.marker.remove()


class AssistControls:
    """The assistance selector and its parameter sliders (see module docstring).

    Args:
        gui: where to add them (inside the caller's folder).
        loop: the control loop the choice goes to.
        show_error: how the caller shows a refusal (message, the client or None).
    """

    def __init__(self, gui: viser.GuiApi, loop: ControlLoop,
                 show_error: Callable[[str | None, viser.ClientHandle | None], None],
                 *, debounce_s: float = DEBOUNCE_S) -> None:
        self.gui = gui
        self.loop = loop
        self._show_error = show_error
        self.debounce_s = debounce_s
        self._quiet = threading.local()
        self._lock = threading.Lock()
        """Serialises applying (the selector and every slider: one change at a time)."""
        self._build_lock = threading.RLock()
        """Serialises rebuilding the sliders (a person's choice and the sync's may race)."""
        self._touched_s = -math.inf
        s = read_settings(loop)
        catalogue = assist_catalogue()
        names = assist_names()
        self.selector = gui.add_dropdown(
            "Assistance", tuple(names), initial_value=s["assist"],
            hint="How DPCC helps the joints the user is not moving. "
                 + " ".join(f"{n}: {catalogue[n]['summary']}." for n in names))
        self.folder = gui.add_folder("Assistance parameters", expand_by_default=False)
        self.sliders: dict[str, ParamSlider] = {}
        self._built_for: str | None = None
        self._build(s["assist"], s["assist_params"])
        self.selector.on_update(self._on_select)

    def _build(self, name: str, params: dict[str, float]) -> None:
        """(Re)build the sliders for ``name``'s parameters (its field table, read now)."""
        with self._build_lock:
            for sl in self.sliders.values():
                sl.remove()
            sliders: dict[str, ParamSlider] = {}
            with self.folder:
                for spec in assist_fields(name):
                    sliders[spec.name] = ParamSlider(self.gui, self.loop, spec, float(params[spec.name]),
                                                     self._lock, debounce_s=self.debounce_s)
            self.sliders = sliders
            self.folder.visible = bool(sliders)
            self._built_for = name

    def _set_quietly(self, value: str) -> None:
        self._quiet.active = True
        handle: Any = self.selector
        try:
            handle.value = value
        finally:
            self._quiet.active = False

    def _on_select(self, event: viser.GuiEvent[Any]) -> None:
        if getattr(self._quiet, "active", False):
            return
        self._touched_s = time.monotonic()
        name = str(self.selector.value)
        with self._lock:
            try:
                applied = apply_settings(self.loop, {"assist": name})
            except (ValidationError, SettingsError, TimeoutError, ValueError) as e:
                self._show_error(_reason(e), event.client)
                self._set_quietly(read_settings(self.loop)["assist"])
                return
        self._show_error(None, None)
        self._build(applied["assist"], applied["assist_params"])

    def sync(self, settings: dict[str, Any]) -> None:
        """Follow changes made elsewhere (the API): the selector, the sliders' set, their values."""
        name = str(settings["assist"])
        if time.monotonic() - self._touched_s < _QUIET_S:
            return
        if self.selector.value != name:
            self._set_quietly(name)
        with self._build_lock:
            if name != self._built_for:
                self._build(name, settings["assist_params"])
                return
            for pname, sl in self.sliders.items():
                if pname in settings["assist_params"]:
                    sl.show(float(settings["assist_params"][pname]))
