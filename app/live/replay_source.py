"""A recorded session played back as the loop's snapshots: ``serve --replay``.

:class:`ReplaySource` reads a session folder (:mod:`app.experiment.recorded`) and
publishes, for the step at the current play position, the same immutable
:class:`~app.live.publisher.Snapshot` the :class:`~app.live.loop.ControlLoop`
publishes, and the same per-step history, so the dashboard's scene, plots and
status draw a replay with their live code, unchanged. It offers the few parts of
the loop's reading interface the dashboard and the read-only API use
(``snapshot``, ``history``, ``session.task``, ``config.arm``, ``call``) and nothing
that steers: no backend is connected, nothing moves an arm.

Play position: while playing, session time advances at ``speed`` times the injected
clock (a :class:`~app.core.clock.SimClock` in tests, so play, pause and speed are
tested without sleeping); :meth:`seek` jumps to a session time. Playing stops at the
end. The task's progress (target, holding, touching, circuit count) is not recorded
per step: it is rebuilt by running the task on the recorded angles and toggles, the
way ``Session.step`` ran it live (with copies every minute of session time, so a
seek backwards does not start from the beginning).
"""

from __future__ import annotations

import copy
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app.arms.config import load_arm_config
from app.control.settings import CONTROL_FIELDS
from app.core.clock import Clock, RealClock
from app.experiment.recorded import RecordedSession, circuit_settings, read_recorded, settings_at
from app.learning.settings import LEARNER_FIELDS
from app.live.publisher import Snapshot
from app.live.scheduler import LoopTiming
from app.tasks import Task, load_task

__all__ = ["ReplaySource", "REPLAY_SPEEDS"]

REPLAY_SPEEDS: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
"""Speeds the dashboard offers (any positive speed is accepted)."""
_TASK_COPY_EVERY = 1800
"""Steps between kept copies of the replayed task (a minute at 30 Hz)."""
_CONTROL_KEYS = CONTROL_FIELDS.names


@dataclass(frozen=True)
class _Config:
    arm: str
    task: str


class _ReplaySession:
    """What the dashboard reads of a session: its task (for the layout) and joints."""

    def __init__(self, task: Task) -> None:
        self.task = task
        self.joints = task.joints


