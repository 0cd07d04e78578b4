"""The HTTP API of the live system: ``create_app(loop)``.

Everything is under ``/api`` (OpenAPI docs at ``/docs``); the browser input
page is served from ``/static`` and ``/`` redirects to it. The app only reads
the loop's published snapshots and sends it commands (``loop.call``); it never
owns the loop: whoever built the loop starts and stops it (``app.live.serve``,
the tests).

Handlers that wait for the loop thread are plain ``def`` functions, which
FastAPI runs in its thread pool, so the event loop never blocks on a step
boundary. Request bodies over ``max_body_bytes`` are refused with 413 (declared
or streamed size: FastAPI's own body limit), and request models forbid unknown
fields (422).

Access control is :class:`app.live.security.SecurityMiddleware` (outermost, so a
refused request never reaches a handler or the body parser): Host check, Origin
check for state changes and WebSockets, and the access token when one is set.
``create_app(loop)`` without ``security=`` checks Origin only (in-process tests
use the Host ``testserver``); ``python -m app serve`` always passes the full
configuration. There is no CORS middleware on purpose.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles

from app import resources
from app.live.loop import ControlLoop
from app.live.routers import ROUTERS
from app.live.routers.deps import ApiOptions, jsonable
from app.live.security import SecurityConfig, SecurityMiddleware
from app.live.settings import SettingsError

__all__ = ["create_app", "DEFAULT_STATIC_DIR", "DEFAULT_CHECKPOINT_DIR", "MAX_BODY_BYTES"]

DEFAULT_STATIC_DIR = resources.static_dir()
DEFAULT_CHECKPOINT_DIR = Path("runs/checkpoints")
MAX_BODY_BYTES = 64 * 1024


async def _validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    """FastAPI's 422 shape, with the field named in ``msg`` and without echoing the input
    (the input may be NaN, which is not JSON)."""
    detail = []
    for err in exc.errors():
        loc = [x if isinstance(x, int) else str(x) for x in err.get("loc", ())]
        field = ".".join(str(x) for x in loc[1:])
        msg = str(err.get("msg", "invalid value"))
        detail.append({"loc": loc, "msg": f"{field}: {msg}" if field else msg,
                       "type": str(err.get("type", "value_error"))})
    return JSONResponse(status_code=422, content={"detail": jsonable(detail)})


async def _settings_error(request: Request, exc: SettingsError) -> JSONResponse:
    return JSONResponse(status_code=422, content={
        "detail": [{"loc": ["body", *exc.field.split(".")], "msg": f"{exc.field}: {exc.message}", "type": "value_error"}]})


async def _loop_timeout(request: Request, exc: TimeoutError) -> JSONResponse:
    return JSONResponse(status_code=503, content={"detail": "the control loop did not answer in time"})


def create_app(
    loop: ControlLoop,
    *,
    viser_port: int | None = None,
    static_dir: Path | None = None,
    checkpoint_dir: Path | None = None,
    max_body_bytes: int = MAX_BODY_BYTES,
    security: SecurityConfig | None = None,
) -> FastAPI:
    """The API for ``loop``.

    Args:
        loop: the control loop (started and stopped by the caller).
        viser_port: the dashboard's port, reported by ``/api/health``.
        static_dir: the browser input page (default: ``static/``, see :mod:`app.resources`);
            mounted at ``/static`` if it exists.
        checkpoint_dir: learner save/load paths must lie inside it (default
            ``runs/checkpoints``).
        max_body_bytes: larger request bodies get 413.
        security: token, allowed Host values and cookie name (see :mod:`app.live.security`);
            None: no token, any Host, cross-origin state changes still refused.
    """
    api = FastAPI(
        title="DPCC live control",
        summary="Control loop, learner and task of the prosthetic-arm controller (Direct Predictive "
                "Collaborative Control)",
        max_body_size=max_body_bytes,
    )
    api.state.loop = loop
    api.state.security = security if security is not None else SecurityConfig()
    api.add_middleware(SecurityMiddleware, config=api.state.security)
    api.state.options = ApiOptions(checkpoint_dir=Path(checkpoint_dir or DEFAULT_CHECKPOINT_DIR),
                                   viser_port=viser_port)
    api.add_exception_handler(RequestValidationError, _validation_error)  # type: ignore[arg-type]
    api.add_exception_handler(SettingsError, _settings_error)  # type: ignore[arg-type]
    api.add_exception_handler(TimeoutError, _loop_timeout)  # type: ignore[arg-type]
    for router in ROUTERS:
        api.include_router(router, prefix="/api")

    static = Path(static_dir) if static_dir is not None else DEFAULT_STATIC_DIR
    if static.is_dir():
        api.mount("/static", StaticFiles(directory=static), name="static")

    @api.get("/favicon.ico", include_in_schema=False)
    async def favicon() -> Response:
        icon = static / "favicon.svg"
        if not icon.is_file():
            return Response(status_code=404)
        return FileResponse(icon, media_type="image/svg+xml")

    @api.get("/", include_in_schema=False)
    async def index() -> RedirectResponse:
        return RedirectResponse("/static/index.html")

    return api
