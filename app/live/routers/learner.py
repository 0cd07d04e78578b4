"""The learner: reset, save and load checkpoints (inside the checkpoint folder only)."""

from __future__ import annotations

import time
from pathlib import Path

from fastapi import APIRouter, HTTPException

from app.live.routers.deps import LOOP_CALL_TIMEOUT_S, LoopDep, OptionsDep, body_error, resolve_checkpoint_path
from app.live.schemas import CheckpointLoad, CheckpointRead, CheckpointSave
from app.session.checkpoint import CheckpointError

router = APIRouter(prefix="/learner", tags=["learner"])


def _path(root: Path, raw: str) -> Path:
    try:
        return resolve_checkpoint_path(root, raw)
    except ValueError as e:
        raise body_error("path", str(e)) from None


def _read(root: Path, p: Path) -> CheckpointRead:
    return CheckpointRead(path=str(p.relative_to(root.resolve())), file=str(p))


@router.post("/reset")
def reset_learner(loop: LoopDep) -> dict[str, bool]:
    """Forget everything learned (weights back to the paper's initialisation)."""
    loop.call(lambda: loop.session.reset_learner(), LOOP_CALL_TIMEOUT_S)
    return {"reset": True}


@router.post("/save", responses={422: {"description": "path outside the checkpoint folder"}})
def save_learner(loop: LoopDep, options: OptionsDep, body: CheckpointSave | None = None) -> CheckpointRead:
    root = options.checkpoint_dir
    raw = body.path if body is not None and body.path is not None else \
        f"{loop.snapshot.task['name']}-{time.strftime('%Y%m%d-%H%M%S')}.npz"
    p = _path(root, raw)
    saved = loop.call(lambda: loop.save_checkpoint(p), LOOP_CALL_TIMEOUT_S)
    return _read(root, Path(saved))


@router.post("/load", responses={404: {"description": "no such checkpoint"},
                                 422: {"description": "corrupt or incompatible checkpoint, or path outside "
                                                      "the checkpoint folder: nothing was changed"}})
def load_learner(body: CheckpointLoad, loop: LoopDep, options: OptionsDep) -> CheckpointRead:
    root = options.checkpoint_dir
    p = _path(root, body.path)
    if not p.is_file():
        raise HTTPException(404, detail=f"no checkpoint {body.path!r} in {root.resolve()}")
    try:
        loop.call(lambda: loop.load_checkpoint(p), LOOP_CALL_TIMEOUT_S)
    except CheckpointError as e:
        raise body_error("path", str(e), "checkpoint_error") from None
    return _read(root, p)
