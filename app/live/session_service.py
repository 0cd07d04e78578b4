"""What the dashboard and ``/api/session`` share about a clinician's session.

* :func:`start_session`, :func:`pause_session`, :func:`stop_session`: the plan's
  operations (its rules: :mod:`app.live.protocol`), run on the loop thread between two
  steps: a start is a new session (:meth:`ControlLoop.set_task` with the plan), and
  the loop then advances the plan as circuits end;
* :func:`guidance` : the "what to do now" line for the current snapshot
  (:mod:`app.live.guidance`; the task layout is read once per session);
* :func:`make_report`: the report of the current recording, written by
  ``app.experiment.report.write_report`` (imported when asked, so the live system
  runs without it); the last report's ``index.html`` per loop is kept for download.
"""

from __future__ import annotations

import threading
import weakref
from pathlib import Path
from typing import Any

from app.live.guidance import next_step
from app.live.loop import ControlLoop, Snapshot
from app.live.protocol import Protocol, SessionPlan
from app.session.session import SessionEvent
from app.tasks import available_layouts

__all__ = ["start_session", "pause_session", "stop_session", "guidance", "make_report", "last_report",
           "ReportUnavailable"]

_LOOP_TIMEOUT_S = 10.0
_lock = threading.Lock()
_layouts: weakref.WeakKeyDictionary[ControlLoop, tuple[int, dict[str, Any]]] = weakref.WeakKeyDictionary()
_reports: weakref.WeakKeyDictionary[ControlLoop, Path] = weakref.WeakKeyDictionary()


class ReportUnavailable(RuntimeError):
    """No report can be made (no recording, or the report writer is not installed)."""


def start_session(loop: ControlLoop, *, participant: str, session: str, task: str,
                  train_circuits: int, assisted_circuits: int) -> SessionPlan:
    """Validate (ValueError naming the field; nothing changed) and start a plan."""
    if task not in available_layouts():
        raise ValueError(f"task: unknown layout {task!r}; available: {available_layouts()}")
    plan = SessionPlan(participant=participant, session=session, task=task,
                       protocol=Protocol(train_circuits, assisted_circuits))
    current = loop.plan
    if current is not None and current.under_way:
        raise ValueError(f"session {current.participant}/{current.session} is under way: stop it first")
    return loop.call(lambda: _start(loop, plan), _LOOP_TIMEOUT_S)


def pause_session(loop: ControlLoop, paused: bool) -> SessionPlan:
    """Pause (the arm holds) or resume the plan under way (ValueError: none is)."""
    return loop.call(lambda: _pause(loop, paused), _LOOP_TIMEOUT_S)


def stop_session(loop: ControlLoop) -> SessionPlan:
    """End the plan early (the arm holds; the recording stays open until the next session)."""
    return loop.call(lambda: _stop(loop), _LOOP_TIMEOUT_S)


# -- on the loop thread -------------------------------------------------------------------
def _start(loop: ControlLoop, plan: SessionPlan) -> SessionPlan:
    """A new session on ``plan.task`` (the learner starts fresh), recorded under the
    participant's folder, TPC training for ``train_circuits`` then DPCC; the loop stops
    the task after the last assisted circuit."""
    starting = plan.started()
    loop.set_task(plan.task, plan=starting)
    loop.set_running(True)
    # One assignment: readers on other threads see the old plan or the whole new one.
    loop.plan = starting.with_(folder=None if loop.recorder is None else str(loop.recorder.folder))
    s = loop.session
    s.events.append(SessionEvent("settings", loop.clock.now(), s.step_index, "protocol start", loop.plan.to_dict()))
    return loop.plan


def _pause(loop: ControlLoop, paused: bool) -> SessionPlan:
    if loop.plan is None:
        raise ValueError("no session is under way: start one first")
    loop.plan = loop.plan.paused(paused)
    loop.set_running(not paused)
    return loop.plan


def _stop(loop: ControlLoop) -> SessionPlan:
    if loop.plan is None:
        raise ValueError("no session to stop")
    loop.plan = loop.plan.stopped()
    loop.set_running(False)
    return loop.plan


def _layout(loop: ControlLoop) -> dict[str, Any]:
    session = loop.session
    with _lock:
        cached = _layouts.get(loop)
        if cached is not None and cached[0] == id(session):
            return cached[1]
    layout: dict[str, Any] = loop.call(session.task.layout, _LOOP_TIMEOUT_S)
    with _lock:
        _layouts[loop] = (id(session), layout)
    return layout


def guidance(loop: ControlLoop, snap: Snapshot | None = None) -> str:
    """The next step for the person, for ``snap`` (default: the loop's latest)."""
    s = snap if snap is not None else loop.snapshot
    plan = loop.plan  # newer than the snapshot's right after an operation
    return next_step(task=s.task, angles_rad=s.angles_rad, attended_index=s.attended_index,
                     joints=s.task_joints, layout=_layout(loop), fault=s.fault,
                     running=s.running if plan is None else loop.running,
                     plan=None if plan is None else {"state": plan.state})


def make_report(loop: ControlLoop) -> Path:
    """Write the report of the current recording; the path of its ``index.html``.

    Raises ReportUnavailable with a reason a person can act on."""
    rec = loop.recorder
    if rec is None:
        raise ReportUnavailable("nothing is recorded (serve was started without --record-dir)")
    try:
        from app.experiment.report import write_report  # type: ignore[import-not-found,unused-ignore]
    except ImportError:
        raise ReportUnavailable("report not available: this installation has no report writer "
                                "(app.experiment.report)") from None
    rec.flush()
    index = Path(write_report(Path(rec.folder)))
    with _lock:
        _reports[loop] = index
    return index


def last_report(loop: ControlLoop) -> Path | None:
    """``index.html`` of the last report made for ``loop`` (None: none yet)."""
    with _lock:
        return _reports.get(loop)
