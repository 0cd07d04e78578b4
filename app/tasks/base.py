"""What every task shares: joints, effective range, circuit bookkeeping.

A task watches the joint angles and tells when a circuit starts and ends; the
session tells it about toggles and the contacts it counts itself. Per circuit it
records toggles, time and contacts: the measures of the paper's Table I.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

__all__ = ["Task", "CircuitResult", "TaskEvent"]


@dataclass(frozen=True)
class CircuitResult:
    index: int
    """0-based circuit number within the session."""
    phase: str
    """Control mode during the circuit ("tpc" or "dpcc")."""
    toggles: int
    time_s: float
    contacts: int
    t_start_s: float
    t_end_s: float
    switch_time_s: float = 0.0
    """Time spent switching joints: from the first toggle of each switch to the first
    movement of the joint it reached (summed over the circuit's switches)."""
    grasps: int = 0
    """Objects picked up and put down (tasks with grasp legs; 0 for the others)."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class TaskEvent:
    kind: str
    """"reached", "held", "left", "circuit_start", "circuit_done", "contact"."""
    t_s: float
    detail: str = ""


@dataclass
class Task(ABC):
    """Base class: subclasses implement :meth:`_update` and the geometry."""

    name: str
    joints: tuple[str, ...]
    lo_rad: np.ndarray
    """Effective joint range (lower end): normalisation of the features and the
    session's position limits ("a range covering the effective workspace of each
    experiment by a small margin")."""
    hi_rad: np.ndarray
    start_rad: np.ndarray
    """Where the arm starts."""
    hold_s: float
    circuits: list[CircuitResult] = field(default_factory=list)
    in_circuit: bool = False
    circuit_start_s: float = 0.0
    circuit_toggles: int = 0
    circuit_contacts: int = 0
    phase: str = "tpc"
    circuit_switch_s: float = 0.0
    circuit_grasps: int = 0
    switch_since_s: float | None = None
    """When the switch in progress began (its first toggle); None: no switch in progress."""

    kind = "task"

    def reset(self) -> None:
        self.circuits = []
        self.in_circuit = False
        self.circuit_toggles = 0
        self.circuit_contacts = 0
        self.circuit_switch_s = 0.0
        self.circuit_grasps = 0
        self.switch_since_s = None
        self._reset_progress()

    def on_toggle(self, t_s: float | None = None) -> None:
        """A toggle; at ``t_s`` (when given) it may start a switch (see :meth:`on_move`)."""
        if self.in_circuit:
            self.circuit_toggles += 1
        if t_s is not None and self.switch_since_s is None:
            self.switch_since_s = t_s

    def on_move(self, t_s: float) -> None:
        """The user drives a joint at ``t_s``: a switch in progress ends here. Its time
        counts to the circuit in progress (from the circuit's start at the earliest)."""
        since = self.switch_since_s
        if since is not None:
            self.switch_since_s = None
            if self.in_circuit:
                self.circuit_switch_s += t_s - max(since, self.circuit_start_s)

    def update(self, t_s: float, angles_rad: np.ndarray) -> list[TaskEvent]:
        """Advance the task with the angles of its joints at time ``t_s``."""
        return self._update(t_s, angles_rad)

    # -- helpers for subclasses ------------------------------------------------
    def _start_circuit(self, t_s: float) -> TaskEvent:
        self.in_circuit = True
        self.circuit_start_s = t_s
        self.circuit_toggles = 0
        self.circuit_contacts = 0
        self.circuit_switch_s = 0.0
        self.circuit_grasps = 0
        return TaskEvent("circuit_start", t_s, str(len(self.circuits)))

    def _finish_circuit(self, t_s: float) -> TaskEvent:
        r = CircuitResult(
            index=len(self.circuits), phase=self.phase, toggles=self.circuit_toggles,
            time_s=t_s - self.circuit_start_s, contacts=self.circuit_contacts,
            t_start_s=self.circuit_start_s, t_end_s=t_s, switch_time_s=self.circuit_switch_s,
            grasps=self.circuit_grasps,
        )
        self.circuits.append(r)
        self.in_circuit = False
        return TaskEvent("circuit_done", t_s, str(r.index))

    @abstractmethod
    def _reset_progress(self) -> None: ...

    @abstractmethod
    def _update(self, t_s: float, angles_rad: np.ndarray) -> list[TaskEvent]: ...

    @abstractmethod
    def progress(self) -> dict[str, Any]:
        """JSON-ready description of where the task stands (for the API and UI)."""

    @abstractmethod
    def layout(self) -> dict[str, Any]:
        """JSON-ready geometry (for drawing)."""
