"""``/api/settings``: read all live settings, change some of them atomically; and
``/api/settings/assists``: the assistance strategies a client may choose, with their parameters."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from starlette.concurrency import run_in_threadpool

from app.control.assist.fields import assist_catalogue
from app.live.routers.deps import LoopDep, validate_strict
from app.live.settings import SettingsUpdate, apply_settings, read_settings

router = APIRouter(prefix="/settings", tags=["settings"])


@router.get("")
async def get_settings(loop: LoopDep) -> dict[str, Any]:
    return read_settings(loop)


@router.patch("", responses={422: {"description": "a field is invalid: nothing was changed"}})
async def update_settings(body: SettingsUpdate, request: Request, loop: LoopDep) -> dict[str, Any]:
    """Change the given fields together at a step boundary (all or nothing); returns all settings."""
    # ``body`` documents the schema and is validated leniently by FastAPI; validate the
    # raw JSON strictly as well so that ``{"k": true}`` is refused rather than read as k = 1.
    update = validate_strict(SettingsUpdate, await request.body())
    return await run_in_threadpool(apply_settings, loop, update)


@router.get("/assists")
async def get_assists() -> dict[str, Any]:
    """Every assistance name ``PATCH /api/settings {"assist": NAME}`` accepts: its strategy, a
    one-line summary and its parameters (default, range, slider step, doc), read from the
    strategies' own parameter tables."""
    return {"assists": assist_catalogue()}
