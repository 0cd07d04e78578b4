"""Experiment 2: the angle maze (Sherstan et al. 2015, sec. IV), in joint space.

The paper's maze was a wire corridor touched by a rod on the gripper. We lay it
out in the joint space of the two joints used (shoulder rotation, elbow flexion)
rather than in task space: the corridor is a polyline of joint-angle points with
a half-width, so "inside the maze" is "within ``half_width_rad`` of the
centreline". This keeps the task independent of the rod length and the arm's
mounting, and its diagonal section is exactly what TPC cannot do without
toggling. (The dashboard draws the corridor in 3-D through the arm's forward
kinematics.) The same task runs in the joint space of three or more joints (a
corridor polyline in 3-D joint space: ``corridor3``); distances are then Euclidean
over all the task's joints.

A green barrier at the start of the centreline and a yellow one at its end each
expose a contact zone of ``barrier_tolerance_rad`` around the centreline's end
point. A circuit: hold ``hold_s`` (5 s) at the start barrier, which starts the
circuit, move to the turn-around barrier, hold 5 s, return, hold 5 s at the
start: the circuit ends and the next begins. Wall contacts (leaving the
corridor) are counted once per excursion, with 2 mrad of hysteresis so noise on
the boundary is not many contacts; they are not blocked (the paper did not
penalise them either).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.tasks.base import Task, TaskEvent
from app.tasks.geometry import Polyline

__all__ = ["MazeTask"]

_HYSTERESIS_RAD = 0.002


@dataclass
class MazeTask(Task):
    centerline: Polyline = field(default=None)  # type: ignore[assignment]
    half_width_rad: float = 0.04
    barrier_tolerance_rad: float = 0.02
    target: str = "start"
    """"start" (green barrier) or "turn" (yellow barrier)."""
    outbound: bool = False
    """True while heading for the turn-around barrier within a circuit."""
    zone_since_s: float | None = None
    touching: bool = False
    total_contacts: int = 0

    kind = "maze"

    def __post_init__(self) -> None:
        p = self.centerline.points
        self._barrier_xy = {"start": (float(p[0, 0]), float(p[0, 1])), "turn": (float(p[-1, 0]), float(p[-1, 1]))}
        self._planar = p.shape[1] == 2
        """Two joints: the per-step geometry on plain floats (the paper's maze)."""

    def _reset_progress(self) -> None:
        self.target = "start"
        self.outbound = False
        self.zone_since_s = None
        self.touching = False
        self.total_contacts = 0

    @property
    def barriers(self) -> dict[str, np.ndarray]:
        return {"start": self.centerline.points[0], "turn": self.centerline.points[-1]}

    @property
    def target_rad(self) -> np.ndarray:
        return self.centerline.points[0 if self.target == "start" else -1]

    def wall_distance(self, angles_rad: np.ndarray) -> float:
        """Distance from the centreline (> half_width: touching a wall)."""
        if self._planar:
            return self.centerline.project_point(float(angles_rad[0]), float(angles_rad[1]))[0]
        return float(self.centerline.project(angles_rad)[0][0])

    def _update(self, t_s: float, angles_rad: np.ndarray) -> list[TaskEvent]:
        events: list[TaskEvent] = []
        if self._planar:
            x, y = angles_rad.tolist()[:2]
            dist = self.centerline.distance_point(x, y)
        else:
            dist = float(self.centerline.project(angles_rad)[0][0])
        if not self.touching and dist > self.half_width_rad:
            self.touching = True
            self.total_contacts += 1
            if self.in_circuit:
                self.circuit_contacts += 1
            events.append(TaskEvent("contact", t_s))
        elif self.touching and dist < self.half_width_rad - _HYSTERESIS_RAD:
            self.touching = False

        if self._planar:
            tx, ty = self._barrier_xy[self.target]
            in_zone = math.hypot(x - tx, y - ty) <= self.barrier_tolerance_rad
        else:
            in_zone = float(np.hypot.reduce(angles_rad - self.target_rad)) <= self.barrier_tolerance_rad
        if in_zone:
            if self.zone_since_s is None:
                self.zone_since_s = t_s
                events.append(TaskEvent("reached", t_s, self.target))
            elif t_s - self.zone_since_s >= self.hold_s - 1e-9:
                events.append(TaskEvent("held", t_s, self.target))
                self.zone_since_s = None
                if self.target == "turn":
                    self.target = "start"
                else:
                    if self.in_circuit:
                        events.append(self._finish_circuit(t_s))
                    events.append(self._start_circuit(t_s))
                    self.target = "turn"
        elif self.zone_since_s is not None:
            self.zone_since_s = None
            events.append(TaskEvent("left", t_s, self.target))
        return events

    def hold_remaining_s(self, t_s: float) -> float | None:
        return None if self.zone_since_s is None else max(0.0, self.hold_s - (t_s - self.zone_since_s))

    def progress(self) -> dict[str, Any]:
        return {
            "kind": self.kind, "target": self.target, "in_circuit": self.in_circuit,
            "circuit": len(self.circuits), "holding": self.zone_since_s is not None,
            "toggles": self.circuit_toggles, "contacts": self.circuit_contacts, "touching": self.touching,
        }

    def layout(self) -> dict[str, Any]:
        return {
            "kind": self.kind, "name": self.name, "joints": list(self.joints),
            "joint_range": {j: [float(a), float(b)] for j, a, b in zip(self.joints, self.lo_rad, self.hi_rad, strict=True)},
            "centerline": self.centerline.points.tolist(), "half_width_rad": self.half_width_rad,
            "barrier_tolerance_rad": self.barrier_tolerance_rad, "hold_s": self.hold_s,
            "barriers": {k: v.tolist() for k, v in self.barriers.items()},
        }
