"""The one step function shared by headless experiments and the live service.

A :class:`Session` owns the learner (features + GVFs), the controller state,
the task and the backend, and advances them together in :meth:`Session.step`:

1. read the arm (a failed or non-finite reading latches a fault: hold);
2. features ``phi_t`` of the controlled joints; learn the transition
   ``phi_{t-1} -> phi_t`` with cumulant ``(1 - gamma) theta_t`` and predict
   ``P_t = w^T phi_t`` (True Online TD(lambda), eqs. 2-4);
3. advance the task (waypoints held, barriers touched, walls hit, circuits),
   judged on the arm's true angles where the backend knows them (``scoring``);
4. TPC and the assistance strategy (default: the paper's DPCC, Eq. 1; the hook in
   :mod:`app.session.assist_hook`) turn the user input and predictions into velocities;
5. the safety filter clamps them; the backend gets only that; the record holds
   what was actually sent.

Time comes from the clock passed in: a :class:`SimClock` advanced by the caller
(headless) or the real clock (live). Everything the step needs is here, so both
runners differ only in where inputs come from and how time passes.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

from app.arms.base import ArmBackend, BackendError
from app.control.assist import AssistSelection
from app.control.controller import ControllerState, UserInput
from app.control.safety import SafetyFilter
from app.control.settings import ControlSettings
from app.learning.features import FeatureConfig, FeatureVector
from app.learning.fused import AngleStep
from app.learning.gvf import TrueOnlineTD
from app.learning.settings import LearnerSettings
from app.session.assist_hook import AssistHook
from app.session.clock import Clock
from app.session.scoring import ScoringAngles
from app.session.switch_hook import SwitchHook
from app.tasks import Task, TaskEvent

__all__ = ["Session", "StepRecord", "SessionEvent"]

_new_tuple = tuple.__new__
_le = operator.le


class StepRecord(NamedTuple):
    """Everything about one step (one row of the per-step log)."""

    step: int
    t_s: float
    mode: str
    attended: int
    signal: float
    """The user's raw signal."""
    toggle: bool
    angles_rad: np.ndarray
    """Angles of the controlled joints used for this step's command."""
    prediction_rad: np.ndarray
    """Predictions used for this step's command (``P_t``)."""
    command_rad_s: np.ndarray
    """Velocities actually sent for the controlled joints (after safety)."""
    requested_rad_s: np.ndarray
    """Velocities the controller asked for (before safety)."""
    dpcc_engaged: bool
    td_error: np.ndarray
    circuit: int
    """Number of circuits completed before this step."""
    fault: str | None


@dataclass(frozen=True)
class SessionEvent:
    kind: str
    """"toggle" (detail: the newly attended joint's name), "task" (detail: the
    task event kind), "fault", "settings"."""
    t_s: float
    step: int
    detail: str = ""
    data: dict[str, Any] = field(default_factory=dict)


