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
* the recorder (:mod:`app.live.recorder`) and checkpoints (:mod:`app.session.checkpoint`).

What stays here is what only the owner can decide: the step itself (input, session
step, the automatic switch to DPCC after ``auto_dpcc_after`` circuits, recording,
publishing, checkpoints) and the operations that replace parts: a new task (a new
session), a new backend (:meth:`Session.with_backend`: the learner is kept).
Nothing outside the loop thread touches the learner's arrays.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from contextlib import suppress
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from app.arms.base import ArmBackend, BackendError, make_backend
from app.arms.config import ArmConfig, load_arm_config
from app.control.controller import UserInput
from app.control.settings import ControlSettings, Mode, paper_k
from app.core.clock import Clock, RealClock
from app.inputs.simulated_user import SimulatedUser, UserModelConfig
from app.learning.settings import LearnerSettings
from app.live.commands import CommandQueue
from app.live.emg_calibration import EmgCalibration, open_emg
from app.live.input_arbiter import (
    INPUT_FIELDS,
    INPUT_SOURCES,
    InputArbiter,
    InputSource,
)
from app.live.loop_config import LoopConfig
from app.live.protocol import SessionPlan
from app.live.publisher import Snapshot, SnapshotPublisher
from app.live.recorder import Recorder
from app.live.scheduler import LoopTiming, Scheduler
from app.session.session import Session, SessionEvent, StepRecord
from app.tasks import Task, load_task

__all__ = ["ControlLoop", "LoopConfig", "Snapshot", "LoopTiming", "InputSource", "INPUT_SOURCES"]

log = logging.getLogger(__name__)

_HOLD = UserInput(0.0, False)


