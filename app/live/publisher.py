"""What the loop publishes for readers: immutable snapshots and a per-step history.

The loop thread calls :meth:`SnapshotPublisher.publish` after every step; readers on
other threads (API, dashboard) take :attr:`SnapshotPublisher.snapshot` (an immutable
:class:`Snapshot`, replaced as a whole, so a reader never sees half a step) and copies
of the recent history (:meth:`SnapshotPublisher.history`). The costlier parts (RMS TD
error over 10 s, loop timing percentiles, circuit dicts) are refreshed a few times a
second or when they change, not every tick.

What the assistance is doing is part of every snapshot (:class:`AssistView`): the
strategy in force and, per task joint, how strongly it assists now, its confidence,
the horizon in use and where it is taking the joint, so the dashboard's assistance
panel, ghost arm and joint-space marker read snapshots only.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from app.control.assist import AssistSelection
from app.live.scheduler import LoopTiming
from app.session.session import Session, StepRecord

__all__ = ["AssistView", "Snapshot", "History", "SnapshotPublisher", "assist_view"]


@dataclass(frozen=True)
class AssistView:
    """The assistance at one moment, per task joint (immutable; JSON under ``assist``).

    The attended joint is the user's: strength and confidence 0, target its angle.
    """

    name: str
    """As chosen (a strategy or an alias)."""
    strategy: str
    params: dict[str, float]
    strength: tuple[float, ...]
    """How strongly each joint is assisted this step, 0 (plain TPC) to 1. ``paper``: 1 for
    the unattended joints while DPCC is engaged (Eq. 1 applies in full), else 0."""
    confidence: tuple[float, ...] | None
    """The strategy's confidence per joint, 0 to 1 (None: the strategy has none, e.g.
    ``paper``, which always trusts its prediction, or ``none``)."""
    horizon_steps: tuple[float, ...]
    """Horizon in use per joint (``paper``: its GVFs' ``1 / (1 - gamma)``; 0: not assisting)."""
    horizon_s: tuple[float, ...]
    """The same in seconds at the loop's rate."""
    target_rad: tuple[float, ...] | None
    """Where the strategy takes each joint (None: it reports none; ``paper`` heads for the
    raw prediction)."""
    ghost_rad: tuple[float, ...]
    """Where the dashboard draws each joint's future (the ghost arm, the joint-space
    marker): the strategy's target where it assists now (strength > 0), else the raw
    prediction."""


@functools.lru_cache(maxsize=8)
def _params(sel: AssistSelection) -> dict[str, float]:
    """A selection's parameters as a dict, built once per selection (it is immutable);
    readers get copies (:meth:`Snapshot.to_dict`)."""
    return sel.params.to_dict()


def assist_view(s: Session, rec: StepRecord | None, prediction_rad: tuple[float, ...] | None = None) -> AssistView:
    """What ``s``'s assistance did in step ``rec`` (None: before the first step).

    Plain floats, not numpy: this runs every tick on the loop thread and the vectors are
    a few joints long (~5 us instead of ~30)."""
    sel = s.assist.selection
    n = len(s.joints)
    pred = prediction_rad if prediction_rad is not None else tuple(float(x) for x in s.prediction)
    rate_hz = s.control.rate_hz
    # Engaged: DPCC, the gate open (the user moves, no toggle hold), no fault this step.
    engaged = rec is not None and rec.dpcc_engaged and rec.fault is None
    out = s.assist.output if engaged else None
    has_confidence = sel.strategy.drives and sel.strategy_name != "paper"
    zeros = (0.0,) * n
    confidence: tuple[float, ...] | None
    target: tuple[float, ...] | None
    if out is None:  # not assisting now, or paper (its own fast step reports nothing)
        if engaged and sel.strategy_name == "paper":
            att = s.state.attended
            g = tuple(s.learner_settings.gamma)
            gamma = g if len(g) == n else g[:1] * n
            strength = tuple(0.0 if i == att else 1.0 for i in range(n))
            horizon = tuple(0.0 if i == att else 1.0 / (1.0 - gamma[i]) for i in range(n))
        else:
            strength = horizon = zeros
        confidence = zeros if has_confidence else None
        target, ghost = None, pred
    else:
        strength = tuple(out.strength.tolist())
        horizon = tuple(out.horizon_steps.tolist())
        confidence = tuple(out.confidence.tolist()) if has_confidence else None
        target = tuple(out.target_rad.tolist())
        ghost = tuple(t if st > 0 else p for t, st, p in zip(target, strength, pred, strict=True))
    return AssistView(
        name=sel.name, strategy=sel.strategy_name, params=_params(sel), strength=strength, confidence=confidence,
        horizon_steps=horizon, horizon_s=tuple(h / rate_hz for h in horizon), target_rad=target, ghost_rad=ghost)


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
    assist: AssistView | None = None
    """What the assistance is doing (None: not known, e.g. a replay of an older recording)."""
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
        prediction = tuple(float(x) for x in s.prediction)
        snap = Snapshot(
            t_s=now_s() if rec is None else rec.t_s,
            step=s.step_index,
            running=running,
            mode=s.control.mode,
            joints=arm_joints,
            angles_all_rad=tuple(float(x) for x in s.angles_all),
            task_joints=s.joints,
            angles_rad=tuple(float(x) for x in s.angles),
            prediction_rad=prediction,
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
            assist=assist_view(s, rec, prediction),
            switching={"name": s.switching.name,
                       "next_joints": [s.joints[j] for j in s.switching.offer(s.state.attended)[:-1]]},
        )
        self._snapshot = snap
        return snap
