"""A :class:`Session` on a simulated arm and clock, the arm at the task's start (for tests).

The setup every session-level test of a learner or an assistance repeats: load the task,
put the simulated Bento Arm's task joints at the task's start angles (the others at 0),
connect it, build the session. Time passes only when the test advances the clock.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from app.arms.config import load_arm_config
from app.arms.sim import SimulatedArm
from app.session.clock import SimClock
from app.session.session import Session
from app.tasks import load_task

__all__ = ["sim_session"]


def sim_session(task_name: str = "waypoints", *, at_rad: Mapping[str, float] | None = None,
                arm: str = "bento_arm", **session_options: Any) -> Session:
    """A session of ``task_name`` on a connected :class:`SimulatedArm` at the task's start
    (``at_rad``: other angles for named joints), on its own :class:`SimClock`
    (``session.clock``). ``session_options`` go to :class:`Session` (``assist=``, ...)."""
    task = load_task(task_name)
    clock = SimClock()
    cfg = load_arm_config(arm)
    q0 = np.zeros(cfg.n_joints)
    q0[[cfg.index(j) for j in task.joints]] = task.start_rad
    for name, angle_rad in (at_rad or {}).items():
        q0[cfg.index(name)] = angle_rad
    backend = SimulatedArm(cfg, clock=clock, initial_rad=q0)
    backend.connect()
    return Session(backend, task, clock, **session_options)
