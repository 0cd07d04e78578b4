"""``GET /api/metrics``: loop timing, Table-I summary so far, learner, recording, process, access."""

from __future__ import annotations

import os
import resource
import threading
import time
from typing import Any

import numpy as np
from fastapi import APIRouter, Request
from pydantic import BaseModel, Field

from app.live.routers.deps import LOOP_CALL_TIMEOUT_S, LoopDep, OptionsDep, jsonable
from app.live.routers.recording import recording_read
from app.live.routers.tasks import circuits_so_far, phase_summary
from app.live.schemas import LearnerStatsRead, MetricsRead, ProcessRead

router = APIRouter(tags=["status"])


class AccessClientRead(BaseModel):
    client: str = Field(description="peer address; behind a local proxy 'ADDRESS via 127.0.0.1' (X-Forwarded-For)")
    failed_attempts: int
    last_failure_age_s: float


class AccessRead(BaseModel):
    """Refused requests and failed token attempts (see app/live/auth_throttle.py), API and dashboard together."""

    refused: dict[str, int] = Field(description="refusals by HTTP status: 400 Host, 403 Origin, 401 token, 429 throttled")
    failed_token_attempts: int = Field(description="requests and WebSockets that presented a wrong token")
    throttled: int = Field(description="failed attempts answered 429 (too many of one client's waiting at once)")
    delay_s: float = Field(description="each failed attempt is answered after this delay, one at a time per client")
    clients: list[AccessClientRead] = Field(description="the clients with the most failed attempts")


class MetricsWithAccessRead(MetricsRead):
    access: AccessRead

_PAGE_BYTES = os.sysconf("SC_PAGE_SIZE")


def process_read(started_at_s: float) -> ProcessRead:
    try:
        with open("/proc/self/statm") as f:
            rss = int(f.read().split()[1]) * _PAGE_BYTES
    except (OSError, IndexError, ValueError):  # not Linux
        rss = 0
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ProcessRead(
        rss_bytes=rss, max_rss_bytes=ru.ru_maxrss * 1024, cpu_time_s=time.process_time(),
        cpu_user_s=ru.ru_utime, cpu_system_s=ru.ru_stime, threads=threading.active_count(),
        uptime_s=time.monotonic() - started_at_s,
    )


def access_read(request: Request) -> dict[str, Any]:
    return request.app.state.security.stats.read()


@router.get("/metrics")
def get_metrics(loop: LoopDep, options: OptionsDep, request: Request) -> MetricsWithAccessRead:
    snap = loop.snapshot
    # Timing statistics and weights belong to the loop thread: read them there
    # (the snapshot's timing is refreshed only every few ticks).
    timing = loop.call(loop.timing, LOOP_CALL_TIMEOUT_S)
    norms = loop.call(lambda: np.linalg.norm(loop.session.td.w, axis=0), LOOP_CALL_TIMEOUT_S)
    circuits = circuits_so_far(loop)
    return MetricsWithAccessRead(
        timing=jsonable(timing.to_dict()),
        circuits={"count": len(circuits), "phases": phase_summary(circuits)},
        learner=LearnerStatsRead(
            joints=list(snap.task_joints), td_error=jsonable(snap.td_error),
            td_error_rms=jsonable(snap.td_error_rms), weight_norm=jsonable(norms), settings=snap.learner,
        ),
        recording=recording_read(loop),
        process=process_read(options.started_at_s),
        access=AccessRead.model_validate(access_read(request)),
    )