class ReplaySource:
    """Plays a recorded session as snapshots (see the module docstring).

    Thread-safe: the dashboard's update thread and the API read while the dashboard's
    controls seek, play and pause.
    """

    def __init__(self, folder: Path, *, clock: Clock | None = None) -> None:
        rec = read_recorded(Path(folder))
        self.recording: RecordedSession = rec
        self.clock = clock if clock is not None else RealClock()
        start = rec.timeline[0].state if rec.timeline else {}
        task_name = str(rec.task)
        self.config = _Config(arm=str(start.get("arm", "bento_arm")), task=task_name)
        self.session = _ReplaySession(load_task(task_name))
        arm = load_arm_config(self.config.arm)
        self.arm_joints: tuple[str, ...] = arm.joint_names
        self.joints: tuple[str, ...] = rec.joints
        cols = rec.columns
        self.t_s = np.asarray(cols["t_s"], dtype=np.float64)
        self.n_steps = len(self.t_s)
        self.angles = np.stack([cols[f"{j}_angle_rad"] for j in rec.joints], axis=1).astype(np.float64)
        self.pred = np.stack([cols[f"{j}_prediction_rad"] for j in rec.joints], axis=1).astype(np.float64)
        self.command = np.stack([cols[f"{j}_command_rad_s"] for j in rec.joints], axis=1).astype(np.float64)
        self.td = np.stack([cols[f"{j}_td_error"] for j in rec.joints], axis=1).astype(np.float64)
        names = {j: i for i, j in enumerate(rec.joints)}
        self.attended = np.array([names.get(str(a), 0) for a in cols["attended"]], dtype=np.int64)
        self.signal = np.asarray(cols["signal"], dtype=np.float64)
        self.toggle = np.asarray(cols["toggle"], dtype=np.float64).astype(bool)
        self.engaged = np.asarray(cols["dpcc_engaged"]).astype(bool)
        self.mode = np.asarray(cols["phase"], dtype=str)
        self.step_no = np.asarray(cols["step"], dtype=np.float64).astype(np.int64)
        fault = cols.get("fault")
        self.fault: np.ndarray | None = None if fault is None else np.asarray(fault, dtype=str)
        self._arm_index = [self.arm_joints.index(j) for j in rec.joints]
        sq = np.nan_to_num(self.td) ** 2
        self._td_sq_cum = np.vstack([np.zeros((1, len(rec.joints))), np.cumsum(sq, axis=0)])
        toggled = {int(ev["step"]) for ev in rec.events if ev.get("kind") == "toggle"}
        self._toggled = np.isin(self.step_no, np.array(sorted(toggled), dtype=np.int64))
        self.rate_hz = rec.rate_hz
        # As the live loop lists them: each circuit with the k, mode and gamma it ran with.
        self._circuit_dicts = [{**c.to_dict(), **{k: st[k] for k in ("k", "mode", "gamma") if k in st}}
                               for c, (st, _) in zip(rec.circuits, circuit_settings(rec), strict=True)]
        self.duration_s = float(self.t_s[-1] - self.t_s[0]) if self.n_steps else 0.0
        self._lock = threading.RLock()
        self._playing = False
        self._speed = 1.0
        self._anchor_t_s = float(self.t_s[0])
        self._anchor_clock_s = self.clock.now()
        self._task = load_task(task_name)
        self._task_i = -1
        self._task_copies: dict[int, Task] = {}
        self._cache: tuple[int, bool, Snapshot] | None = None

    # -- the play position ----------------------------------------------------------
    def _position_t_s(self) -> float:
        t = self._anchor_t_s
        if self._playing:
            t += (self.clock.now() - self._anchor_clock_s) * self._speed
            if t >= self.t_s[-1]:  # the end: stop there
                t = float(self.t_s[-1])
                self._playing = False
                self._anchor_t_s, self._anchor_clock_s = t, self.clock.now()
        return t

    @property
    def index(self) -> int:
        """The row of the recording shown now."""
        with self._lock:
            t = self._position_t_s()
            return int(np.clip(np.searchsorted(self.t_s, t + 1e-9, side="right") - 1, 0, self.n_steps - 1))

    @property
    def position_s(self) -> float:
        """Session time of the row shown now (s since the recording's first step)."""
        return float(self.t_s[self.index] - self.t_s[0])

    @property
    def playing(self) -> bool:
        with self._lock:
            self._position_t_s()
            return self._playing

    @property
    def speed(self) -> float:
        return self._speed

    def seek(self, position_s: float) -> None:
        """Show the step at ``position_s`` seconds from the start (clamped to the recording)."""
        with self._lock:
            self._anchor_t_s = float(np.clip(self.t_s[0] + float(position_s), self.t_s[0], self.t_s[-1]))
            self._anchor_clock_s = self.clock.now()

    def play(self) -> None:
        """Play from here (from the start again when at the end)."""
        with self._lock:
            t = self._position_t_s()
            if t >= self.t_s[-1]:
                t = float(self.t_s[0])
            self._anchor_t_s, self._anchor_clock_s = t, self.clock.now()
            self._playing = True

    def pause(self) -> None:
        with self._lock:
            self._anchor_t_s = self._position_t_s()
            self._anchor_clock_s = self.clock.now()
            self._playing = False

    def set_speed(self, speed: float) -> None:
        """Play ``speed`` times real time from now on (ValueError unless positive and finite)."""
        speed = float(speed)
        if not (np.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be positive, got {speed}")
        with self._lock:
            self._anchor_t_s = self._position_t_s()
            self._anchor_clock_s = self.clock.now()
            self._speed = speed

    def status(self) -> dict[str, Any]:
        """Where the replay stands (``GET /api/replay``)."""
        with self._lock:
            i = self.index
            return {"session": self.recording.folder.name, "task": self.config.task, "steps": self.n_steps,
                    "index": i, "step": int(self.step_no[i]), "position_s": float(self.t_s[i] - self.t_s[0]),
                    "duration_s": self.duration_s, "playing": self._playing, "speed": self._speed}

    # -- what the loop offers its readers ----------------------------------------------
    def call(self, fn: Any, timeout_s: float = 2.0) -> Any:
        """Run ``fn`` here and now (there is no loop thread to hand it to)."""
        return fn()

    @property
    def snapshot(self) -> Snapshot:
        """The loop's snapshot of the step at the play position."""
        with self._lock:
            i = self.index
            playing = self._playing
            if self._cache is not None and self._cache[0] == i and self._cache[1] == playing:
                return self._cache[2]
            snap = self._snapshot(i, playing)
            self._cache = (i, playing, snap)
            return snap

    def history(self, seconds: float | None = None) -> dict[str, np.ndarray]:
        """The recorded steps up to the play position (the last ``seconds``), in the
        layout of :meth:`app.live.publisher.History.read`."""
        i = self.index
        n = i + 1 if seconds is None else min(i + 1, max(1, int(seconds * self.rate_hz)))
        sl = slice(i + 1 - n, i + 1)
        return {"t_s": self.t_s[sl].copy(), "angles_rad": self.angles[sl].copy(), "prediction_rad": self.pred[sl].copy(),
                "td_error": self.td[sl].copy(), "attended": self.attended[sl].copy(), "toggle": self.toggle[sl].copy(),
                "signal": self.signal[sl].copy(), "dpcc_engaged": self.engaged[sl].copy()}

    # -- building a snapshot -----------------------------------------------------------
    def _task_at(self, i: int) -> Task:
        """The task run on the recorded steps 0..i (as ``Session.step`` ran it)."""
        if i < self._task_i:
            base = max((k for k in self._task_copies if k <= i), default=None)
            if base is None:
                self._task, self._task_i = load_task(self.config.task), -1
            else:
                self._task, self._task_i = copy.deepcopy(self._task_copies[base]), base
        task = self._task
        for r in range(self._task_i + 1, i + 1):
            task.phase = str(self.mode[r])
            task.update(float(self.t_s[r]), self.angles[r])
            if self._toggled[r]:
                task.on_toggle()
            if r % _TASK_COPY_EVERY == 0 and r not in self._task_copies:
                self._task_copies[r] = copy.deepcopy(task)
        self._task_i = max(self._task_i, i)
        return task

    def _snapshot(self, i: int, playing: bool) -> Snapshot:
        t = float(self.t_s[i])
        settings = settings_at(self.recording.timeline, t)
        control = {k: settings[k] for k in _CONTROL_KEYS if k in settings}
        control["mode"] = str(self.mode[i])
        control.setdefault("rate_hz", self.rate_hz)
        learner = {f.name: settings[f.public_name] for f in LEARNER_FIELDS if f.public_name in settings}
        task = self._task_at(i)
        k_rms = max(1, min(i + 1, int(10 * self.rate_hz)))
        rms = np.sqrt((self._td_sq_cum[i + 1] - self._td_sq_cum[i + 1 - k_rms]) / k_rms)
        angles_all = np.zeros(len(self.arm_joints))
        angles_all[self._arm_index] = self.angles[i]
        fault = None
        if self.fault is not None and self.fault[i] not in ("", "nan", "None"):
            fault = str(self.fault[i])
        half_step = 0.5 / self.rate_hz  # t_s in steps.csv is rounded to 0.1 ms
        circuits = tuple(d for c, d in zip(self.recording.circuits, self._circuit_dicts, strict=True)
                         if c.t_end_s <= t + half_step)[-200:]
        att = int(self.attended[i])
        return Snapshot(
            t_s=t, step=int(self.step_no[i]) + 1, running=playing, mode=str(self.mode[i]),
            joints=self.arm_joints, angles_all_rad=tuple(float(x) for x in angles_all),
            task_joints=self.joints, angles_rad=tuple(float(x) for x in self.angles[i]),
            prediction_rad=tuple(float(x) for x in self.pred[i]),
            command_rad_s=tuple(float(x) for x in self.command[i]),
            attended=self.joints[att], attended_index=att, signal=float(self.signal[i]),
            dpcc_engaged=bool(self.engaged[i]), fault=fault, input_source="replay", input_age_s=None,
            task={**task.progress(), "name": task.name}, circuits=circuits,
            td_error=tuple(float(x) for x in self.td[i]), td_error_rms=tuple(float(x) for x in rms),
            timing=LoopTiming(rate_hz=self.rate_hz, ticks=i + 1, period_mean_ms=1e3 / self.rate_hz, period_std_ms=0.0,
                              lateness_mean_ms=0.0, lateness_p99_ms=0.0, lateness_max_ms=0.0, overruns=0,
                              step_cost_mean_ms=0.0, step_cost_p99_ms=0.0, window=0),
            control=control, learner=learner,
            recording={"folder": str(self.recording.folder), "rows": self.n_steps, "dropped": 0, "replay": True},
            auto_dpcc_after=None,
        )
