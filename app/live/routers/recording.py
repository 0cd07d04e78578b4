"""The session recording: ``GET /api/recording`` and downloads of its two files.

The files grow while they are downloaded (the recorder appends every step), so a
download is the prefix up to the last complete line at request time, sent with
a matching Content-Length, rather than "the file until EOF".
"""

from __future__ import annotations

import os
from pathlib import Path
from collections.abc import Iterator

from fastapi import APIRouter, HTTPException
from fastapi.responses import StreamingResponse

from app.live.loop import ControlLoop
from app.live.routers.deps import LoopDep
from app.live.schemas import RecordingRead

router = APIRouter(prefix="/recording", tags=["recording"])

_CHUNK = 64 * 1024


def recording_read(loop: ControlLoop) -> RecordingRead:
    rec = loop.recorder
    if rec is None:
        return RecordingRead(enabled=False, folder=None, rows=0, dropped=0)
    return RecordingRead(enabled=True, folder=str(rec.folder), rows=rec.written, dropped=rec.dropped)


def _complete_lines_size(path: Path) -> int:
    """Bytes up to and including the last newline (a torn last line is left out)."""
    size = path.stat().st_size
    with path.open("rb") as f:
        end = size
        while end > 0:
            start = max(0, end - _CHUNK)
            f.seek(start)
            block = f.read(end - start)
            i = block.rfind(b"\n")
            if i >= 0:
                return start + i + 1
            end = start
    return 0


def _read_prefix(path: Path, n: int) -> Iterator[bytes]:
    with path.open("rb") as f:
        while n > 0:
            chunk = f.read(min(_CHUNK, n))
            if not chunk:
                return
            n -= len(chunk)
            yield chunk


def _download(loop: ControlLoop, which: str, media_type: str) -> StreamingResponse:
    rec = loop.recorder
    if rec is None:
        raise HTTPException(404, detail="this session is not being recorded (serve --record-dir)")
    path = rec.steps_path if which == "steps" else rec.events_path
    if not path.is_file():
        raise HTTPException(404, detail=f"{path.name} does not exist yet")
    n = _complete_lines_size(path)
    session = os.path.basename(rec.folder)
    headers = {"Content-Length": str(n),
               "Content-Disposition": f'attachment; filename="{session}-{path.name}"'}
    return StreamingResponse(_read_prefix(path, n), media_type=media_type, headers=headers)


@router.get("")
async def get_recording(loop: LoopDep) -> RecordingRead:
    return recording_read(loop)


@router.get("/steps.csv", response_class=StreamingResponse,
            responses={200: {"content": {"text/csv": {}}}, 404: {"description": "not recording"}})
def download_steps(loop: LoopDep) -> StreamingResponse:
    """One row per control step (header first)."""
    return _download(loop, "steps", "text/csv")


@router.get("/events.jsonl", response_class=StreamingResponse,
            responses={200: {"content": {"application/jsonl": {}}}, 404: {"description": "not recording"}})
def download_events(loop: LoopDep) -> StreamingResponse:
    """Settings changes, toggles, task events and faults: one JSON object a line."""
    return _download(loop, "events", "application/jsonl")
