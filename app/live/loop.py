"""The real-time control loop service: one thread owns the session.

:class:`ControlLoop` owns the :class:`~app.session.session.Session` (learner,
controller, task, backend) and advances it at ``rate_hz`` on its own thread with
absolute-deadline scheduling: tick ``n`` is due at ``t0 + n / rate_hz``; a late
tick runs at once and the next deadline stays on the grid, and when a tick is
more than a period late the missed deadlines are skipped, never run in a burst.

Everyone else (HTTP API, dashboard) reads immutable :class:`Snapshot` objects
the loop publishes every tick and sends work through :meth:`ControlLoop.submit`:
a function run on the loop thread between two steps, so a settings change lands
at a step boundary, atomically, and nothing outside the loop touches the
learner's arrays.

Inputs: the simulated user (``input_source="sim"``) or external input posted by
the browser page or the API (``"browser"``/``"api"``). External input older than
``input_timeout_s`` counts as signal 0 (deadman: the arm holds).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from concurrent.futures import Future
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal
from collections.abc import Callable

import numpy as np

from app.arms.base import ArmBackend, make_backend
from app.arms.config import ArmConfig, load_arm_config
from app.control.controller import UserInput
from app.control.settings import ControlSettings, Mode
from app.inputs.simulated_user import SimulatedUser, UserModelConfig
from app.learning.settings import LearnerSettings
from app.session.clock import Clock, RealClock
from app.session.session import Session, SessionEvent, StepRecord
from app.tasks import Task, load_task

if TYPE_CHECKING:
    from app.live.recorder import Recorder

__all__ = ["ControlLoop", "LoopConfig", "Snapshot", "LoopTiming", "InputSource", "INPUT_SOURCES"]

InputSource = Literal["sim", "browser", "api", "emg"]
INPUT_SOURCES: tuple[str, ...] = ("sim", "browser", "api", "emg")


@dataclass(frozen=True)
class LoopConfig:
    arm: str = "bento_arm"
    backend: str = "sim"
    backend_options: dict[str, Any] = field(default_factory=dict)
    task: str = "waypoints"
    rate_hz: float = 30.0
    input_source: str = "sim"
    input_timeout_s: float = 0.2
    """External input older than this is signal 0 (deadman)."""
    auto_dpcc_after: int | None = 5
    """Switch from TPC to DPCC after this many circuits (None: never). The paper
    trained for ~30 circuits; a live demo shows DPCC sooner."""
    k: float | None = None
    """DPCC gain; None = the paper's value for the task kind."""
    record_dir: Path | None = None
    """Where session recordings go (None: not recorded)."""
    checkpoint_path: Path | None = None
    checkpoint_every_s: float = 60.0
    seed: int = 0
    history_s: float = 60.0
    """How much per-step history the dashboard can read."""
    overrun_hold_ticks: int = 5
    """Consecutive ticks over a period late after which the loop commands hold."""
    emg_calibration: Path | None = None
    """EMG calibration (``python -m app.inputs.emg``); with it the ``emg`` input source
    reads an LSL EMG stream through the paper's decoding chain."""
    emg_stream: str | None = None
    """LSL stream name (None: the first stream of type EMG)."""
    emg_toggle: str = "site"
    """``site`` (a third EMG site toggles) or ``cocontraction`` (both sites at once)."""


