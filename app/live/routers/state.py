"""The loop's published state: ``GET /api/state``, ``GET /api/history`` and the
``/api/ws/state`` stream."""

from __future__ import annotations

import asyncio
import json
import time
import weakref
from typing import Annotated, Any

from fastapi import APIRouter, Query, Response, WebSocket
from starlette.websockets import WebSocketDisconnect

from app.live.loop import ControlLoop, Snapshot
from app.live.routers.deps import LoopDep, jsonable
from app.live.schemas import HistoryRead

router = APIRouter(tags=["state"])


def state_dict(loop: ControlLoop) -> dict[str, Any]:
    return jsonable(loop.snapshot.to_dict())


_encoded: weakref.WeakKeyDictionary[ControlLoop, tuple[Snapshot, bytes]] = weakref.WeakKeyDictionary()


def state_json(loop: ControlLoop) -> bytes:
    """The latest snapshot as JSON, encoded once per snapshot.

    Snapshots are immutable and published once per tick, while pollers and streams
    read them many times per tick: sharing one encoding keeps API load (and its
    hold on the GIL, which the control loop needs) down. Two threads encoding the
    same snapshot at once is harmless (the same bytes)."""
    snap = loop.snapshot
    entry = _encoded.get(loop)
    if entry is not None and entry[0] is snap:
        return entry[1]
    data = json.dumps(jsonable(snap.to_dict()), allow_nan=False, separators=(",", ":")).encode()
    _encoded[loop] = (snap, data)
    return data


@router.get("/state", response_model=dict[str, Any])
async def get_state(loop: LoopDep) -> Response:
    """The latest snapshot: angles, predictions, attended joint, mode, task progress,
    loop timing and learner statistics (td_error, td_error_rms, ...)."""
    return Response(content=state_json(loop), media_type="application/json")


@router.get("/history")
async def get_history(loop: LoopDep, seconds: Annotated[float, Query(gt=0.0, le=3600.0)] = 10.0) -> HistoryRead:
    """Per-step arrays of the last ``seconds`` (as far back as the loop keeps history)."""
    h = loop.history(seconds)
    joints = list(loop.snapshot.task_joints)
    if h["angles_rad"].shape[1] != len(joints):  # the task changed between the two reads
        joints = [f"joint{i}" for i in range(h["angles_rad"].shape[1])]

    def per_joint(a: Any) -> dict[str, list[float | None]]:
        return {j: jsonable(a[:, i]) for i, j in enumerate(joints)}

    return HistoryRead(
        joints=joints, steps=len(h["t_s"]), t_s=jsonable(h["t_s"]), signal=jsonable(h["signal"]),
        attended=h["attended"].tolist(), toggle=h["toggle"].tolist(), dpcc_engaged=h["dpcc_engaged"].tolist(),
        angles_rad=per_joint(h["angles_rad"]), prediction_rad=per_joint(h["prediction_rad"]),
        td_error=per_joint(h["td_error"]),
    )


@router.websocket("/ws/state")
async def state_stream(websocket: WebSocket, loop: LoopDep,
                       hz: Annotated[float, Query(ge=1.0, le=30.0)] = 10.0) -> None:
    """Snapshots as JSON text messages at ``hz`` until the client closes."""
    await websocket.accept()

    async def watch_close() -> None:
        while (await websocket.receive())["type"] != "websocket.disconnect":
            pass  # clients have nothing to say; anything they send is ignored

    async def send_snapshots() -> None:
        period = 1.0 / hz
        next_t = time.monotonic()
        while True:
            await websocket.send_text(state_json(loop).decode())
            next_t += period
            await asyncio.sleep(max(0.0, next_t - time.monotonic()))

    tasks = [asyncio.create_task(watch_close()), asyncio.create_task(send_snapshots())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
        for t in tasks:
            try:
                await t
            except (asyncio.CancelledError, WebSocketDisconnect, RuntimeError, OSError):
                pass  # the client went away mid-send: nothing more to do
