"""Typed numeric settings that apply when committed, exactly as typed.

What viser 1.1.1 reports: its text and number inputs send the field's value on every
keystroke (throttled to one message per 50 ms, the newest kept), a slider sends every
value it passes while dragged and nothing on release, and a *form*
(``gui.add_form``) sends a submit message when Enter is pressed in one of its
single-line inputs. There is no blur event.

So each numeric setting here is a text input alone in a form, and is committed
(parsed and sent through :func:`app.live.settings.apply_settings`, the path the HTTP
API uses) when

* Enter is pressed (the form's submit), or
* the person has stopped typing for :data:`DEBOUNCE_S` (this also covers leaving the
  field, which viser does not report).

Keystrokes never apply anything: typing ``0.1`` key by key passes through ``0`` and
``0.`` without a word. The text stays exactly as typed (the server never rewrites a
field the person is editing or that was refused). A marker under the field says
``pending`` while typed text is not applied, ``applied k = 0.1`` (the value the loop
now has: if a keystroke were lost on its way, the person sees the value actually
used), or ``refused: <reason>`` (nothing changed; the field keeps the typed text).
Text inputs rather than number inputs: viser's number input rounds to its precision
and drops partial entries, so what is shown could differ from what was typed.

Decision: no sliders for numeric settings. A slider whose every intermediate value
is applied is what the issue complained of, and viser tells the server nothing on
release; typed values with a stated range are exact.
"""

from __future__ import annotations

import html
import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import viser
from pydantic import ValidationError

from app.core.fields import FieldSpec
from app.live.loop import ControlLoop
from app.live.settings import SettingsError, apply_settings

__all__ = ["TypedField", "DEBOUNCE_S", "format_value"]

log = logging.getLogger(__name__)

DEBOUNCE_S = 0.8
"""A pause this long after the last keystroke commits the typed value."""


def format_value(x: float) -> str:
    """A float as a person would type it (``0.025``, ``30``, ``1e-06``)."""
    return format(float(x), ".10g")


def _reason(e: BaseException) -> str:
    if isinstance(e, ValidationError):
        return "; ".join(str(err.get("msg", "")) for err in e.errors()) or str(e)
    if isinstance(e, SettingsError):
        return e.message if e.message.startswith(e.field) else f"{e.field}: {e.message}"
    return str(e) or type(e).__name__