@dataclass(frozen=True)
class LoopTiming:
    rate_hz: float
    ticks: int
    period_mean_ms: float
    period_std_ms: float
    lateness_mean_ms: float
    lateness_p99_ms: float
    lateness_max_ms: float
    overruns: int
    """Deadlines skipped because a tick ran past the next one."""
    step_cost_mean_ms: float
    step_cost_p99_ms: float
    window: int
    """How many recent ticks the statistics cover."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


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

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        return d


class _History:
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

    def read(self, last: int | None = None) -> dict[str, np.ndarray]:
        k = self.count if last is None else min(last, self.count)
        idx = (np.arange(self.i - k, self.i)) % self.n
        return {"t_s": self.t[idx], "angles_rad": self.angles[idx], "prediction_rad": self.pred[idx],
                "td_error": self.td[idx], "attended": self.attended[idx], "toggle": self.toggle[idx],
                "signal": self.signal[idx], "dpcc_engaged": self.engaged[idx]}


class ControlLoop:
    """Owns the session and runs it in real time (see module docstring)."""

    def __init__(
        self,
        config: LoopConfig = LoopConfig(),
        *,
        clock: Clock | None = None,
        sleep: Callable[[float], None] = time.sleep,
        backend: ArmBackend | None = None,
    ) -> None:
        if config.input_source not in INPUT_SOURCES:
            raise ValueError(f"input_source must be one of {list(INPUT_SOURCES)}, got {config.input_source!r}")
        self.config = config
        self.clock = clock if clock is not None else RealClock()
        self._sleep = sleep
        self.arm_config: ArmConfig = load_arm_config(config.arm)
        options = dict(config.backend_options)
        if config.backend == "sim":
            options.setdefault("watchdog_s", 0.25)  # a dead loop must not leave the arm moving
            options.setdefault("tracking_tolerance_rad", 0.003)  # stuck, late or noisy: a fault
        self.backend = backend if backend is not None else make_backend(
            config.backend, self.arm_config, clock=self.clock, **options)
        task = load_task(config.task)
        self._place_sim_arm(task)
        self.backend.connect()
        self.emg = self._make_emg(config) if config.emg_calibration is not None else None
        self._emg_cal: dict[str, Any] | None = None
        self._emg_recorded: dict[str, Any] = {}
        self.emg_calibration_state: dict[str, Any] = {"recording": None, "done": []}
        """Progress of the EMG calibration routine (for the API and dashboard)."""
        if config.input_source == "emg" and self.emg is None:
            raise ValueError("input_source 'emg' needs an EMG calibration (emg_calibration)")
        self.input_source: str = config.input_source
        self.input_timeout_s = config.input_timeout_s
        self.auto_dpcc_after = config.auto_dpcc_after
        self.running = True
        self._commands: deque[tuple[Callable[[], Any], Future[Any]]] = deque()
        self._cmd_lock = threading.Lock()
        self._input_lock = threading.Lock()
        self._ext_signal = 0.0
        self._ext_time: float | None = None
        self._ext_toggles = 0
        self._snapshot: Snapshot | None = None
        self._hist_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._periods: deque[float] = deque(maxlen=3000)
        self._lateness: deque[float] = deque(maxlen=3000)
        self._costs: deque[float] = deque(maxlen=3000)
        self._ticks = 0
        self._timing: LoopTiming | None = None
        self._timing_at = 0
        self._td_rms: tuple[float, ...] | None = None
        self._td_rms_at = 0
        self._publishes = 0
        self._circuits_key: tuple[int, int] | None = None
        self._circuits: tuple[dict[str, Any], ...] = ()
        self._overruns = 0
        self._late_run = 0
        self._last_tick_t: float | None = None
        self._last_checkpoint_t = 0.0
        self.recorder: Recorder | None = None
        self._session_count = 0
        self._build_session(task, ControlSettings(mode=self._start_mode(), rate_hz=config.rate_hz,
                                                  k=self._default_k(task)), LearnerSettings())
        self._publish(None)

    # -- construction ---------------------------------------------------------------
    def _default_k(self, task: Task) -> float:
        from app.experiment.runner import PAPER_K

        return self.config.k if self.config.k is not None else PAPER_K.get(task.kind, 0.1)

    @staticmethod
    def _make_emg(config: LoopConfig) -> Any:
        from app.inputs.emg import EmgCalibration, EmgDecoder, EmgDecoderConfig, EmgInput, LslEmgSource

        cal = EmgCalibration.load(config.emg_calibration)  # type: ignore[arg-type]
        src = LslEmgSource(name=config.emg_stream)
        dec = EmgDecoder(cal, EmgDecoderConfig(sample_rate_hz=src.sample_rate_hz,
                                               toggle_mode=config.emg_toggle))  # type: ignore[arg-type]
        return EmgInput(src, dec, timeout_s=config.input_timeout_s)

    def select_emg(self) -> None:
        """Make EMG the input source (on the loop thread): stale buffered samples are dropped."""
        if self.emg is None:
            raise ValueError("no EMG input configured (serve --emg-calibration ...)")
        self.emg.source.pull()
        self.emg.decoder.reset()

    def start_emg_calibration(self, phase: str, seconds: float) -> None:
        """Record ``seconds`` of EMG for one calibration phase (on the loop thread).

        The paper's calibration: ``rest`` (relaxed), then ``contraction`` (each site
        at maximum contraction in turn). While a phase records, EMG does not drive the
        arm (the arm holds if EMG is the input source). When both phases are recorded
        the new Smin/Smax (:func:`app.inputs.emg.calibrate`) replace the decoder's and
        are saved over the calibration file.
        """
        if self.emg is None:
            raise ValueError("no EMG input configured (serve --emg-calibration ...)")
        if phase not in ("rest", "contraction"):
            raise ValueError(f"phase must be 'rest' or 'contraction', got {phase!r}")
        if not 0.5 <= seconds <= 30.0:
            raise ValueError(f"seconds must be in [0.5, 30], got {seconds!r}")
        self.emg.source.pull()  # start from fresh samples
        self._emg_cal = {"phase": phase, "until": self.clock.now() + seconds, "chunks": []}
        self.emg_calibration_state = {"recording": phase, "done": sorted(self._emg_recorded)}

    def _emg_calibration_tick(self, now: float) -> None:
        cal = self._emg_cal
        assert cal is not None and self.emg is not None
        cal["chunks"].append(self.emg.source.pull())
        if now < cal["until"]:
            return
        from app.inputs.emg import EmgDecoder, calibrate

        chunks = [c for c in cal["chunks"] if len(c)]
        self._emg_recorded[cal["phase"]] = np.concatenate(chunks) if chunks else np.zeros((0, 1))
        self._emg_cal = None
        state: dict[str, Any] = {"recording": None, "done": sorted(self._emg_recorded)}
        if {"rest", "contraction"} <= set(self._emg_recorded):
            try:
                new_cal = calibrate(self._emg_recorded["rest"], self._emg_recorded["contraction"],
                                    window=self.emg.decoder.config.window)
            except ValueError as e:
                state["error"] = str(e)
            else:
                self.emg.decoder = EmgDecoder(new_cal, self.emg.decoder.config)
                if self.config.emg_calibration is not None:
                    new_cal.save(self.config.emg_calibration)
                state["calibration"] = {"s_min": list(new_cal.s_min), "s_max": list(new_cal.s_max)}
                self._emg_recorded.clear()
                state["done"] = []
        self.emg_calibration_state = state
        s = self.session
        s.events.append(SessionEvent("settings", now, s.step_index, "emg calibration", dict(state)))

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

    def _build_session(self, task: Task, control: ControlSettings, learner: LearnerSettings) -> None:
        self.session = Session(self.backend, task, self.clock, control=control, learner=learner)
        self.user = SimulatedUser(task, control.rate_hz, UserModelConfig(seed=self.config.seed + self._session_count))
        self._session_count += 1
        self._history = _History(max(2, int(self.config.history_s * control.rate_hz)), len(task.joints))
        self._events_seen = 0
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
        if self.config.record_dir is not None:
            from app.live.recorder import Recorder

            stamp = time.strftime("%Y%m%d-%H%M%S")
            folder = Path(self.config.record_dir) / f"session-{stamp}-{self._session_count:02d}"
            self.recorder = Recorder(folder, task.joints)

    # -- commands from other threads --------------------------------------------------
    def submit(self, fn: Callable[[], Any]) -> Future[Any]:
        """Run ``fn`` on the loop thread at the next step boundary; its result in the Future."""
        fut: Future[Any] = Future()
        with self._cmd_lock:
            self._commands.append((fn, fut))
        if self._thread is None or not self._thread.is_alive():
            self.run_pending()
        return fut

    def call(self, fn: Callable[[], Any], timeout_s: float = 2.0) -> Any:
        """:meth:`submit` and wait for the result (exceptions are re-raised here)."""
        return self.submit(fn).result(timeout=timeout_s)

    def run_pending(self) -> None:
        """Execute queued commands (the loop does this before every step)."""
        while True:
            with self._cmd_lock:
                if not self._commands:
                    return
                fn, fut = self._commands.popleft()
            if fut.set_running_or_notify_cancel():
                try:
                    fut.set_result(fn())
                except BaseException as e:  # delivered to the caller
                    fut.set_exception(e)

    def post_input(self, signal: float, toggle: bool, source: str) -> bool:
        """External input (thread-safe). Returns False if ``source`` is not the selected one."""
        if source != self.input_source:
            return False
        s = float(signal)
        if not math.isfinite(s):
            s = 0.0
        with self._input_lock:
            self._ext_signal = min(1.0, max(-1.0, s))
            self._ext_time = self.clock.now()
            if toggle:
                self._ext_toggles += 1
        return True

    def release_input(self, source: str) -> None:
        """A streaming client went away: its input stops driving the arm at once."""
        if source == self.input_source:
            with self._input_lock:
                self._ext_signal = 0.0
                self._ext_time = None

    # -- reading ----------------------------------------------------------------------
    @property
    def snapshot(self) -> Snapshot:
        snap = self._snapshot
        assert snap is not None
        return snap

    def history(self, seconds: float | None = None) -> dict[str, np.ndarray]:
        """Copies of the recent per-step history (the last ``seconds``)."""
        n = None if seconds is None else max(1, int(seconds * self.session.control.rate_hz))
        with self._hist_lock:
            return self._history.read(n)

    def timing(self) -> LoopTiming:
        per = np.array(self._periods) * 1e3 if self._periods else np.zeros(1)
        late = np.array(self._lateness) * 1e3 if self._lateness else np.zeros(1)
        cost = np.array(self._costs) * 1e3 if self._costs else np.zeros(1)
        return LoopTiming(
            rate_hz=self.session.control.rate_hz, ticks=self._ticks,
            period_mean_ms=float(per.mean()), period_std_ms=float(per.std()),
            lateness_mean_ms=float(late.mean()), lateness_p99_ms=float(np.percentile(late, 99)),
            lateness_max_ms=float(late.max()), overruns=self._overruns,
            step_cost_mean_ms=float(cost.mean()), step_cost_p99_ms=float(np.percentile(cost, 99)),
            window=len(self._periods),
        )

    def _td_rms_cached(self) -> tuple[float, ...]:
        """RMS TD error over the last ~10 s, refreshed three times a second."""
        s, h = self.session, self._history
        self._publishes += 1
        if self._td_rms is None or len(self._td_rms) != len(s.joints) or self._publishes - self._td_rms_at >= 10:
            k = min(h.count, int(10 * s.control.rate_hz))
            if k:
                idx = (np.arange(h.i - k, h.i)) % h.n
                self._td_rms = tuple(float(x) for x in np.sqrt(np.nanmean(h.td[idx] ** 2, axis=0)))
            else:
                self._td_rms = tuple(0.0 for _ in s.joints)
            self._td_rms_at = self._publishes
        return self._td_rms

    def _timing_cached(self) -> LoopTiming:
        # Percentiles over 3000 ticks cost ~0.2 ms: refresh them three times a second.
        if self._timing is None or self._ticks - self._timing_at >= 10:
            self._timing = self.timing()
            self._timing_at = self._ticks
        return self._timing

    # -- the tick -------------------------------------------------------------------
    def _user_input(self, now: float) -> tuple[UserInput, float | None]:
        if not self.running:
            return UserInput(0.0, False), None
        if self.input_source == "sim":
            s = self.session
            return self.user.act(now, s.angles, s.state.attended), None
        if self.input_source == "emg":
            if self.emg is None or self._emg_cal is not None:
                return UserInput(0.0, False), None  # calibrating: EMG does not drive
            return self.emg.act(), self.emg.age_s
        with self._input_lock:
            age = None if self._ext_time is None else now - self._ext_time
            sig = self._ext_signal if age is not None and age <= self.input_timeout_s else 0.0
            tog = self._ext_toggles > 0
            if tog:
                self._ext_toggles -= 1
        return UserInput(sig, tog), age

    def tick(self, hold: bool = False) -> StepRecord:
        """One step: pending commands, input, session step, bookkeeping, snapshot."""
        self.run_pending()
        s = self.session
        now = self.clock.now()
        if self._emg_cal is not None:
            self._emg_calibration_tick(now)
        inp, age = self._user_input(now)
        if hold:
            inp = UserInput(0.0, False)
        n_before = len(s.task.circuits)
        rec = s.step(inp)
        if hold and rec.fault is None:
            s.hold()
        if (len(s.task.circuits) != n_before and self.auto_dpcc_after is not None
                and len(s.task.circuits) >= self.auto_dpcc_after and s.control.mode == "tpc"):
            s.set_control(s.control.replace(mode="dpcc"))
            s.events.append(SessionEvent("settings", now, rec.step, "auto: mode=dpcc",
                                         {"mode": "dpcc", "after_circuits": self.auto_dpcc_after}))
            self.auto_dpcc_after = None
        with self._hist_lock:
            self._history.push(rec)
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

    def save_checkpoint(self, path: Path | None = None) -> Path | None:
        """Checkpoint the learner (on the loop thread: call through :meth:`call`)."""
        from app.session.checkpoint import save_checkpoint

        p = path or self.config.checkpoint_path
        if p is None:
            return None
        self._last_checkpoint_t = self.clock.now()
        return save_checkpoint(self.session, p)

    def _publish(self, rec: StepRecord | None, age: float | None = None) -> None:
        s = self.session
        td_rms = self._td_rms_cached()
        all_q = tuple(float(x) for x in s.angles_all)
        # Circuit dicts are rebuilt only when a circuit completes (not every tick).
        key = (id(s.task), len(s.task.circuits))
        if self._circuits_key != key:
            self._circuits = tuple(c.to_dict() for c in s.task.circuits[-200:])
            self._circuits_key = key
        cs = self._circuits
        self._snapshot = Snapshot(
            t_s=self.clock.now() if rec is None else rec.t_s,
            step=s.step_index,
            running=self.running,
            mode=s.control.mode,
            joints=self.arm_config.joint_names,
            angles_all_rad=all_q,
            task_joints=s.joints,
            angles_rad=tuple(float(x) for x in s.angles),
            prediction_rad=tuple(float(x) for x in s.prediction),
            command_rad_s=tuple(float(x) for x in (rec.command_rad_s if rec is not None else np.zeros(len(s.joints)))),
            attended=s.joints[s.state.attended],
            attended_index=s.state.attended,
            signal=0.0 if rec is None else rec.signal,
            dpcc_engaged=False if rec is None else rec.dpcc_engaged,
            fault=s.fault,
            input_source=self.input_source,
            input_age_s=age,
            task={**s.task.progress(), "name": s.task.name},
            circuits=cs,
            td_error=tuple(float(x) for x in s.td.delta),
            td_error_rms=td_rms,
            timing=self._timing_cached(),
            control=s.control.to_dict(),
            learner=s.learner_settings.to_dict(),
            recording={} if self.recorder is None else {
                "folder": str(self.recorder.folder), "rows": self.recorder.written, "dropped": self.recorder.dropped},
            auto_dpcc_after=self.auto_dpcc_after,
        )

    # -- thread -------------------------------------------------------------------------
    def start(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        dt = 1.0 / self.session.control.rate_hz
        next_t = self.clock.now()
        while not self._stop.is_set():
            now = self.clock.now()
            if now < next_t:
                self._sleep(next_t - now)
                now = self.clock.now()
            self._account(now, now - next_t)
            t0 = time.perf_counter()
            self.tick(hold=self._late_run >= self.config.overrun_hold_ticks)
            self._costs.append(time.perf_counter() - t0)
            dt = 1.0 / self.session.control.rate_hz  # a rate change applies from the next deadline
            next_t += dt
            after = self.clock.now()
            if after > next_t:
                # This tick overran the next deadline: skip the missed deadlines and
                # stay on the grid. Never run them in a burst to catch up.
                missed = math.ceil((after - next_t) / dt)
                next_t += missed * dt
                self._overruns += missed
                self._late_run += 1
                if self._late_run == self.config.overrun_hold_ticks:
                    s = self.session
                    s.events.append(SessionEvent("fault", after, s.step_index,
                                                 f"loop overrun: {self._late_run} ticks in a row, holding"))
            else:
                self._late_run = 0

    def _account(self, now: float, late: float) -> None:
        self._ticks += 1
        if self._last_tick_t is not None:
            self._periods.append(now - self._last_tick_t)
        self._last_tick_t = now
        self._lateness.append(max(0.0, late))

    def stop(self, *, checkpoint: bool = True) -> None:
        """Stop the thread, hold the arm, checkpoint (unless told not to: e.g. when the
        checkpoint on disk was refused and must stay as it is), close the recording."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        try:
            self.backend.hold()
        except Exception:
            pass
        if checkpoint and self.config.checkpoint_path is not None:
            try:
                self.save_checkpoint()
            except Exception:
                pass
        try:
            self.backend.disconnect()
        except Exception:
            pass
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
        self._build_session(task, s.control.replace(mode=self._start_mode(), k=self._default_k(task)),
                            s.learner_settings)
        self.auto_dpcc_after = self.config.auto_dpcc_after

    def set_backend(self, backend: str, arm: str | None = None, options: dict[str, Any] | None = None) -> None:
        """Switch arm backend (and arm model) at a step boundary; the learner is kept.

        The old backend is told to hold and disconnected first; if the new one cannot
        be built or connected, the old one is reconnected and the error re-raised
        (ValueError for a bad name or option, BackendError when it cannot be reached).
        """
        from app.arms.base import BackendError

        arm_cfg = load_arm_config(arm or self.config.arm)
        opts = dict(options or {})
        if backend == "sim":
            opts.setdefault("watchdog_s", 0.25)
            opts.setdefault("tracking_tolerance_rad", 0.003)
        old_backend, old_arm = self.backend, self.arm_config
        new = make_backend(backend, arm_cfg, clock=self.clock, **opts)  # bad names/options: nothing touched
        for j in self.session.joints:
            arm_cfg.index(j)  # the new arm must have the task's joints
        try:
            old_backend.hold()
        except Exception:
            pass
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
        learner = s.td.state_dict()
        traces = s.features.traces
        self._build_session(s.task, s.control, s.learner_settings)
        self.session.td.load_state_dict(learner)
        self.session.features.traces, self.session._prev_active = traces, None
        self.config = replace(self.config, backend=backend, arm=arm_cfg.name, backend_options=opts)

    def reset_task(self) -> None:
        self.session.task.reset()

    def set_running(self, running: bool) -> None:
        self.running = bool(running)
