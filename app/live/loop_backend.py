"""The live loop's arm backend: how it is built, placed and swapped at a step boundary.

* :func:`backend_options`: a live simulated arm gets a watchdog (a dead loop must
  not leave it moving) and a tracking check (stuck, late or noisy readings are a
  fault), which headless runs do without;
* :func:`place_sim_arm`: a simulated arm starts at the task's start pose (a real
  arm stays where it is);
* :func:`swap_backend`: the new backend is built first (a bad name or option
  touches nothing), the old one is told to hold and disconnected, the new one
  connected; if that fails the old one is reconnected and the error re-raised.

The loop (:meth:`app.live.loop.ControlLoop.set_backend`) then gives the session the
new backend with :meth:`Session.with_backend`, which keeps the learner.
"""

from __future__ import annotations

from contextlib import suppress
from typing import Any

from app.arms.base import ArmBackend, BackendError, make_backend
from app.arms.config import ArmConfig
from app.core.clock import Clock
from app.tasks import Task

__all__ = ["backend_options", "place_sim_arm", "swap_backend"]


def backend_options(backend: str, options: dict[str, Any] | None) -> dict[str, Any]:
    """``options`` with the live loop's defaults for ``backend`` filled in."""
    opts = dict(options or {})
    if backend == "sim":
        opts.setdefault("watchdog_s", 0.25)  # a dead loop must not leave the arm moving
        opts.setdefault("tracking_tolerance_rad", 0.003)  # stuck, late or noisy: a fault
    return opts


def place_sim_arm(backend: ArmBackend, arm: ArmConfig, task: Task) -> None:
    """Put a simulated arm at the task's start pose (real arms stay where they are)."""
    from app.arms.sim import SimulatedArm

    if isinstance(backend, SimulatedArm):
        q = backend.angles_rad.copy()
        for j, v in zip(task.joints, task.start_rad, strict=True):
            q[arm.index(j)] = v
        backend.angles_rad = q


def swap_backend(old: ArmBackend, name: str, arm: ArmConfig, options: dict[str, Any], *, task: Task,
                 clock: Clock) -> ArmBackend:
    """Replace ``old`` by a connected new backend ``name`` for ``arm`` and return it.

    ValueError for a bad name or option, or an arm without the task's joints (nothing
    touched); BackendError when the new one cannot be reached (``old`` is connected
    again)."""
    new = make_backend(name, arm, clock=clock, **options)  # bad names/options: nothing touched
    for j in task.joints:
        arm.index(j)  # the new arm must have the task's joints
    with suppress(Exception):
        old.hold()
    old.disconnect()
    try:
        place_sim_arm(new, arm, task)
        new.connect()
    except (BackendError, OSError) as e:
        old.connect()
        raise BackendError(f"{name}: {e}") from None
    return new
