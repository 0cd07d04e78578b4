"""What the loop publishes for readers: immutable snapshots and a per-step history.

The loop thread calls :meth:`SnapshotPublisher.publish` after every step; readers on
other threads (API, dashboard) take :attr:`SnapshotPublisher.snapshot` (an immutable
:class:`Snapshot`, replaced as a whole, so a reader never sees half a step) and copies
of the recent history (:meth:`SnapshotPublisher.history`). The costlier parts (RMS TD
error over 10 s, loop timing percentiles, circuit dicts) are refreshed a few times a
second or when they change, not every tick.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from app.live.scheduler import LoopTiming
from app.session.session import Session, StepRecord

__all__ = ["Snapshot", "History", "SnapshotPublisher"]


@dataclass(frozen=True)
class Snapshot:
    """Everything a reader needs about one moment of the loop (immutable)."""

    t_s: float
    step: int
    running: bool
    mode: str
    joints: tuple[str, ...]
    """All of the arm's joints."""
    angles_all_rad: tuple[float, ...]
    task_joints: tuple[str, ...]
    angles_rad: tuple[float, ...]
    prediction_rad: tuple[float, ...]
    command_rad_s: tuple[float, ...]
    attended: str
    attended_index: int
    signal: float
    dpcc_engaged: bool
    fault: str | None
    input_source: str
    input_age_s: float | None
    task: dict[str, Any]
    circuits: tuple[dict[str, Any], ...]
    td_error: tuple[float, ...]
    td_error_rms: tuple[float, ...]
    """RMS TD error over the last ~10 s, per GVF."""
    timing: LoopTiming
    control: dict[str, Any]
    learner: dict[str, Any]
    recording: dict[str, Any]
    auto_dpcc_after: int | None
    plan: dict[str, Any] | None = None
    """The clinician's session plan (:class:`app.live.protocol.SessionPlan` as a dict), if any."""
    switching: dict[str, Any] | None = None
    """The switching strategy's name and ``next_joints``: the order the next toggle offers."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class History:
    """Ring buffer of recent steps for plots (written by the loop, copied by readers)."""

    def __init__(self, n: int, n_joints: int) -> None:
        self.n = n
        self.t = np.full(n, np.nan)
        self.angles = np.full((n, n_joints), np.nan)
        self.pred = np.full((n, n_joints), np.nan)
        self.td = np.full((n, n_joints), np.nan)
        self.attended = np.zeros(n, dtype=np.int64)
        self.toggle = np.zeros(n, dtype=bool)
        self.signal = np.zeros(n)
        self.engaged = np.zeros(n, dtype=bool)
        self.i = 0
        self.count = 0

    def push(self, r: StepRecord) -> None:
        i = self.i
        self.t[i] = r.t_s
        self.angles[i] = r.angles_rad
        self.pred[i] = r.prediction_rad
        self.td[i] = r.td_error
        self.attended[i] = r.attended
        self.toggle[i] = r.toggle
        self.signal[i] = r.signal
        self.engaged[i] = r.dpcc_engaged
        self.i = (i + 1) % self.n
        self.count = min(self.count + 1, self.n)

    def last_index(self, k: int) -> np.ndarray:
        """Ring positions of the last ``k`` steps, oldest first."""
        return (np.arange(self.i - k, self.i)) % self.n

    def read(self, last: int | None = None) -> dict[str, np.ndarray]:
        k = self.count if last is None else min(last, self.count)
        idx = self.last_index(k)
        return {"t_s": self.t[idx], "angles_rad": self.angles[idx], "prediction_rad": self.pred[idx],
                "td_error": self.td[idx], "attended": self.attended[idx], "toggle": self.toggle[idx],
                "signal": self.signal[idx], "dpcc_engaged": self.engaged[idx]}


class SnapshotPublisher:
    """Builds the loop's :class:`Snapshot` after each step and keeps the step history."""

    def __init__(self, history_s: float) -> None:
        self.history_s = history_s
        self._snapshot: Snapshot | None = None
        self._lock = threading.Lock()
        self._history = History(2, 1)
        self._td_rms: tuple[float, ...] | None = None
        self._td_rms_at = 0
        self._publishes = 0
        self._circuits_key: tuple[int, int] | None = None
        self._circuits: tuple[dict[str, Any], ...] = ()

    def new_session(self, rate_hz: float, n_joints: int) -> None:
        """Start an empty history for a new session."""
        with self._lock:
            self._history = History(max(2, int(self.history_s * rate_hz)), n_joints)

    def record(self, rec: StepRecord) -> None:
        with self._lock:
            self._history.push(rec)

    def history(self, steps: int | None = None) -> dict[str, np.ndarray]:
        """Copies of the last ``steps`` steps (all kept when None)."""
        with self._lock:
            return self._history.read(steps)

    @property
    def snapshot(self) -> Snapshot:
        snap = self._snapshot
        assert snap is not None, "nothing published yet"
        return snap

    def _td_rms_cached(self, s: Session) -> tuple[float, ...]:
        """RMS TD error over the last ~10 s, refreshed every 10 publishes (three times a second)."""
        h = self._history
        self._publishes += 1
        if self._td_rms is None or len(self._td_rms) != len(s.joints) or self._publishes - self._td_rms_at >= 10:
            k = min(h.count, int(10 * s.control.rate_hz))
            if k:
                self._td_rms = tuple(float(x) for x in np.sqrt(np.nanmean(h.td[h.last_index(k)] ** 2, axis=0)))
            else:
                self._td_rms = tuple(0.0 for _ in s.joints)
            self._td_rms_at = self._publishes
        return self._td_rms

    def _circuits_of(self, s: Session, settings: list[dict[str, Any]]) -> tuple[dict[str, Any], ...]:
        # Circuit dicts are rebuilt only when a circuit completes (not every tick), each
        # with the settings in force when it ended (k, mode, gamma) where the loop noted them.
        key = (id(s.task), len(s.task.circuits))
        if self._circuits_key != key:
            circuits = s.task.circuits[-200:]
            self._circuits = tuple({**c.to_dict(), **(settings[c.index] if c.index < len(settings) else {})}
                                   for c in circuits)
            self._circuits_key = key
        return self._circuits

    def publish(self, s: Session, rec: StepRecord | None, *, now_s: Callable[[], float], arm_joints: tuple[str, ...],
                running: bool, input_source: str, input_age_s: float | None, timing: LoopTiming,
                recording: dict[str, Any], auto_dpcc_after: int | None,
                circuit_settings: list[dict[str, Any]] | None = None,
                plan: dict[str, Any] | None = None) -> Snapshot:
        """Build and publish the snapshot of ``s`` after step ``rec`` (None: before the first)."""
        command = rec.command_rad_s if rec is not None else np.zeros(len(s.joints))
        snap = Snapshot(
            t_s=now_s() if rec is None else rec.t_s,
            step=s.step_index,
            running=running,
            mode=s.control.mode,
            joints=arm_joints,
            angles_all_rad=tuple(float(x) for x in s.angles_all),
            task_joints=s.joints,
            angles_rad=tuple(float(x) for x in s.angles),
            prediction_rad=tuple(float(x) for x in s.prediction),
            command_rad_s=tuple(float(x) for x in command),
            attended=s.joints[s.state.attended],
            attended_index=s.state.attended,
            signal=0.0 if rec is None else rec.signal,
            dpcc_engaged=False if rec is None else rec.dpcc_engaged,
            fault=s.fault,
            input_source=input_source,
            input_age_s=input_age_s,
            task={**s.task.progress(), "name": s.task.name},
            circuits=self._circuits_of(s, circuit_settings or []),
            td_error=tuple(float(x) for x in s.td.delta),
            td_error_rms=self._td_rms_cached(s),
            timing=timing,
            control=s.control.to_dict(),
            learner=s.learner_settings.to_dict(),
            recording=recording,
            auto_dpcc_after=auto_dpcc_after,
            plan=plan,
            switching={"name": s.switching.name,
                       "next_joints": [s.joints[j] for j in s.switching.offer(s.state.attended)[:-1]]},
        )
        self._snapshot = snap
        return snap
