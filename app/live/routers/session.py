"""A clinician's session: ``GET``/``POST /api/session`` (who, task, protocol, state),
``/api/session/pause|resume|stop``, and its report (``POST /api/session/report``
writes it, ``GET /api/session/report/`` serves ``index.html`` and its figures).

The same operations as the dashboard's Session panel (:mod:`app.live.session_service`).
"""

from __future__ import annotations

import dataclasses
import time

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse, RedirectResponse

from app.live.guidance import fault_help
from app.live.protocol import PRESETS
from app.live.routers.deps import LoopDep, body_error, jsonable
from app.live.schemas import ReportRead, SessionRead, SessionStart
from app.live import session_service as svc

router = APIRouter(prefix="/session", tags=["session"])

REPORT_URL = "/api/session/report/index.html"


def session_read(loop: LoopDep) -> SessionRead:
    plan = loop.plan  # immutable: the loop replaces it as it advances
    fault = loop.snapshot.fault
    return SessionRead(plan=None if plan is None else jsonable(plan.to_dict()), next_step=svc.guidance(loop),
                       fault=fault, fault_help=None if fault is None else fault_help(fault),
                       presets={k: dataclasses.asdict(v) for k, v in PRESETS.items()},
                       report=REPORT_URL if svc.last_report(loop) is not None else None)


@router.get("")
def get_session(loop: LoopDep) -> SessionRead:
    return session_read(loop)


@router.post("", responses={422: {"description": "a bad name, task or protocol: nothing changed"},
                            409: {"description": "a session is under way"}})
def start_session(body: SessionStart, loop: LoopDep) -> SessionRead:
    """Start a session: a new session on ``task`` (the learner starts fresh), recorded under
    ``<record_dir>/<participant>/<session>-<time>``, ``train_circuits`` of TPC, then
    ``assisted_circuits`` of DPCC, then the arm holds (state ``done``)."""
    plan = loop.plan
    if plan is not None and plan.state in ("running", "paused"):
        raise HTTPException(409, f"session {plan.participant}/{plan.session} is under way: stop it first")
    try:
        svc.start_session(loop, participant=body.participant, session=body.session, task=body.task,
                          train_circuits=body.train_circuits, assisted_circuits=body.assisted_circuits)
    except ValueError as e:
        msg = str(e)
        field = next((f for f in ("participant", "session", "task", "train_circuits", "assisted_circuits")
                      if msg.startswith(f)), "body")
        raise body_error(field, msg) from None
    return session_read(loop)


def _op(loop: LoopDep, fn: object) -> SessionRead:
    try:
        fn()  # type: ignore[operator]
    except ValueError as e:
        raise HTTPException(409, str(e)) from None
    return session_read(loop)


@router.post("/pause", responses={409: {"description": "no session under way"}})
def pause(loop: LoopDep) -> SessionRead:
    """The arm holds; ``/resume`` carries on."""
    return _op(loop, lambda: svc.pause_session(loop, True))


@router.post("/resume", responses={409: {"description": "no session under way"}})
def resume(loop: LoopDep) -> SessionRead:
    return _op(loop, lambda: svc.pause_session(loop, False))


@router.post("/stop", responses={409: {"description": "no session"}})
def stop(loop: LoopDep) -> SessionRead:
    """End the session early (the arm holds)."""
    return _op(loop, lambda: svc.stop_session(loop))


@router.post("/report", responses={409: {"description": "nothing recorded, or no report writer installed"}})
def write_report(loop: LoopDep) -> ReportRead:
    """Write the report of the current recording (Table I per phase, figures, summary.json)."""
    t0 = time.perf_counter()
    try:
        index = svc.make_report(loop)
    except svc.ReportUnavailable as e:
        raise HTTPException(409, str(e)) from None
    return ReportRead(url=REPORT_URL, path=str(index), seconds=time.perf_counter() - t0)


@router.get("/report", include_in_schema=False)
def report_index() -> RedirectResponse:
    return RedirectResponse(REPORT_URL)


@router.get("/report/{name}", responses={404: {"description": "no report yet, or no such file in it"}})
def report_file(name: str, loop: LoopDep) -> FileResponse:
    """A file of the last report (``index.html``, its PNG figures, ``summary.json``)."""
    index = svc.last_report(loop)
    if index is None:
        raise HTTPException(404, "no report written yet: POST /api/session/report")
    folder = index.parent.resolve()
    path = (folder / name).resolve()
    if "/" in name or "\\" in name or name.startswith(".") or path.parent != folder or not path.is_file():
        raise HTTPException(404, f"no file {name!r} in the report")
    return FileResponse(path)
