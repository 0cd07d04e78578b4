"""The HTTP API of a replay (``serve --replay``): the replayed state, read-only.

The same paths as the live API where they read (``GET /api/health``,
``GET /api/state`` with the same snapshot document, ``GET /api/settings`` with the
settings in force at the play position), plus ``GET /api/replay`` (position, speed,
playing). Every request that would change something (``POST``, ``PUT``, ``PATCH``,
``DELETE`` under ``/api``) gets 409 with the reason: a replay has no arm and no
loop to steer. The play position is moved from the dashboard's replay controls.
The access rules are the live API's (:class:`app.live.security.SecurityMiddleware`).
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse, RedirectResponse, Response

from app.live.replay_source import ReplaySource
from app.live.routers.deps import jsonable
from app.live.security import SecurityConfig, SecurityMiddleware

__all__ = ["create_replay_app", "READ_ONLY_MESSAGE"]

READ_ONLY_MESSAGE = ("replay of a recorded session: read-only, nothing moves an arm "
                     "(run serve without --replay to drive one)")


def create_replay_app(source: ReplaySource, *, viser_port: int | None = None,
                      security: SecurityConfig | None = None) -> FastAPI:
    """The read-only API of ``source``."""
    api = FastAPI(title="DPCC replay", summary="A recorded session played back, read-only")
    api.add_middleware(SecurityMiddleware, config=security if security is not None else SecurityConfig())

    @api.get("/api/health")
    async def health() -> dict[str, Any]:
        snap = source.snapshot
        return {"status": "ok", "mode": "replay", "step": snap.step, "t_s": snap.t_s, "fault": snap.fault,
                "viser_port": viser_port, "rate_hz": snap.control.get("rate_hz")}

    @api.get("/api/state")
    async def state() -> dict[str, Any]:
        return jsonable(source.snapshot.to_dict())

    @api.get("/api/settings")
    async def settings() -> dict[str, Any]:
        snap = source.snapshot
        return jsonable({**snap.control, **snap.learner, "input_source": snap.input_source})

    @api.get("/api/replay")
    async def replay() -> dict[str, Any]:
        return jsonable(source.status())

    @api.get("/", include_in_schema=False)
    async def index(request: Request) -> Response:
        # No input page in a replay: the page address serve prints leads to the dashboard.
        if viser_port is None:
            return JSONResponse({"detail": "replay without a dashboard: see /api/state and /api/replay"})
        host = request.url.hostname or "127.0.0.1"
        return RedirectResponse(f"http://{host if ':' not in host else f'[{host}]'}:{viser_port}/")

    @api.api_route("/api/{path:path}", methods=["POST", "PUT", "PATCH", "DELETE"], include_in_schema=False)
    async def refuse(path: str) -> JSONResponse:
        return JSONResponse(status_code=409, content={"detail": READ_ONLY_MESSAGE})

    return api
