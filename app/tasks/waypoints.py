"""Experiment 1: a circuit of waypoints in joint space (Sherstan et al. 2015, sec. III).

The circuit starts at waypoint 1 (lower left), goes up and then right to 2 (the
middle), up to 3 (top), down to 2 and finally down and then left back to 1. A
waypoint is reached when the joints are within ``tolerance_rad`` (Euclidean, in
joint space) of its centre, and it must then be held for ``hold_s`` (3 s);
leaving the zone restarts the hold. A circuit begins when the hold at the start
waypoint completes and ends when the hold back at the start completes, so
circuits chain without a gap. The instructed path of each leg (``order``: which
joint to move first) is part of the layout: the simulated user follows it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.tasks.base import Task, TaskEvent

__all__ = ["WaypointTask", "Leg"]


@dataclass(frozen=True)
class Leg:
    to: str
    """Name of the waypoint this leg ends at."""
    order: tuple[str, ...]
    """Joints in the order the user is instructed to move them."""
    grasp: str = ""
    """``"close"``: holding this leg's waypoint grips the object (the hand's target is a
    grip angle); ``"open"``: it releases it. A release after a grip is one grasp completed."""


@dataclass
class WaypointTask(Task):
    waypoints: dict[str, np.ndarray] = field(default_factory=dict)
    legs: tuple[Leg, ...] = ()
    start: str = "1"
    tolerance_rad: float = 0.0175
    leg_index: int = -1
    """-1: approaching the start; i >= 0: heading for ``legs[i].to``."""
    zone_since_s: float | None = None
    carrying: bool = False
    """An object is gripped (a ``close`` leg held, its ``open`` leg not yet)."""

    kind = "waypoints"

    def _reset_progress(self) -> None:
        self.leg_index = -1
        self.zone_since_s = None
        self.carrying = False

    def _grasp_done(self) -> None:
        """The hold at the end of the current leg completed: grip or release."""
        if self.leg_index < 0:
            return
        g = self.legs[self.leg_index].grasp
        if g == "close":
            self.carrying = True
        elif g == "open" and self.carrying:
            self.carrying = False
            if self.in_circuit:
                self.circuit_grasps += 1

    @property
    def target_name(self) -> str:
        return self.start if self.leg_index < 0 else self.legs[self.leg_index].to

    @property
    def target_rad(self) -> np.ndarray:
        return self.waypoints[self.target_name]

    @property
    def order(self) -> tuple[str, ...]:
        return self.joints if self.leg_index < 0 else self.legs[self.leg_index].order

    def in_zone(self, angles_rad: np.ndarray, name: str | None = None) -> bool:
        c = self.waypoints[self.target_name if name is None else name]
        return float(np.hypot.reduce(angles_rad - c)) <= self.tolerance_rad

    def _update(self, t_s: float, angles_rad: np.ndarray) -> list[TaskEvent]:
        events: list[TaskEvent] = []
        if self.in_zone(angles_rad):
            if self.zone_since_s is None:
                self.zone_since_s = t_s
                events.append(TaskEvent("reached", t_s, self.target_name))
            elif t_s - self.zone_since_s >= self.hold_s - 1e-9:
                events.append(TaskEvent("held", t_s, self.target_name))
                self.zone_since_s = None
                self._grasp_done()
                if self.leg_index < 0:
                    events.append(self._start_circuit(t_s))
                    self.leg_index = 0
                elif self.leg_index == len(self.legs) - 1:
                    events.append(self._finish_circuit(t_s))
                    events.append(self._start_circuit(t_s))
                    self.leg_index = 0
                else:
                    self.leg_index += 1
        elif self.zone_since_s is not None:
            self.zone_since_s = None
            events.append(TaskEvent("left", t_s, self.target_name))
        return events

    def hold_remaining_s(self, t_s: float) -> float | None:
        return None if self.zone_since_s is None else max(0.0, self.hold_s - (t_s - self.zone_since_s))

    def progress(self) -> dict[str, Any]:
        return {
            "kind": self.kind, "target": self.target_name, "leg": self.leg_index,
            "in_circuit": self.in_circuit, "circuit": len(self.circuits),
            "holding": self.zone_since_s is not None, "toggles": self.circuit_toggles,
            "carrying": self.carrying, "grasps": self.circuit_grasps,
        }

    def layout(self) -> dict[str, Any]:
        return {
            "kind": self.kind, "name": self.name, "joints": list(self.joints),
            "joint_range": {j: [float(a), float(b)] for j, a, b in zip(self.joints, self.lo_rad, self.hi_rad, strict=True)},
            "waypoints": {k: v.tolist() for k, v in self.waypoints.items()},
            "legs": [{"to": leg.to, "order": list(leg.order), **({"grasp": leg.grasp} if leg.grasp else {})}
                     for leg in self.legs],
            "start": self.start, "tolerance_rad": self.tolerance_rad, "hold_s": self.hold_s,
        }
