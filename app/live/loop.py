"""The real-time control loop service: one thread owns the session.

:class:`ControlLoop` owns the :class:`~app.session.session.Session` (learner,
controller, task, backend) and advances it at ``rate_hz`` on its own thread. It is
the thin owner that wires parts with one job each:

* :mod:`app.live.scheduler`: absolute-deadline scheduling (tick ``n`` is due at
  ``t0 + n / rate_hz``; missed deadlines are skipped, never run in a burst; after
  ``overrun_hold_ticks`` late ticks in a row the arm holds) and timing statistics;
* :mod:`app.live.commands`: work from other threads, run between two steps
  (:meth:`ControlLoop.submit`), so a settings change lands atomically;
* :mod:`app.live.input_arbiter`: who drives (simulated user, browser, API, EMG) and
  the deadman (external input older than ``input_timeout_s`` is signal 0);
* :mod:`app.live.emg_calibration`: the EMG calibration routine;
* :mod:`app.live.publisher`: the immutable :class:`Snapshot` readers get every tick,
  and the per-step history for plots;
* :mod:`app.live.loop_backend`: the backend's live defaults, its start pose, the swap;
* :mod:`app.live.loop_thread`: the thread, and the exception that ended it;
* :mod:`app.live.protocol`: a clinician's session plan and its rules;
* :mod:`app.live.loop_recording`: each session's recording (folder, start event), written
  by the recorder (:mod:`app.live.recorder`); checkpoints: :mod:`app.session.checkpoint`.

What stays here is what only the owner can decide: the step itself (input, session
step, the automatic switch to DPCC after ``auto_dpcc_after`` circuits, a plan's
progress, recording, publishing, checkpoints) and the operations that replace parts: a
new task (a new session, also the one a clinician's plan starts), a new backend
(:meth:`Session.with_backend`: the learner is kept). The plan's start, pause and stop
are :mod:`app.live.session_service`.
Nothing outside the loop thread touches the learner's arrays.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from contextlib import suppress
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from app.arms.base import ArmBackend, make_backend
from app.arms.config import ArmConfig, load_arm_config
from app.control.controller import UserInput
from app.control.settings import ControlSettings, Mode, paper_k
from app.core.clock import Clock, RealClock
from app.inputs.simulated_user import SimulatedUser, UserModelConfig
from app.learning.settings import LearnerSettings
from app.live.commands import CommandQueue
from app.live.emg_calibration import LoopEmg, open_emg
from app.live.input_arbiter import (
    INPUT_FIELDS,
    INPUT_SOURCES,
    InputArbiter,
    InputSource,
)
from app.live.loop_backend import backend_options, place_sim_arm, swap_backend
from app.live.loop_config import LoopConfig
from app.live.loop_recording import open_recording
from app.live.loop_thread import LoopThread
from app.live.protocol import SessionPlan
from app.live.publisher import Snapshot, SnapshotPublisher
from app.live.recorder import Recorder
from app.live.scheduler import LoopTiming, Scheduler
from app.session.session import Session, SessionEvent, StepRecord
from app.tasks import Task, load_task

__all__ = ["ControlLoop", "LoopConfig", "Snapshot", "LoopTiming", "InputSource", "INPUT_SOURCES"]

_HOLD = UserInput(0.0, False)


class ControlLoop:
    """Owns the session and runs it in real time (see module docstring)."""

    def __init__(
        self,
        config: LoopConfig | None = None,
        *,
        clock: Clock | None = None,
        sleep: Callable[[float], None] = time.sleep,
        backend: ArmBackend | None = None,
    ) -> None:
        config = config if config is not None else LoopConfig()
        self.inputs = InputArbiter(config.input_source, config.input_timeout_s)  # ValueError first
        if config.input_source == "emg" and config.emg_calibration is None:
            raise ValueError("input_source 'emg' needs an EMG calibration (emg_calibration)")
        self.config = config
        self.clock = clock if clock is not None else RealClock()
        task = load_task(config.task)
        # Settings are checked before any device is touched: a bad value leaves nothing open.
        control = ControlSettings(mode=self._start_mode(), rate_hz=config.rate_hz, k=self._default_k(task))
        self.arm_config: ArmConfig = load_arm_config(config.arm)
        self.backend = backend if backend is not None else make_backend(
            config.backend, self.arm_config, clock=self.clock,
            **backend_options(config.backend, config.backend_options))
        place_sim_arm(self.backend, self.arm_config, task)
        self.backend.connect()
        self._emg = LoopEmg(self._make_emg(config) if config.emg_calibration is not None else None,
                            config.emg_calibration)
        self.auto_dpcc_after = config.auto_dpcc_after
        self.running = True
        self.commands = CommandQueue()
        self.publisher = SnapshotPublisher(config.history_s)
        self.scheduler = Scheduler(self.clock, sleep, lambda: 1.0 / self.session.control.rate_hz,
                                   overrun_hold_ticks=config.overrun_hold_ticks, on_hold=self._on_overrun_hold)
        self._runner = LoopThread(lambda stop: self._run(stop), self._on_thread_death)
        self._last_checkpoint_t = 0.0
        self.recorder: Recorder | None = None
        self._session_count = 0
        self.plan: SessionPlan | None = None
        """The clinician's session plan, if one was started (see :mod:`app.live.protocol`)."""
        self.circuit_settings: list[dict[str, Any]] = []
        """Per finished circuit of this session: the settings in force when it ended (k, mode, gamma)."""
        self._build_session(task, control, LearnerSettings())
        self._publish(None)

    # -- construction ---------------------------------------------------------------
    def _default_k(self, task: Task) -> float:
        return self.config.k if self.config.k is not None else paper_k(task.kind)

    @staticmethod
    def _make_emg(config: LoopConfig) -> Any:
        return open_emg(config)

    def _start_mode(self) -> Mode:
        """DPCC from the start when asked to switch after 0 circuits, else TPC training."""
        return "dpcc" if self.config.auto_dpcc_after == 0 else "tpc"

    def _build_session(self, task: Task, control: ControlSettings, learner: LearnerSettings,
                       session: Session | None = None, plan: SessionPlan | None = None) -> None:
        """Install ``session`` (default: a new one on the current backend) with a fresh
        simulated user, history and recording."""
        self.session = session if session is not None else Session(
            self.backend, task, self.clock, control=control, learner=learner, assist=self.config.assist,
            switching=self.config.switching)
        self.user = SimulatedUser(task, control.rate_hz, UserModelConfig(seed=self.config.seed + self._session_count))
        self._session_count += 1
        self.publisher.new_session(control.rate_hz, len(task.joints))
        self._events_seen = 0
        self.circuit_settings = []
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
        if self.config.record_dir is not None:
            self.recorder = open_recording(Path(self.config.record_dir), self.session, self.arm_config.name,
                                           self.clock, self._session_count, plan)

    # -- commands from other threads --------------------------------------------------
    def submit(self, fn: Callable[[], Any]) -> Future[Any]:
        """Run ``fn`` on the loop thread at the next step boundary; its result in the Future.
        (Without a running thread it runs at once, on the caller's.)"""
        fut = self.commands.submit(fn)
        if not self.thread_alive:
            self.run_pending()
        return fut

    def call(self, fn: Callable[[], Any], timeout_s: float = 2.0) -> Any:
        """:meth:`submit` and wait for the result (exceptions are re-raised here)."""
        return self.submit(fn).result(timeout=timeout_s)

    def run_pending(self) -> None:
        """Execute queued commands (the loop does this before every step)."""
        self.commands.run_pending()

    def post_input(self, signal: float, toggle: bool, source: str) -> bool:
        """External input (thread-safe). Returns False if ``source`` is not the selected one."""
        return self.inputs.post(signal, toggle, source, self.clock.now())

    def release_input(self, source: str) -> None:
        """A streaming client went away: its input stops driving the arm at once."""
        self.inputs.release(source)

    @property
    def input_source(self) -> str:
        return self.inputs.source

    @input_source.setter
    def input_source(self, source: str) -> None:
        self.inputs.source = INPUT_FIELDS.check("input_source", source)

    @property
    def input_timeout_s(self) -> float:
        return self.inputs.timeout_s

    @input_timeout_s.setter
    def input_timeout_s(self, seconds: float) -> None:
        self.inputs.timeout_s = float(INPUT_FIELDS.check("input_timeout_s", seconds))

    # -- EMG -------------------------------------------------------------------------
    @property
    def emg(self) -> Any:
        """The EMG input (:class:`app.inputs.emg.EmgInput`), or None when none is configured."""
        return self._emg.input

    @property
    def emg_calibration_state(self) -> dict[str, Any]:
        """Progress of the EMG calibration routine (for the API and dashboard)."""
        return self._emg.state

    def select_emg(self) -> None:
        """Make EMG the input source (on the loop thread): stale buffered samples are dropped."""
        self._emg.select()

    def start_emg_calibration(self, phase: str, seconds: float) -> None:
        """Record ``seconds`` of EMG for one calibration phase (on the loop thread; see
        :mod:`app.live.emg_calibration`). While it records, EMG does not drive the arm."""
        self._emg.start_calibration(phase, seconds, self.clock.now())

    # -- reading ----------------------------------------------------------------------
    @property
    def snapshot(self) -> Snapshot:
        return self.publisher.snapshot

    def history(self, seconds: float | None = None) -> dict[str, np.ndarray]:
        """Copies of the recent per-step history (the last ``seconds``)."""
        n = None if seconds is None else max(1, int(seconds * self.session.control.rate_hz))
        return self.publisher.history(n)

    def timing(self) -> LoopTiming:
        return self.scheduler.stats.timing(self.session.control.rate_hz)

    # -- the tick -------------------------------------------------------------------
    def tick(self, hold: bool = False) -> StepRecord:
        """One step: pending commands, input, session step, bookkeeping, snapshot."""
        self.run_pending()
        s = self.session
        now = self.clock.now()
        done, emg_busy = self._emg.tick(now)
        if done is not None:
            s.events.append(SessionEvent("settings", now, s.step_index, "emg calibration", done))
        if self.running:
            inp, age = self.inputs.read(now, sim=lambda: self.user.act(now, s.angles, s.state.attended),
                                        emg=self.emg, emg_busy=emg_busy)
        else:
            inp, age = _HOLD, None
        if hold:
            inp = _HOLD
        n_before = len(s.task.circuits)
        rec = s.step(inp)
        if hold and rec.fault is None:
            s.hold()
        if len(s.task.circuits) != n_before:
            self._on_circuit_end(now, rec.step)
        self.publisher.record(rec)
        if self.recorder is not None:
            self.recorder.step(rec)
            for ev in s.events[self._events_seen:]:
                self.recorder.event(ev)
        self._events_seen = len(s.events)
        self._publish(rec, age)
        if (self.config.checkpoint_path is not None
                and now - self._last_checkpoint_t >= self.config.checkpoint_every_s):
            self.save_checkpoint()
        return rec

    def _on_circuit_end(self, now: float, step: int) -> None:
        """A circuit ended: note the settings it ran with, maybe switch to DPCC, advance the plan."""
        s = self.session
        self.circuit_settings.append({"k": s.control.k, "mode": s.control.mode,
                                      "gamma": list(s.learner_settings.gamma)})
        self._maybe_switch_to_dpcc(now, step)
        if self.plan is not None and self.plan.under_way:
            self.plan = self.plan.after_circuit(len(s.task.circuits))
            if self.plan.state == "done":
                self.running = False
                s.events.append(SessionEvent("settings", now, step, "protocol done", self.plan.to_dict()))

    def _maybe_switch_to_dpcc(self, now: float, step: int) -> None:
        """After ``auto_dpcc_after`` circuits of TPC training, DPCC (once)."""
        s, after = self.session, self.auto_dpcc_after
        if after is not None and len(s.task.circuits) >= after and s.control.mode == "tpc":
            s.set_control(s.control.replace(mode="dpcc"))
            s.events.append(SessionEvent("settings", now, step, "auto: mode=dpcc",
                                         {"mode": "dpcc", "after_circuits": after}))
            self.auto_dpcc_after = None

    def _on_overrun_hold(self, now: float, late_ticks: int) -> None:
        s = self.session
        s.events.append(SessionEvent("fault", now, s.step_index, f"loop overrun: {late_ticks} ticks in a row, holding"))

    def save_checkpoint(self, path: Path | None = None) -> Path | None:
        """Checkpoint the learner (on the loop thread: call through :meth:`call`)."""
        from app.session.checkpoint import save_checkpoint

        p = path or self.config.checkpoint_path
        if p is None:
            return None
        self._last_checkpoint_t = self.clock.now()
        return save_checkpoint(self.session, p)

    def load_checkpoint(self, path: Path) -> dict[str, Any]:
        """Restore the learner from a checkpoint (on the loop thread: call through :meth:`call`;
        :class:`~app.session.checkpoint.CheckpointError` and nothing changed if it does not fit).
        The switching strategy it restores becomes the loop's too, as a PATCH's does, so the
        sessions a later task change builds keep it."""
        from app.session.checkpoint import load_checkpoint

        meta = load_checkpoint(self.session, path)
        self.config = replace(self.config, switching=self.session.switching.name)
        return meta

    def _publish(self, rec: StepRecord | None, age: float | None = None) -> None:
        r = self.recorder
        self.publisher.publish(
            self.session, rec, now_s=self.clock.now, arm_joints=self.arm_config.joint_names, running=self.running,
            input_source=self.input_source, input_age_s=age,
            timing=self.scheduler.stats.timing_cached(self.session.control.rate_hz),
            recording={} if r is None else {"folder": str(r.folder), "rows": r.written, "dropped": r.dropped},
            auto_dpcc_after=self.auto_dpcc_after, circuit_settings=self.circuit_settings,
            plan=None if self.plan is None else self.plan.published)

    # -- thread (app.live.loop_thread) ----------------------------------------------------
    @property
    def thread_alive(self) -> bool:
        """The loop thread is running (False before :meth:`start`, after :meth:`stop`, or
        when it died: then :attr:`thread_error` says why)."""
        return self._runner.running

    @property
    def thread_error(self) -> BaseException | None:
        """The exception that ended the loop thread (None while it runs or after a clean stop)."""
        return self._runner.error

    @property
    def alive(self) -> bool:
        """For a supervisor: False only when the thread ended on its own (it died)."""
        return self._runner.alive

    @property
    def thread(self) -> threading.Thread | None:
        """The loop thread (None before :meth:`start` and after :meth:`stop`)."""
        return self._runner.thread

    def request_stop(self) -> None:
        """Ask the thread to stop at its next step boundary without waiting for it
        (:meth:`stop` joins it and closes everything)."""
        self._runner.request_stop()

    def start(self) -> None:
        self._runner.start()

    def _run(self, stop: threading.Event) -> None:
        """The scheduler's loop on the loop thread until ``stop`` (``tick`` is looked up on
        every call, so a test may wrap it)."""
        self.scheduler.run(lambda hold: self.tick(hold=hold), stop)

    def _on_thread_death(self) -> None:
        """The thread died: tell the arm to hold."""
        self.backend.hold()

    def stop(self, *, checkpoint: bool = True) -> None:
        """Stop the thread, hold the arm, checkpoint (unless told not to: e.g. when the
        checkpoint on disk was refused and must stay as it is), close the recording."""
        self._runner.join(timeout_s=5.0)
        with suppress(Exception):  # shutting down: each step is tried whatever the others did
            self.backend.hold()
        if checkpoint and self.config.checkpoint_path is not None:
            with suppress(Exception):
                self.save_checkpoint()
        with suppress(Exception):
            self.backend.disconnect()
        if self.recorder is not None:
            self.recorder.close()
        self._emg.close()

    # -- operations (call on the loop thread via call()) ---------------------------------
    def set_task(self, name: str, *, plan: SessionPlan | None = None) -> None:
        """Switch task/layout: a new session (the learner starts fresh: the feature
        normalisation depends on the task's joint range). For a clinician's ``plan``
        (:func:`app.live.session_service.start_session`) the session starts in the plan's
        mode, switches to DPCC after its training circuits and is recorded in its folder."""
        task = load_task(name)  # a bad name: nothing changed
        place_sim_arm(self.backend, self.arm_config, task)
        s = self.session
        learner = s.learner_settings
        if len(learner.gamma) != len(task.joints):  # another number of joints: one gamma for all
            learner = learner.replace(gamma=learner.gamma[:1])
        mode = self._start_mode() if plan is None else plan.protocol.start_mode
        self._build_session(task, s.control.replace(mode=mode, k=self._default_k(task)), learner, plan=plan)
        self.auto_dpcc_after = self.config.auto_dpcc_after if plan is None else plan.protocol.switch_after

    def set_backend(self, backend: str, arm: str | None = None, options: dict[str, Any] | None = None) -> None:
        """Switch arm backend (and arm model) at a step boundary; the learner is kept
        (:func:`app.live.loop_backend.swap_backend`: ValueError for a bad name or option,
        BackendError when it cannot be reached; either way the old backend stays)."""
        arm_cfg = load_arm_config(arm or self.config.arm)
        opts = backend_options(backend, options)
        s = self.session
        self.backend = swap_backend(self.backend, backend, arm_cfg, opts, task=s.task, clock=self.clock)
        self.arm_config = arm_cfg
        self._build_session(s.task, s.control, s.learner_settings, session=s.with_backend(self.backend))
        self.config = replace(self.config, backend=backend, arm=arm_cfg.name, backend_options=opts)

    def reset_task(self) -> None:
        self.session.task.reset()
        self.circuit_settings = []

    def set_running(self, running: bool) -> None:
        self.running = bool(running)
