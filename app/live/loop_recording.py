"""Where and how the live loop records a session: the folder, and the start event a report needs.

:class:`~app.live.loop.ControlLoop` opens one :class:`~app.live.recorder.Recorder` per
session it builds (a new task, a clinician's plan, a backend swap). The first event of
every recording is a ``settings`` event named ``start`` carrying the task, the arm and all
settings in force, so a report (:mod:`app.experiment.report`) can read the recording alone.
"""

from __future__ import annotations

import time
from pathlib import Path

from app.core.clock import Clock
from app.learning.settings import public_names
from app.live.protocol import SessionPlan
from app.live.recorder import Recorder
from app.session.session import Session, SessionEvent

__all__ = ["open_recording", "record_folder"]


def record_folder(record_dir: Path, stamp: str, session_count: int, plan: SessionPlan | None) -> Path:
    """The plan's folder (:meth:`SessionPlan.record_folder`), else ``session-<stamp>-NN``
    (``NN``: the loop's session count, so two sessions in one second do not collide)."""
    if plan is not None:
        return plan.record_folder(Path(record_dir), stamp)
    return Path(record_dir) / f"session-{stamp}-{session_count:02d}"


def open_recording(record_dir: Path, session: Session, arm_name: str, clock: Clock, session_count: int,
                   plan: SessionPlan | None = None) -> Recorder:
    """A recorder for ``session`` in its folder under ``record_dir``, its start event written."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    task = session.task
    recorder = Recorder(record_folder(record_dir, stamp, session_count, plan), task.joints, clock=clock)
    recorder.event(SessionEvent("settings", clock.now(), session.step_index, "start", {
        "task": task.name, "task_kind": task.kind, "arm": arm_name,
        **session.control.to_dict(), **public_names(session.learner_settings.to_dict()),
        "assist": session.assist.selection.to_dict()}))
    return recorder
