"""What a person doing a task can know about it: geometry, targets, instructions.

The simulated user reads the task only through these read-only views, so it cannot
depend on the control mode, the phase, the predictions or the scoring: what it
gets is what the paper's participant had in front of them (the screen or the maze,
which waypoint or barrier is next, the instructed order of a leg, the sound that
ends a hold). A view has no ``phase`` and no ``mode``; its geometry is copied and
made read-only.
"""

from __future__ import annotations

import numpy as np

from app.tasks import MazeTask, Task, WaypointTask
from app.tasks.geometry import Polyline

__all__ = ["MazeView", "WaypointView", "TaskView", "view_of"]


def _frozen(a: np.ndarray) -> np.ndarray:
    b = np.array(a, dtype=np.float64)
    b.flags.writeable = False
    return b


class WaypointView:
    """The waypoint screen: the next waypoint, its tolerance, the leg's instructed order."""

    kind = "waypoints"
    __slots__ = ("_task", "joints", "tolerance_rad", "_order_ix", "_targets")

    def __init__(self, task: WaypointTask) -> None:
        self._task = task
        self.joints = tuple(task.joints)
        self.tolerance_rad = float(task.tolerance_rad)
        self._targets = {k: _frozen(v) for k, v in task.waypoints.items()}
        self._order_ix: dict[tuple[str, ...], list[int]] = {}

    @property
    def target_rad(self) -> np.ndarray:
        return self._targets[self._task.target_name]

    @property
    def order(self) -> list[int]:
        """Joint indices in the instructed order of the current leg."""
        o = self._task.order
        ix = self._order_ix.get(o)
        if ix is None:
            ix = self._order_ix[o] = [self.joints.index(j) for j in o]
        return ix

    @property
    def leg_key(self) -> tuple[int, int]:
        """Changes when a leg starts (the hold-complete sound)."""
        return (len(self._task.circuits), self._task.leg_index)


class MazeView:
    """The maze in front of the user: the corridor, the barriers, which one is next."""

    kind = "maze"
    __slots__ = ("_task", "joints", "centerline", "half_width_rad", "barrier_tolerance_rad", "lo_rad", "hi_rad",
                 "_ends")

    def __init__(self, task: MazeTask) -> None:
        self._task = task
        self.joints = tuple(task.joints)
        self.centerline = Polyline(task.centerline.points.copy())
        self.half_width_rad = float(task.half_width_rad)
        self.barrier_tolerance_rad = float(task.barrier_tolerance_rad)
        self.lo_rad = _frozen(task.lo_rad)
        self.hi_rad = _frozen(task.hi_rad)
        self._ends = {"start": _frozen(task.centerline.points[0]), "turn": _frozen(task.centerline.points[-1])}

    @property
    def target(self) -> str:
        """"start" (green barrier) or "turn" (yellow barrier)."""
        return self._task.target

    @property
    def target_rad(self) -> np.ndarray:
        return self._ends[self._task.target]

    @property
    def leg_key(self) -> tuple[int, str]:
        return (len(self._task.circuits), self._task.target)


TaskView = MazeView | WaypointView


def view_of(task: Task | TaskView) -> TaskView:
    """The read-only view of ``task`` (a view is returned as it is)."""
    if isinstance(task, (MazeView, WaypointView)):
        return task
    if isinstance(task, MazeTask):
        return MazeView(task)
    if isinstance(task, WaypointTask):
        return WaypointView(task)
    raise ValueError(f"no user model for task kind {getattr(task, 'kind', type(task).__name__)!r}")
