"""Tasks as data: ``load_task("waypoints")``, ``load_task("maze")`` or a JSON path.

Layout files (``app/tasks/layouts/*.json``; format in ``docs/tasks.md``) name a
``type`` ("waypoints" or "maze") and the geometry in joint space; a new layout
needs no code.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any
from collections.abc import Callable

import numpy as np

from app.core.datafiles import read_named_json
from app.tasks.base import CircuitResult, Task, TaskEvent
from app.tasks.geometry import Polyline
from app.tasks.maze import MazeTask
from app.tasks.waypoints import Leg, WaypointTask

__all__ = ["Task", "TaskEvent", "CircuitResult", "WaypointTask", "MazeTask", "load_task", "task_from_dict",
           "LAYOUTS_DIR", "available_layouts"]

LAYOUTS_DIR = Path(__file__).resolve().parent / "layouts"


def available_layouts() -> list[str]:
    return sorted(p.stem for p in LAYOUTS_DIR.glob("*.json"))


def _vec(raw: dict[str, Any], joints: tuple[str, ...], what: str) -> np.ndarray:
    try:
        return np.array([float(raw[j]) for j in joints])
    except KeyError as e:
        raise ValueError(f"{what}: missing joint {e.args[0]!r}") from None


def _common(raw: dict[str, Any]) -> dict[str, Any]:
    joints = tuple(str(j) for j in raw["joints"])
    if len(joints) < 1 or len(set(joints)) != len(joints):
        raise ValueError("joints must be a non-empty list of distinct joint names")
    rng = raw["joint_range"]
    lo = np.array([float(rng[j][0]) for j in joints])
    hi = np.array([float(rng[j][1]) for j in joints])
    if not np.all(hi > lo):
        raise ValueError("joint_range: each range needs lo < hi")
    hold = float(raw.get("hold_s", 3.0))
    if not hold >= 0:
        raise ValueError("hold_s must be >= 0")
    return {"name": str(raw.get("name", raw["type"])), "joints": joints, "lo_rad": lo, "hi_rad": hi, "hold_s": hold}


def _waypoints(raw: dict[str, Any]) -> WaypointTask:
    c = _common(raw)
    joints = c["joints"]
    wps = {str(k): np.array([float(x) for x in v]) for k, v in raw["waypoints"].items()}
    for k, v in wps.items():
        if v.shape != (len(joints),):
            raise ValueError(f"waypoint {k}: needs {len(joints)} coordinates")
        if np.any(v < c["lo_rad"]) or np.any(v > c["hi_rad"]):
            raise ValueError(f"waypoint {k} lies outside joint_range")
    legs = []
    for leg in raw["circuit"]:
        to = str(leg["to"])
        if to not in wps:
            raise ValueError(f"circuit leg to unknown waypoint {to!r}")
        order = tuple(str(j) for j in leg.get("order", joints))
        if set(order) - set(joints):
            raise ValueError(f"leg to {to}: order names unknown joints {sorted(set(order) - set(joints))}")
        if len(set(order)) != len(order):
            raise ValueError(f"leg to {to}: order names a joint twice ({list(order)})")
        grasp = str(leg.get("grasp", ""))
        if grasp not in ("", "close", "open"):
            raise ValueError(f"leg to {to}: grasp must be \"close\" or \"open\", got {grasp!r}")
        legs.append(Leg(to, order + tuple(j for j in joints if j not in order), grasp))
    start = str(raw.get("start", next(iter(wps))))
    if start not in wps:
        raise ValueError(f"start waypoint {start!r} is not defined")
    if not legs or legs[-1].to != start:
        raise ValueError("the circuit must end at the start waypoint")
    start_rad = _vec(raw["start_rad"], joints, "start_rad") if "start_rad" in raw else wps[start].copy()
    tol = float(raw.get("tolerance_rad", 0.0175))
    if not tol > 0:
        raise ValueError("tolerance_rad must be positive")
    return WaypointTask(start_rad=start_rad, waypoints=wps, legs=tuple(legs), start=start, tolerance_rad=tol, **c)


def _maze(raw: dict[str, Any]) -> MazeTask:
    c = _common(raw)
    n = len(c["joints"])
    if n < 2:
        raise ValueError("a maze is laid out in the joint space of two or more joints")
    pts = np.array(raw["centerline"], dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != n:
        raise ValueError(f"centerline points need {n} coordinates (one per joint), got {pts.shape[1:]}")
    line = Polyline(pts)
    hw = float(raw["half_width_rad"])
    tol = float(raw.get("barrier_tolerance_rad", 0.02))
    if not (hw > 0 and tol > 0):
        raise ValueError("half_width_rad and barrier_tolerance_rad must be positive")
    if np.any(line.points < c["lo_rad"] - hw) or np.any(line.points > c["hi_rad"] + hw):
        raise ValueError("the centreline lies outside joint_range")
    start_rad = _vec(raw["start_rad"], c["joints"], "start_rad") if "start_rad" in raw else line.points[0].copy()
    if "hold_s" not in raw:  # _common defaults to the waypoints' 3 s; the maze holds 5 s
        c["hold_s"] = 5.0
    return MazeTask(start_rad=start_rad, centerline=line, half_width_rad=hw, barrier_tolerance_rad=tol, **c)


_TYPES: dict[str, Callable[[dict[str, Any]], Task]] = {"waypoints": _waypoints, "maze": _maze}


def task_from_dict(raw: dict[str, Any]) -> Task:
    """Build a task from a layout document; ValueError with the reason otherwise."""
    kind = raw.get("type")
    if kind not in _TYPES:
        raise ValueError(f"layout type must be one of {sorted(_TYPES)}, got {kind!r}")
    try:
        return _TYPES[kind](raw)
    except (KeyError, TypeError, IndexError) as e:
        raise ValueError(f"bad {kind} layout: {type(e).__name__}: {e}") from None


def load_task(name_or_path: str | Path) -> Task:
    """A task from a built-in layout name or a path to a layout JSON file."""
    _, raw = read_named_json(
        name_or_path, LAYOUTS_DIR, what="layout",
        unknown=lambda: f"unknown task {str(name_or_path)!r}; built-in layouts: {available_layouts()} (or give a .json path)")
    return task_from_dict(raw)
