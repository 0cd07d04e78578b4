"""The dashboard's Session panel: a clinician's session without a terminal.

Name the participant and the session, pick the task and the protocol (training
circuits, then assisted circuits: the paper's 30 + 53, or a short preset), then
Start; Pause/Resume and Stop while it runs; Report when it is done (it calls
:func:`app.live.session_service.make_report` and links the page the API serves).
Every operation is the one ``/api/session`` runs (:mod:`app.live.session_service`),
and the fault reset is the one ``/api/fault/reset`` runs.
"""

from __future__ import annotations

import html
import logging
import time
from typing import Any

import viser

from app.arms.sim import SimulatedArm
from app.live import session_service as svc
from app.live.loop import ControlLoop
from app.live.protocol import PRESETS
from app.tasks import available_layouts

__all__ = ["SessionPanel", "reset_fault"]

log = logging.getLogger(__name__)

_CUSTOM = "custom"


def reset_fault(loop: ControlLoop) -> str | None:
    """Clear a latched fault (on a simulated arm also the injected fault that caused it:
    there is no hardware to fix). Returns the fault still latched, if any."""
    def clear() -> str | None:
        if isinstance(loop.backend, SimulatedArm):
            loop.backend.clear_faults()
        loop.session.clear_fault()
        return loop.session.fault

    fault: str | None = loop.call(clear, 10.0)
    return fault


class SessionPanel:
    """Session widgets (see module docstring); :meth:`refresh` follows the loop's plan."""

    def __init__(self, gui: viser.GuiApi, loop: ControlLoop, *, api_url: Any = None, order: float = 0.5) -> None:
        self.loop = loop
        self._api_url = api_url
        layouts = available_layouts()
        task = str(loop.snapshot.task.get("name", layouts[0]))
        first = next(iter(PRESETS))
        with gui.add_folder("Session", order=order):
            self.participant = gui.add_text("Participant", "P01", hint="Letters, digits, - _ . (a folder name).")
            self.session = gui.add_text("Session name", time.strftime("visit-%Y%m%d"),
                                        hint="Letters, digits, - _ . (a folder name).")
            self.task = gui.add_dropdown("Session task", tuple(layouts),
                                         initial_value=task if task in layouts else layouts[0])
            self.preset = gui.add_dropdown("Protocol", (*PRESETS, _CUSTOM), initial_value=first,
                                           hint="Training (TPC) circuits, then assisted (DPCC) circuits.")
            p = PRESETS[first]
            self.train = gui.add_number("Training circuits", p.train_circuits, min=0, max=500, step=1)
            self.assisted = gui.add_number("Assisted circuits", p.assisted_circuits, min=0, max=500, step=1)
            self.start = gui.add_button("Start session", color="violet", icon=viser.Icon.PLAYER_PLAY)
            self.pause = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE, disabled=True)
            self.stop = gui.add_button("Stop session", icon=viser.Icon.PLAYER_STOP, disabled=True)
            self.report = gui.add_button("Report", icon=viser.Icon.FILE_ANALYTICS)
            self.message = gui.add_html("")
        self.preset.on_update(self._on_preset)
        self.start.on_click(self._on_start)
        self.pause.on_click(self._on_pause)
        self.stop.on_click(self._on_stop)
        self.report.on_click(self._on_report)
        self._shown: tuple[Any, ...] = ()

    @property
    def api_url(self) -> str | None:
        url = self._api_url() if callable(self._api_url) else self._api_url
        return None if url is None else str(url)

    def _say(self, text: str, color: str = "#495057", link: str | None = None) -> None:
        a = "" if link is None else (f' <a href="{html.escape(link)}" target="_blank" rel="noopener" '
                                     f'data-testid="report-link">open the report ↗</a>')
        self.message.content = (f'<div data-testid="session-message" style="font-size:12.5px;color:{color}">'
                                f'{html.escape(text)}{a}</div>')

    def _on_preset(self, _event: Any) -> None:
        p = PRESETS.get(str(self.preset.value))
        if p is not None:
            train: Any = self.train  # (viser's typing marks value read-only; it is assignable)
            assisted: Any = self.assisted
            train.value = p.train_circuits
            assisted.value = p.assisted_circuits

    def _on_start(self, _event: Any) -> None:
        try:
            plan = svc.start_session(self.loop, participant=str(self.participant.value).strip(),
                                     session=str(self.session.value).strip(), task=str(self.task.value),
                                     train_circuits=int(self.train.value), assisted_circuits=int(self.assisted.value))
        except (ValueError, TimeoutError) as e:
            self._say(f"Not started: {e}", "#e03131")
            return
        self._say(f"Started: {plan.participant} / {plan.session}, recording to {plan.folder or '(not recorded)'}")
        self.refresh()

    def _on_pause(self, _event: Any) -> None:
        plan = self.loop.plan
        try:
            svc.pause_session(self.loop, plan is not None and plan.state == "running")
        except (ValueError, TimeoutError) as e:
            self._say(str(e), "#e03131")
        self.refresh()

    def _on_stop(self, _event: Any) -> None:
        try:
            svc.stop_session(self.loop)
        except (ValueError, TimeoutError) as e:
            self._say(str(e), "#e03131")
        self.refresh()

    def _on_report(self, _event: Any) -> None:
        self._say("Writing the report ...")
        t0 = time.perf_counter()
        try:
            index = svc.make_report(self.loop)
        except svc.ReportUnavailable as e:
            self._say(str(e), "#e03131")
            return
        except Exception as e:  # the writer failed: say so, keep the dashboard alive
            log.exception("report failed")
            self._say(f"The report failed: {type(e).__name__}: {e}", "#e03131")
            return
        base = self.api_url
        link = None if base is None else f"{base}/api/session/report/index.html"
        self._say(f"Report written in {time.perf_counter() - t0:.1f} s: {index}", "#2f9e44", link)

    def refresh(self) -> None:
        """Enable the buttons that make sense for the plan's state."""
        plan = self.loop.plan
        state = None if plan is None else plan.state
        key = (state,)
        if key == self._shown:
            return
        self._shown = key
        under_way = state in ("running", "paused")
        self.start.disabled = under_way
        self.pause.disabled = not under_way
        self.pause.label = "Resume" if state == "paused" else "Pause"
        self.stop.disabled = not under_way