def _backend_options(backend: str, options: dict[str, Any] | None) -> dict[str, Any]:
    opts = dict(options or {})
    if backend == "sim":
        opts.setdefault("watchdog_s", 0.25)  # a dead loop must not leave the arm moving
        opts.setdefault("tracking_tolerance_rad", 0.003)  # stuck, late or noisy: a fault
    return opts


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
            **_backend_options(config.backend, config.backend_options))
        self._place_sim_arm(task)
        self.backend.connect()
        self.emg = self._make_emg(config) if config.emg_calibration is not None else None
        self._emg_cal = None if self.emg is None else EmgCalibration(self.emg, config.emg_calibration)
        self.auto_dpcc_after = config.auto_dpcc_after
        self.running = True
        self.commands = CommandQueue()
        self.publisher = SnapshotPublisher(config.history_s)
        self.scheduler = Scheduler(self.clock, sleep, lambda: 1.0 / self.session.control.rate_hz,
                                   overrun_hold_ticks=config.overrun_hold_ticks, on_hold=self._on_overrun_hold)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._thread_error: BaseException | None = None
        self._last_checkpoint_t = 0.0
        self.recorder: Recorder | None = None
        self._session_count = 0
        self.plan: SessionPlan | None = None
        """The clinician's session plan, if one was started (see :mod:`app.live.protocol`)."""
        self._plan_cache: tuple[SessionPlan | None, dict[str, Any]] = (None, {})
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

    def _place_sim_arm(self, task: Task) -> None:
        """Put a simulated arm at the task's start pose (real arms stay where they are)."""
        from app.arms.sim import SimulatedArm

        if isinstance(self.backend, SimulatedArm):
            q = self.backend.angles_rad.copy()
            for j, v in zip(task.joints, task.start_rad, strict=True):
                q[self.arm_config.index(j)] = v
            self.backend.angles_rad = q

    def _build_session(self, task: Task, control: ControlSettings, learner: LearnerSettings,
                       session: Session | None = None, plan: SessionPlan | None = None) -> None:
        """Install ``session`` (default: a new one on the current backend) with a fresh
        simulated user, history and recording."""
        self.session = session if session is not None else Session(
            self.backend, task, self.clock, control=control, learner=learner, switching=self.config.switching)
        self.user = SimulatedUser(task, control.rate_hz, UserModelConfig(seed=self.config.seed + self._session_count))
        self._session_count += 1
        self.publisher.new_session(control.rate_hz, len(task.joints))
        self._events_seen = 0
        self.circuit_settings = []
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
        if self.config.record_dir is not None:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            folder = self._record_folder(stamp, plan)
            self.recorder = Recorder(folder, task.joints, clock=self.clock)
            # What a report needs to read the recording alone: the task and the settings at its start.
            lrn = {("lambda" if k == "lambda_" else k): v for k, v in self.session.learner_settings.to_dict().items()}
            self.recorder.event(SessionEvent("settings", self.clock.now(), self.session.step_index, "start", {
                "task": task.name, "task_kind": task.kind, "arm": self.arm_config.name,
                **self.session.control.to_dict(), **lrn}))

    def _record_folder(self, stamp: str, plan: SessionPlan | None) -> Path:
        """``<record_dir>/<participant>/<session>-<time>`` for a plan, else ``session-<time>-NN``."""
        assert self.config.record_dir is not None
        if plan is not None:
            return Path(self.config.record_dir) / plan.participant / f"{plan.session}-{stamp}"
        return Path(self.config.record_dir) / f"session-{stamp}-{self._session_count:02d}"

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
    def emg_calibration_state(self) -> dict[str, Any]:
        """Progress of the EMG calibration routine (for the API and dashboard)."""
        return {"recording": None, "done": []} if self._emg_cal is None else self._emg_cal.state

    def select_emg(self) -> None:
        """Make EMG the input source (on the loop thread): stale buffered samples are dropped."""
        if self.emg is None:
            raise ValueError("no EMG input configured (serve --emg-calibration ...)")
        self.emg.source.pull()
        self.emg.decoder.reset()

    def start_emg_calibration(self, phase: str, seconds: float) -> None:
        """Record ``seconds`` of EMG for one calibration phase (on the loop thread; see
        :mod:`app.live.emg_calibration`). While it records, EMG does not drive the arm."""
        if self._emg_cal is None:
            raise ValueError("no EMG input configured (serve --emg-calibration ...)")
        self._emg_cal.start(phase, seconds, self.clock.now())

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
        emg_busy = False
        if self._emg_cal is not None:
            done = self._emg_cal.tick(now)
            if done is not None:
                s.events.append(SessionEvent("settings", now, s.step_index, "emg calibration", done))
            emg_busy = self._emg_cal.busy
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
        plan = self.plan
        if plan is not None and plan.state in ("running", "paused"):
            done = len(s.task.circuits)
            plan = plan.with_(circuits_done=done)
            if done >= plan.protocol.total:
                plan = plan.with_(state="done")
                self.running = False
                s.events.append(SessionEvent("settings", now, step, "protocol done", plan.to_dict()))
            self.plan = plan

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

    def _publish(self, rec: StepRecord | None, age: float | None = None) -> None:
        r = self.recorder
        self.publisher.publish(
            self.session, rec, now_s=self.clock.now, arm_joints=self.arm_config.joint_names, running=self.running,
            input_source=self.input_source, input_age_s=age,
            timing=self.scheduler.stats.timing_cached(self.session.control.rate_hz),
            recording={} if r is None else {"folder": str(r.folder), "rows": r.written, "dropped": r.dropped},
            auto_dpcc_after=self.auto_dpcc_after, circuit_settings=self.circuit_settings,
            plan=None if self.plan is None else self._plan_dict())

    def _plan_dict(self) -> dict[str, Any]:
        # Rebuilt only when the plan object changes (it is immutable).
        plan = self.plan
        assert plan is not None
        if self._plan_cache[0] is not plan:
            self._plan_cache = (plan, plan.to_dict())
        return self._plan_cache[1]

    # -- thread -------------------------------------------------------------------------
    @property
    def thread_alive(self) -> bool:
        """The loop thread is running (False before :meth:`start`, after :meth:`stop`, or
        when it died: then :attr:`thread_error` says why)."""
        t = self._thread
        return t is not None and t.is_alive()

    @property
    def thread_error(self) -> BaseException | None:
        """The exception that ended the loop thread, if one did (None while it runs or
        after a clean stop)."""
        return self._thread_error

    @property
    def alive(self) -> bool:
        """For a supervisor: the thread runs, was never started, or was asked to stop
        (False only when it ended on its own: it died)."""
        t = self._thread
        return t is None or t.ident is None or t.is_alive() or self._stop.is_set()

    @property
    def thread(self) -> threading.Thread | None:
        """The loop thread (None before :meth:`start` and after :meth:`stop`)."""
        return self._thread

    def request_stop(self) -> None:
        """Ask the thread to stop at its next step boundary without waiting for it
        (:meth:`stop` joins it and closes everything)."""
        self._stop.set()

    def start(self) -> None:
        if self.thread_alive:
            return
        self._stop.clear()
        self._thread_error = None
        self._thread = threading.Thread(target=self._thread_main, name="control-loop", daemon=True)
        self._thread.start()

    def _thread_main(self) -> None:
        try:
            self._run()
        except BaseException as e:  # kept for thread_error; the arm is told to hold
            self._thread_error = e
            try:
                self.backend.hold()
            except Exception:
                log.debug("hold after the loop died failed", exc_info=True)
            # On to threading.excepthook: serve's supervisor names the cause in one line
            # and stops the service; elsewhere Python prints the traceback as usual.
            raise

    def _run(self) -> None:
        """The scheduler's loop on this thread until :meth:`stop` (``tick`` is looked up
        on every call, so a test may wrap it)."""
        self.scheduler.run(lambda hold: self.tick(hold=hold), self._stop)

    def stop(self, *, checkpoint: bool = True) -> None:
        """Stop the thread, hold the arm, checkpoint (unless told not to: e.g. when the
        checkpoint on disk was refused and must stay as it is), close the recording."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        with suppress(Exception):  # shutting down: each step is tried whatever the others did
            self.backend.hold()
        if checkpoint and self.config.checkpoint_path is not None:
            with suppress(Exception):
                self.save_checkpoint()
        with suppress(Exception):
            self.backend.disconnect()
        if self.recorder is not None:
            self.recorder.close()
        if self.emg is not None:
            self.emg.close()

    # -- operations (call on the loop thread via call()) ---------------------------------
    def set_task(self, name: str) -> None:
        """Switch task/layout: a new session (the learner starts fresh: the feature
        normalisation depends on the task's joint range)."""
        task = load_task(name)
        self._place_sim_arm(task)
        s = self.session
        learner = s.learner_settings
        if len(learner.gamma) != len(task.joints):  # another number of joints: one gamma for all
            learner = learner.replace(gamma=learner.gamma[:1])
        self._build_session(task, s.control.replace(mode=self._start_mode(), k=self._default_k(task)), learner)
        self.auto_dpcc_after = self.config.auto_dpcc_after

    def set_backend(self, backend: str, arm: str | None = None, options: dict[str, Any] | None = None) -> None:
        """Switch arm backend (and arm model) at a step boundary; the learner is kept.

        The old backend is told to hold and disconnected first; if the new one cannot
        be built or connected, the old one is reconnected and the error re-raised
        (ValueError for a bad name or option, BackendError when it cannot be reached).
        """
        arm_cfg = load_arm_config(arm or self.config.arm)
        opts = _backend_options(backend, options)
        old_backend, old_arm = self.backend, self.arm_config
        new = make_backend(backend, arm_cfg, clock=self.clock, **opts)  # bad names/options: nothing touched
        for j in self.session.joints:
            arm_cfg.index(j)  # the new arm must have the task's joints
        with suppress(Exception):
            old_backend.hold()
        old_backend.disconnect()
        try:
            self.backend, self.arm_config = new, arm_cfg
            self._place_sim_arm(self.session.task)
            new.connect()
        except (BackendError, OSError) as e:
            self.backend, self.arm_config = old_backend, old_arm
            old_backend.connect()
            raise BackendError(f"{backend}: {e}") from None
        s = self.session
        self._build_session(s.task, s.control, s.learner_settings, session=s.with_backend(new))
        self.config = replace(self.config, backend=backend, arm=arm_cfg.name, backend_options=opts)

    def start_plan(self, plan: SessionPlan) -> SessionPlan:
        """Start a clinician's session: a new session on ``plan.task`` (the learner starts
        fresh), recorded under the participant's folder, TPC training for
        ``train_circuits`` then DPCC, stopping after the last assisted circuit."""
        task = load_task(plan.task)  # a bad name: nothing changed
        starting = plan.with_(state="running", circuits_done=0, folder=None)
        self._place_sim_arm(task)
        s = self.session
        train = plan.protocol.train_circuits
        mode: Mode = "tpc" if train > 0 else "dpcc"
        self._build_session(task, s.control.replace(mode=mode, k=self._default_k(task)), s.learner_settings,
                            plan=starting)
        self.auto_dpcc_after = train if train > 0 else None
        self.running = True
        # One assignment: readers on other threads see the old plan or the whole new one.
        self.plan = starting.with_(folder=None if self.recorder is None else str(self.recorder.folder))
        self.session.events.append(SessionEvent("settings", self.clock.now(), self.session.step_index,
                                                "protocol start", self.plan.to_dict()))
        return self.plan

    def pause_plan(self, paused: bool) -> SessionPlan:
        """Pause (the arm holds) or resume a running plan."""
        plan = self.plan
        if plan is None or plan.state not in ("running", "paused"):
            raise ValueError("no session is under way: start one first")
        self.plan = plan.with_(state="paused" if paused else "running")
        self.running = not paused
        return self.plan

    def stop_plan(self) -> SessionPlan:
        """End the plan early (the arm holds; the recording stays open until the next session)."""
        plan = self.plan
        if plan is None:
            raise ValueError("no session to stop")
        if plan.state in ("running", "paused", "ready"):
            plan = plan.with_(state="stopped")
        self.plan = plan
        self.running = False
        return plan

    def reset_task(self) -> None:
        self.session.task.reset()
        self.circuit_settings = []

    def set_running(self, running: bool) -> None:
        self.running = bool(running)