class Session:
    """Learner + controller + task + backend, advanced one step at a time."""

    def __init__(
        self,
        backend: ArmBackend,
        task: Task,
        clock: Clock,
        *,
        control: ControlSettings = ControlSettings(),
        learner: LearnerSettings = LearnerSettings(),
        features: FeatureConfig = FeatureConfig(),
        assist: AssistSelection | None = None,
        learn_assist: bool | None = None,
        switching: str = "fixed",
    ) -> None:
        self.backend = backend
        self.clock = clock
        self.task = task
        cfg = backend.config
        self.joints = task.joints
        self.used = np.array([cfg.index(j) for j in task.joints], dtype=np.int64)
        arm_lo, arm_hi = cfg.limits_rad()
        lo_all, hi_all = arm_lo.copy(), arm_hi.copy()
        # Controlled joints are confined to the task's effective range (within the arm's limits).
        lo_all[self.used] = np.maximum(arm_lo[self.used], task.lo_rad)
        hi_all[self.used] = np.minimum(arm_hi[self.used], task.hi_rad)
        self.lo_all, self.hi_all = lo_all, hi_all
        u = self.used
        # A slice when the controlled joints are contiguous (the paper's shoulder +
        # elbow): views instead of fancy-index copies on the hot path.
        self._used_ix: slice | np.ndarray = (
            slice(int(u[0]), int(u[-1]) + 1) if np.array_equal(u, np.arange(u[0], u[-1] + 1)) else u)
        self._used_is_slice = isinstance(self._used_ix, slice)
        self.control = control
        self.safety = SafetyFilter(lo_all, hi_all, cfg.speed_cap_rad_s, control.dt_s)
        self.features = FeatureVector(task.lo_rad, task.hi_rad, features)
        self.learner_settings = learner.replace(gamma=learner.gammas(len(self.joints)))
        n_active = self.features.n_active_nominal
        w0 = np.tile(task.lo_rad / n_active, (self.features.n_features, 1))
        self.td = TrueOnlineTD(
            self.features.n_features, len(self.joints), learner.alpha / n_active,
            learner.lambda_, np.array(self.learner_settings.gamma), w0,
        )
        # The assistance strategy (default: the paper's DPCC) and, when it needs them (or
        # learn_assist=True), its learned bank and confidence terms.
        self.assist = AssistHook(self.features, task.lo_rad, alpha=learner.alpha / n_active,
                                 lam=learner.lambda_, selection=assist, learn=learn_assist, used=self.used)
        # Which joint a toggle reaches (app/control/switching.py); "fixed" changes nothing.
        self.switching = SwitchHook(switching, task.lo_rad, task.hi_rad, alpha=learner.alpha, lam=learner.lambda_,
                                    rate_hz=control.rate_hz)
        self.state = ControllerState()
        self.step_index = 0
        self.fault: str | None = None
        self.events: list[SessionEvent] = []
        self._prev_active: np.ndarray | None = None
        self._learn = AngleStep(self.features, self.td)
        self._one_minus_gamma = 1.0 - self.td.gamma
        self.prediction = np.array(task.lo_rad, dtype=np.float64)
        self.angles = np.array(task.start_rad, dtype=np.float64)
        self.angles_all = np.zeros(cfg.n_joints)
        """Last good reading of all of the arm's joints."""
        self.angles_all[self.used] = self.angles
        self.last: StepRecord | None = None
        n_all = cfg.n_joints
        self._last_read_t = float("-inf")
        self._stale_count = 0
        self._stale_ticks = int(getattr(backend, "stale_ticks", 3))
        """Consecutive repeated samples (same timestamp) that count as a stale sensor."""
        self._track_tol: float | None = getattr(backend, "tracking_tolerance_rad", None)
        """Backends that know how closely they follow commands (the simulator) let the
        session check it: a reading further than this from the commanded motion is a fault."""
        self._track_prev: tuple[np.ndarray, float, np.ndarray, np.ndarray, float] | None = None
        self.scoring = ScoringAngles(self._used_ix)
        """The task is scored on the arm's true angles (or the filtered reading)."""
        self._zeros = np.zeros(len(self.joints))
        self._zeros.flags.writeable = False
        self._zeros_all = np.zeros(n_all)
        # Readings this far outside the limits mean a sensor fault, not motion.
        self._lo_sane = (arm_lo - 0.05).tolist()
        self._hi_sane = (arm_hi + 0.05).tolist()

    # -- settings ----------------------------------------------------------------
    def set_control(self, settings: ControlSettings) -> None:
        """Swap control settings (between steps)."""
        self.control = settings
        self.safety.dt_s = settings.dt_s

    def set_assist(self, selection: AssistSelection) -> None:
        """Swap the assistance strategy (between steps)."""
        self.assist.set(selection)

    def set_switching(self, name: str) -> None:
        """Swap the switching strategy (between steps; ValueError for an unknown name, nothing
        changed). The same name keeps what it learned; another starts afresh."""
        if name == self.switching.name:
            return
        self.switching = SwitchHook(name, self.task.lo_rad, self.task.hi_rad, alpha=self.learner_settings.alpha,
                                    lam=self.learner_settings.lambda_, rate_hz=self.control.rate_hz)

    def set_learner(self, settings: LearnerSettings) -> None:
        """Swap learner settings (between steps); gamma changes the cumulant too."""
        s = settings.replace(gamma=settings.gammas(len(self.joints)))
        resume = s.learning and not self.learner_settings.learning
        self.td.set_params(
            alpha=s.alpha / self.features.n_active_nominal, lam=s.lambda_, gamma=np.array(s.gamma)
        )
        self._one_minus_gamma = 1.0 - self.td.gamma
        self.assist.set_learner(s.alpha / self.features.n_active_nominal, s.lambda_)
        self.switching.set_learner(s.alpha, s.lambda_)
        self.learner_settings = s
        if resume:
            self.td.reset_traces()
            self.assist.reset_traces()
            self.switching.reset_traces()

    def reset_learner(self) -> None:
        """Forget everything learned (weights back to the paper's initialisation)."""
        n_active = self.features.n_active_nominal
        self.td.w[...] = np.tile(self.task.lo_rad / n_active, (self.features.n_features, 1))
        self.td.reset_traces()
        self.features.reset()
        self._prev_active = None
        self.assist.reset()
        sw = self.switching
        self.switching = SwitchHook(sw.name, self.task.lo_rad, self.task.hi_rad, alpha=self.learner_settings.alpha,
                                    lam=self.learner_settings.lambda_, rate_hz=self.control.rate_hz)

    def clear_fault(self) -> None:
        self.fault = None

    def with_backend(self, backend: ArmBackend) -> Session:
        """A session on another (connected) backend that keeps what was learned.

        The new session has this one's task, settings, learner weights and feature
        traces, and its assistance strategy with what that learned; the limits and the
        safety filter come from the new arm's config (it
        must have the task's joints: ValueError otherwise). It learns no transition
        across the swap (the next step starts a new stream), and its step count,
        events and controller state start afresh, as for any new session.
        """
        new = Session(backend, self.task, self.clock, control=self.control, learner=self.learner_settings,
                      features=self.features.config, assist=self.assist.selection,
                      learn_assist=self.assist.force_learn or None, switching=self.switching.name)
        new.td.load_state_dict(self.td.state_dict())
        new.switching.load_state_dict(self.switching.state_dict())
        new.switching.break_stream()  # no usage transition across the swap either
        new.assist.finish_load(new.assist.prepare_load(self.assist.state_dict()))
        new.features.traces = self.features.traces
        return new

    # -- the step ------------------------------------------------------------------
    def _latch(self, t_s: float, reason: str, step: int) -> None:
        if self.fault is None:
            self.fault = reason
            self.events.append(SessionEvent("fault", t_s, step, reason))
        # Learn no transition across the gap: the next good step starts a new stream.
        self._prev_active = None
        self.switching.break_stream()
        self._track_prev = None
        try:
            self.backend.hold()
        except BackendError:
            pass

    def step(self, user: UserInput) -> StepRecord:
        """Advance the whole session by one control period."""
        t = self.clock.now()
        i = self.step_index
        self.step_index += 1
        zeros = self._zeros
        try:
            reading = self.backend.read()
        except BackendError as e:
            self._latch(t, f"read failed: {e}", i)
            return self._record(i, t, user, self.angles, zeros, zeros, False)
        if reading.time_s <= self._last_read_t:
            self._stale_count += 1
            if self._stale_count >= self._stale_ticks:
                self._latch(t, f"stale sensor data ({self._stale_count} repeated samples)", i)
                return self._record(i, t, user, self.angles, zeros, zeros, False)
        else:
            self._stale_count = 0
            self._last_read_t = reading.time_s
        q_all = reading.angles_rad
        q_list = q_all.tolist()
        # One test for NaN/inf and for readings well outside the limits (NaN fails
        # both sides); on plain floats, as there are only a handful of joints.
        lo_sane = self._lo_sane
        sane = (len(q_list) == len(lo_sane) and all(map(_le, lo_sane, q_list))
                and all(map(_le, q_list, self._hi_sane)))
        if not sane:
            if len(q_list) != len(lo_sane):
                reason = f"reading of {len(q_list)} joints, expected {len(self._lo_sane)}"
            elif not np.isfinite(q_all).all():
                reason = "non-finite joint reading"
            else:
                reason = "joint reading outside limits"
            self._latch(t, reason, i)
            return self._record(i, t, user, self.angles, zeros, zeros, False)
        if self._track_tol is not None and self._tracking_fault(q_all, reading.time_s, t, i):
            return self._record(i, t, user, self.angles, zeros, zeros, False)
        q = q_all[self._used_ix]
        self.angles = q
        self.angles_all = q_all

        learning = self.learner_settings.learning
        # phi_{t+1}, then learn phi_t -> phi_{t+1} with cumulant (1 - gamma) theta (or predict):
        # one compiled call when numba is there.
        learn = self._learn
        if learn.td is not self.td or learn.features is not self.features:  # swapped (a benchmark's Horde)
            learn = self._learn = AngleStep(self.features, self.td)
        prev_active = self._prev_active
        active, pred = learn(q, prev_active, self._one_minus_gamma, learning)
        assist = self.assist
        if assist.learner is not None:  # (nothing to learn for the paper's DPCC)
            assist.learn(prev_active, active, q, learning)
        switching = self.switching
        reorders = switching.reorders
        if reorders:
            switching.learn(q, self.state.attended, learning)
        self._prev_active = active
        self.prediction = pred

        task = self.task
        control = self.control
        task.phase = control.mode
        events = task.update(t, self.scoring(reading, q))
        if events:
            for ev in events:
                self._task_event(ev, i)

        if self.fault is not None:
            self._latch(t, self.fault, i)
            return self._record(i, t, user, q, zeros, zeros, False)

        state = self.state
        left = state.attended
        v, state, info = assist.control(q, pred, self._one_minus_gamma, user, state, control, t)
        self.state = state
        toggled = info.toggled
        if reorders:
            if toggled:
                self.state = state = replace(state, attended=switching.on_toggle(left))
            switching.after_step(state.attended, info.user_moving, toggled)
        if toggled:
            task.on_toggle(t)
            self.events.append(SessionEvent("toggle", t, i, self.joints[state.attended]))
        elif info.user_moving and task.switch_since_s is not None:
            task.on_move(t)
        # The whole arm's command as plain floats: zero for the joints not controlled.
        v_all = [0.0] * len(q_list)
        ix = self._used_ix
        if self._used_is_slice:
            v_all[ix] = v.tolist()
        else:
            for j, x in zip(ix.tolist(), v.tolist(), strict=True):  # type: ignore[union-attr]
                v_all[j] = x
        safe = self.safety.apply_floats(v_all, q_list)
        try:
            sent = self.backend.send(safe)
        except BackendError as e:
            self._latch(t, f"write failed: {e}", i)
            return self._record(i, t, user, q, v, zeros, False)
        self.assist.sent(sent)  # whether the arm was moved: what was sent, not what was asked
        if self._track_tol is not None:  # off in headless runs: nothing to pay there
            before = self._track_prev[2] if self._track_prev is not None else self._zeros_all
            # (reading, time it was taken, command sent now, command in force until then, when)
            self._track_prev = (q_all, reading.time_s, sent, before, self.clock.now())
        row = learn.delta_row
        td_error = row.copy() if row is not None else self.td.delta
        # self._record(...), inlined: this is every step's return. (tuple.__new__: the
        # NamedTuple without its generated __new__'s Python frame; the same record.)
        self.last = rec = _new_tuple(StepRecord, (
            i, t, control.mode, state.attended, float(user.signal), bool(user.toggle), q, pred,
            sent[ix], v, info.dpcc_engaged, td_error, len(task.circuits), self.fault))
        return rec

    def _tracking_fault(self, q_all: np.ndarray, t_read: float, t: float, i: int) -> bool:
        """Latch a fault when the arm does not do what it was told (stuck joint,
        latency spike, noisy sensor): the reading differs from the last reading plus
        the commands integrated since (the old one until the new was sent, then the
        new one) by more than the backend's tolerance (plus 10% of the motion)."""
        prev = self._track_prev
        if prev is None:
            return False
        q0, t0, v_new, v_old, t_sent = prev
        dt = t_read - t0
        if not 0.0 < dt <= 0.2:  # a long gap (paused loop): nothing to compare
            return False
        t_sent = min(max(t_sent, t0), t_read)
        moved = v_old * (t_sent - t0) + v_new * (t_read - t_sent)
        worst = float(np.abs(q_all - q0 - moved).max())
        allowed = self._track_tol + 0.1 * float(np.abs(moved).max())  # type: ignore[operator]
        if worst > allowed:
            self._latch(t, f"arm not following its commands ({worst * 1000:.1f} mrad off, allowed "
                           f"{allowed * 1000:.1f}): stuck joint, latency or sensor noise", i)
            return True
        return False

    def hold(self) -> None:
        """Command hold outside :meth:`step` (the tracking check then expects no motion)."""
        self.backend.hold()
        self._track_prev = None

    def _task_event(self, ev: TaskEvent, i: int) -> None:
        data: dict[str, Any] = {}
        if ev.kind == "circuit_done":
            data = self.task.circuits[-1].to_dict()
        self.events.append(SessionEvent("task", ev.t_s, i, ev.kind, {"detail": ev.detail, **data}))

    def _record(self, i: int, t: float, user: UserInput, q: np.ndarray, requested: np.ndarray,
                sent: np.ndarray, engaged: bool) -> StepRecord:
        rec = StepRecord(
            i, t, self.control.mode, self.state.attended, float(user.signal), bool(user.toggle),
            q, self.prediction, sent, requested, engaged, self.td.delta,
            len(self.task.circuits), self.fault,
        )
        self.last = rec
        return rec
