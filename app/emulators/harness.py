"""Helpers for running a session against an emulated arm and judging how it followed.

:class:`BackendRecorder` wraps a backend's ``read`` and ``send`` to log what
the session saw and what it commanded, with wall-clock times;
:func:`path_error` compares the joint path the session read back with the path
its own commands describe (:func:`commanded_path`: the integral of the
velocities actually sent).
:func:`start_ticks` places an emulated arm at a task's start pose.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from app.arms.base import ArmBackend, ArmReading
from app.arms.config import ArmConfig
from app.tasks import Task

__all__ = ["BackendRecorder", "commanded_path", "path_error", "start_ticks"]


def start_ticks(config: ArmConfig, task: Task) -> dict[int, int]:
    """Servo id -> tick of the task's start pose (other joints at their zero tick)."""
    q = np.zeros(config.n_joints)
    for name, v in zip(task.joints, task.start_rad, strict=True):
        q[config.index(name)] = v
    ticks = np.rint(config.rad_to_ticks(q)).astype(int)
    return {j.servo_id: int(t) for j, t in zip(config.joints, ticks, strict=True)}


class BackendRecorder:
    """Logs every successful ``read`` and ``send`` of ``backend`` (wraps the instance)."""

    def __init__(self, backend: ArmBackend, clock: Callable[[], float] = time.monotonic) -> None:
        self.backend = backend
        self.reads: list[tuple[float, np.ndarray]] = []
        self.sends: list[tuple[float, np.ndarray]] = []
        read, send = backend.read, backend.send

        def logged_read() -> ArmReading:
            r = read()
            self.reads.append((clock(), r.angles_rad.copy()))
            return r

        def logged_send(velocity_rad_s: np.ndarray) -> np.ndarray:
            sent = send(velocity_rad_s)
            self.sends.append((clock(), np.array(sent, dtype=np.float64)))
            return sent

        backend.read = logged_read  # type: ignore[method-assign]
        backend.send = logged_send  # type: ignore[method-assign]


def commanded_path(sends: list[tuple[float, np.ndarray]], t0: float, t1: float,
                   command_horizon_s: float | None = None) -> np.ndarray:
    """Displacement the sends command over [t0, t1]: each velocity holds until the next
    send, or for at most ``command_horizon_s`` (a servo backend's goal runs that far
    ahead, so a joint whose commands stop coming stops there)."""
    ts = np.array([t for t, _ in sends])
    vs = np.stack([v for _, v in sends])
    ends = np.append(ts[1:], np.inf)
    if command_horizon_s is not None:
        ends = np.minimum(ends, ts + command_horizon_s)
    lo = np.clip(ts, t0, t1)
    hi = np.clip(ends, t0, t1)
    return ((hi - lo)[:, None] * vs).sum(axis=0)


def path_error(reads: list[tuple[float, np.ndarray]], sends: list[tuple[float, np.ndarray]],
               *, horizon_s: float | None = None, command_horizon_s: float | None = 0.15) -> np.ndarray:
    """|read angles - commanded path| per read after the first send, (n_reads, joints).

    The commanded path starts at the read before the first send and integrates
    the sent velocities (:func:`commanded_path`). With ``horizon_s`` the path
    restarts from the measured angles every ``horizon_s``: the error then shows
    how well the joints follow over that horizon rather than the drift of a
    whole run.
    """
    if not sends or not reads:
        return np.zeros((0, 0))
    t_first = sends[0][0]
    out = []
    anchor_t, anchor_q = None, None
    for t, q in reads:
        if t < t_first:
            anchor_t, anchor_q = t, q
            continue
        if anchor_t is None or anchor_q is None:
            anchor_t, anchor_q = t, q
            continue
        if horizon_s is not None and t - anchor_t > horizon_s:
            anchor_t, anchor_q = t, q
            out.append(np.zeros_like(q))
            continue
        out.append(np.abs(q - anchor_q - commanded_path(sends, anchor_t, t, command_horizon_s)))
    return np.array(out)
