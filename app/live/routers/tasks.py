"""The task: ``/api/tasks`` (layouts), ``/api/task`` (current one, switch, start,
stop, reset) and ``/api/circuits`` (results so far with the Table-I summary)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from app.live.loop import ControlLoop
from app.live.routers.deps import LOOP_CALL_TIMEOUT_S, LoopDep, body_error, jsonable
from app.live.schemas import CircuitsRead, RunningRead, TaskListRead, TaskRead, TaskUpdate
from app.tasks import CircuitResult, available_layouts
from app.tasks.stats import phase_summary

__all__ = ["router", "task_read", "phase_summary", "circuits_so_far"]

router = APIRouter(tags=["task"])


def task_read(loop: ControlLoop) -> TaskRead:
    def read() -> dict[str, Any]:
        s = loop.session
        return {"name": s.task.name, "kind": s.task.kind, "joints": list(s.joints), "running": loop.running,
                "mode": s.control.mode, "layout": s.task.layout(), "progress": s.task.progress()}

    return TaskRead(**jsonable(loop.call(read, LOOP_CALL_TIMEOUT_S)))


def circuits_so_far(loop: ControlLoop) -> list[CircuitResult]:
    return loop.call(lambda: list(loop.session.task.circuits), LOOP_CALL_TIMEOUT_S)


@router.get("/tasks")
async def list_tasks(loop: LoopDep) -> TaskListRead:
    return TaskListRead(layouts=available_layouts(), current=loop.snapshot.task["name"])


@router.get("/task")
def get_task(loop: LoopDep) -> TaskRead:
    return task_read(loop)


@router.put("/task", responses={422: {"description": "unknown layout: nothing was changed"}})
def set_task(body: TaskUpdate, loop: LoopDep) -> TaskRead:
    """Switch to another layout: a new session (the learner starts fresh, mode back to TPC)."""
    layouts = available_layouts()
    if body.name not in layouts:  # only built-in names: a path here would read server files
        raise body_error("name", f"unknown layout {body.name!r}; available: {layouts}")
    try:
        loop.call(lambda: loop.set_task(body.name), LOOP_CALL_TIMEOUT_S)
    except ValueError as e:
        raise body_error("name", str(e)) from None
    return task_read(loop)


@router.post("/task/start")
def start_task(loop: LoopDep) -> RunningRead:
    """Input drives the arm again."""
    loop.call(lambda: loop.set_running(True), LOOP_CALL_TIMEOUT_S)
    return RunningRead(running=loop.running)


@router.post("/task/stop")
def stop_task(loop: LoopDep) -> RunningRead:
    """Ignore input (the arm holds); the loop, learning and recording go on."""
    loop.call(lambda: loop.set_running(False), LOOP_CALL_TIMEOUT_S)
    return RunningRead(running=loop.running)


@router.post("/task/reset")
def reset_task(loop: LoopDep) -> TaskRead:
    """Forget the circuits so far and start the current layout over (the learner keeps its weights)."""
    loop.call(loop.reset_task, LOOP_CALL_TIMEOUT_S)
    return task_read(loop)


@router.get("/circuits")
def get_circuits(loop: LoopDep) -> CircuitsRead:
    """Every circuit so far, each with the settings it ended with (k, mode, gamma), and Table I per phase."""
    circuits, settings = loop.call(lambda: (list(loop.session.task.circuits), list(loop.circuit_settings)),
                                   LOOP_CALL_TIMEOUT_S)
    rows = [{**c.to_dict(), **(settings[c.index] if c.index < len(settings) else {})} for c in circuits]
    return CircuitsRead(circuits=jsonable(rows), phases=phase_summary(circuits))