class TypedField:
    """One numeric setting as a committed text field (see module docstring).

    Args:
        gui: where to add it (inside the caller's folder).
        loop: the control loop the value goes to.
        spec: the setting's field (range for the hint and the refusal message).
        label: what the person reads.
        read: the loop's current value from :func:`read_settings`'s dict.
        to_update: the typed float as the settings update (``{"gamma": [g, g]}``).
        lock: serialises commits of all fields (one settings change at a time).
        debounce_s: the pause that commits.
    """

    def __init__(self, gui: viser.GuiApi, loop: ControlLoop, spec: FieldSpec, label: str,
                 read: Callable[[dict[str, Any]], float], to_update: Callable[[float], dict[str, Any]],
                 initial: float, lock: threading.Lock, *, hint: str = "", debounce_s: float = DEBOUNCE_S) -> None:
        self.loop = loop
        self.spec = spec
        self.name = spec.public_name
        self.read = read
        self._to_update = to_update
        self._lock = lock
        self.debounce_s = float(debounce_s)
        self._quiet = threading.local()
        self._gen = 0
        self._gen_lock = threading.Lock()
        self._timer: threading.Timer | None = None
        self.state = "idle"
        """idle | pending | applied | refused"""
        self.committed_text: str | None = None
        self._refused_at_value: float | None = None
        self.last_edit_s = -math.inf
        self.form = gui.add_form(None)
        with self.form:
            self.text = gui.add_text(label, initial_value=format_value(initial),
                                     hint=f"{hint} Range {spec.range_text()}. Enter (or a pause) applies it.".strip())
            self.marker = gui.add_html(self._marker_html(), visible=False)
        self.text.on_update(self._on_key)
        self._shown_text = str(self.text.value)
        """The text the dashboard last put in the field or took from it (a commit): a field
        holding anything else has an edit whose update callback has not run yet."""
        self.form.on_submit(lambda _e: self.commit())

    # -- display ----------------------------------------------------------------------
    def _marker_html(self, text: str = "", color: str = "#868e96") -> str:
        return (f'<div data-setting="{html.escape(self.name)}" data-state="{self.state}" '
                f'style="font-size:11.5px;color:{color};margin:-4px 0 4px 0">{html.escape(text)}</div>')

    def _show(self, state: str, text: str, color: str) -> None:
        self.state = state
        self.marker.content = self._marker_html(text, color)
        self.marker.visible = True

    # -- typing and committing -------------------------------------------------------------
    def _on_key(self, _event: Any) -> None:
        if getattr(self._quiet, "active", False):
            return
        self.last_edit_s = time.monotonic()
        with self._gen_lock:
            self._gen += 1
            gen = self._gen
            if self._timer is not None:
                self._timer.cancel()
            self._timer = threading.Timer(self.debounce_s, self._commit_if_current, args=(gen,))
            self._timer.daemon = True
            self._timer.start()
        if self.text.value != self.committed_text:
            self._show("pending", "pending: Enter or a pause applies it", "#f08c00")

    def _commit_if_current(self, gen: int) -> None:
        with self._gen_lock:
            if gen != self._gen:
                return
        self.commit()

    def commit(self) -> None:
        """Parse the field's text and apply it (or show why not)."""
        with self._gen_lock:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
        with self._lock:
            raw = str(self.text.value)
            self._shown_text = raw
            if raw == self.committed_text and self.state in ("applied", "refused"):
                return  # Enter after the pause already committed it: nothing new
            self.committed_text = raw
            try:
                value = float(raw.strip().replace(",", "."))
            except ValueError:
                self._refuse(f"{raw!r} is not a number")
                return
            if not math.isfinite(value):
                self._refuse(f"{raw!r} is not a finite number")
                return
            if not self.spec.contains(value):  # the field table's own words
                self._refuse(f"{self.name} must be in {self.spec.range_text()}, got {raw.strip()}")
                return
            try:
                applied = apply_settings(self.loop, self._to_update(value))
            except (ValidationError, SettingsError, TimeoutError, ValueError) as e:
                self._refuse(_reason(e))
                return
            self._refused_at_value = None
            self._show("applied", f"applied: {self.name} = {format_value(self.read(applied))}", "#2f9e44")

    def _refuse(self, reason: str) -> None:
        from app.live.settings import read_settings

        self._refused_at_value = self.read(read_settings(self.loop))
        self._show("refused", f"refused (nothing changed): {reason}", "#e03131")

    # -- following changes made elsewhere ------------------------------------------------------
    def sync(self, settings: dict[str, Any], quiet_s: float = 1.0) -> None:
        """Show the loop's value unless the person is editing, or the field holds a refused
        entry and the loop's value has not changed since."""
        if self.state == "pending" or time.monotonic() - self.last_edit_s < max(quiet_s, self.debounce_s + 0.5):
            return
        value = float(self.read(settings))
        if self.state == "refused" and self._refused_at_value is not None and value == self._refused_at_value:
            return
        if self.state != "refused" and str(self.text.value) != self._shown_text:
            # The person's edit reached the field before its callback ran (viser runs it on
            # another thread): theirs, not to be overwritten (it showed as "30" put back into
            # a field just cleared, then "3025" typed).
            return
        try:
            shown = float(str(self.text.value).strip())
        except ValueError:
            shown = math.nan
        if shown == value and self.state != "refused":
            return
        self._quiet.active = True
        text: Any = self.text  # (viser's typing marks value read-only; it is assignable)
        try:
            text.value = format_value(value)
        finally:
            self._quiet.active = False
        self.committed_text = self._shown_text = str(self.text.value)
        self.state = "idle"  # set elsewhere (the API): the old marker no longer applies
        self.marker.visible = False
