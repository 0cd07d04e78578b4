"""Headless experiments: the paper's protocol on a simulated clock.

A TPC training phase of ``train_circuits`` circuits, then ``dpcc_circuits``
circuits with assistance, learning on throughout (Sherstan et al. 2015, sec. II-IV).
The mode switches at the circuit boundary. Everything runs through
:meth:`app.session.session.Session.step`, the step the live service runs.

The assistance of the second phase is a strategy (``assist``, default ``paper``: the
paper's DPCC); whatever it is, the phase is called ``dpcc`` in the summary (the
schema stays), and the summary's ``assist`` names the strategy and its parameters.
:func:`build_run` and :func:`run_circuits` are the protocol's parts, so that
:mod:`app.experiment.compare` can train once and run several assistances from copies
of the trained state.
"""

from __future__ import annotations

import gc
from dataclasses import dataclass, field, replace
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from app.arms.config import load_arm_config
from app.arms.sim import SimulatedArm
from app.control.assist import AssistSelection, select_assist
from app.control.settings import PAPER_K, ControlSettings
from app.control.switching import check_switching
from app.inputs.simulated_user import SimulatedUser, UserModelConfig
from app.learning.features import FeatureConfig
from app.learning.settings import LearnerSettings
from app.session.clock import SimClock
from app.session.session import Session, SessionEvent, StepRecord
from app.tasks import CircuitResult, Task, load_task
from app.tasks.stats import phase_stats, switching_stats

__all__ = ["ExperimentConfig", "ExperimentResult", "Run", "build_run", "run_circuits", "run_experiment",
           "summarize", "PAPER_K", "ARM_PROFILES", "ArmProfile"]


@dataclass(frozen=True)
class ArmProfile:
    """How the simulated arm's sensing and actuation differ from the ideal."""

    sensor_noise_rad: float
    """Gaussian noise on every angle reading (sd)."""
    latency_s: float
    """Delay from a command being sent to it taking effect."""


ARM_PROFILES: dict[str, ArmProfile] = {
    "ideal": ArmProfile(0.0, 0.0),
    "mx": ArmProfile(0.0015, 0.04),
}
"""``ideal``: exact readings, commands act at once. ``mx``: what Dynamixel MX servos
show, one encoder tick of reading noise (2 pi / 4096 = 0.0015 rad) and 40 ms from
command to motion (a bus round trip plus the servo's own control loop, in the
30-50 ms range seen on such arms). Scoring is on the true angles either way."""


@dataclass(frozen=True)
class ExperimentConfig:
    task: str = "maze"
    """Built-in layout name or path to a layout JSON."""
    train_circuits: int = 30
    dpcc_circuits: int = 53
    seed: int = 0
    k: float | None = None
    """DPCC gain; None = the paper's value for the task kind."""
    rate_hz: float = 30.0
    gamma: float = 0.95
    lambda_: float = 0.95
    """Trace decay of True Online TD(lambda) (paper: 0.95)."""
    alpha: float = 0.3
    """Normalised step size (paper: 0.3)."""
    arm: str = "bento_arm"
    max_circuit_s: float = 240.0
    """A circuit taking longer than this ends the run (reported, not hidden)."""
    user: UserModelConfig = field(default_factory=UserModelConfig)
    """The simulated user's parameters (its seed is replaced by ``seed``)."""
    user_profile: str = "default"
    """The name of the profile ``user`` came from (reported with the results)."""
    arm_profile: str = "ideal"
    """A name in :data:`ARM_PROFILES`: the simulated arm's noise and latency."""
    sensor_noise_rad: float | None = None
    """Overrides the arm profile's reading noise (None: the profile's)."""
    latency_s: float | None = None
    """Overrides the arm profile's command latency (None: the profile's)."""
    assist: str = "paper"
    """Assistance of the second phase (``python -m app experiment --list-assists``)."""
    assist_params: Mapping[str, float] = field(default_factory=dict)
    """Overrides of the strategy's parameters (validated against its ranges)."""
    switching: str = "fixed"
    """Which joint a toggle reaches (:mod:`app.control.switching`): ``fixed`` (the paper's
    cyclic order) or ``adaptive`` (learned order of upcoming use), in both phases."""

    def __post_init__(self) -> None:
        if self.arm_profile not in ARM_PROFILES:
            raise ValueError(f"unknown arm profile {self.arm_profile!r}; known: {sorted(ARM_PROFILES)}")
        if self.train_circuits < 0 or self.dpcc_circuits < 0:
            raise ValueError("circuit counts must be >= 0")
        if self.train_circuits + self.dpcc_circuits == 0:
            raise ValueError("run at least one circuit")
        # The learner's and the controller's own rules and messages, checked once here (k=None: the paper's).
        LearnerSettings(gamma=(self.gamma,), lambda_=self.lambda_, alpha=self.alpha)
        if self.k is None:
            ControlSettings(rate_hz=self.rate_hz)
        else:
            ControlSettings(rate_hz=self.rate_hz, k=self.k)
        self.selection()  # refuse a bad assistance name or parameter here, with its message
        check_switching(self.switching)

    def selection(self) -> AssistSelection:
        return select_assist(self.assist, self.assist_params)


@dataclass
class ExperimentResult:
    config: ExperimentConfig
    task: Task
    records: list[StepRecord]
    events: list[SessionEvent]
    circuits: list[CircuitResult]
    control: ControlSettings
    learner: LearnerSettings
    completed: bool
    """False when a circuit hit ``max_circuit_s``."""
    wall_time_s: float = 0.0
    assist: AssistSelection | None = None
    """The assistance of the second phase."""


@dataclass
class Run:
    """Everything a headless run advances: copy it (``copy.deepcopy``) to branch a run."""

    cfg: ExperimentConfig
    task: Task
    clock: SimClock
    backend: SimulatedArm
    session: Session
    user: SimulatedUser
    records: list[StepRecord] = field(default_factory=list)


def build_run(cfg: ExperimentConfig, *, learn_assist: bool | None = None) -> Run:
    """Task, simulated arm and user, and the session, ready for the first step.

    ``learn_assist=True`` learns the bank and confidence terms even if the chosen
    strategy does not need them (a compare trains once for several strategies).
    """
    task = load_task(cfg.task)
    arm_cfg = load_arm_config(cfg.arm)
    clock = SimClock()
    q0 = np.zeros(arm_cfg.n_joints)
    used = [arm_cfg.index(j) for j in task.joints]
    q0[used] = task.start_rad
    prof = ARM_PROFILES[cfg.arm_profile]
    backend = SimulatedArm(
        arm_cfg, clock=clock, initial_rad=q0,
        noise_std_rad=prof.sensor_noise_rad if cfg.sensor_noise_rad is None else cfg.sensor_noise_rad,
        latency_s=prof.latency_s if cfg.latency_s is None else cfg.latency_s, seed=cfg.seed + 1,
    )
    backend.connect()
    k = cfg.k if cfg.k is not None else PAPER_K.get(task.kind, 0.1)
    control = ControlSettings(mode="tpc" if cfg.train_circuits > 0 else "dpcc", k=k, rate_hz=cfg.rate_hz)
    learner = LearnerSettings(gamma=(cfg.gamma,), lambda_=cfg.lambda_, alpha=cfg.alpha)
    session = Session(backend, task, clock, control=control, learner=learner, features=FeatureConfig(),
                      assist=cfg.selection(), learn_assist=learn_assist, switching=cfg.switching)
    user_cfg = replace(cfg.user, seed=cfg.seed)
    user = SimulatedUser(task, cfg.rate_hz, user_cfg)
    return Run(cfg, task, clock, backend, session, user)


def run_circuits(run: Run, until: int, *, progress: Callable[[int], None] | None = None) -> bool:
    """Step until ``until`` circuits are done in all; switch to assistance after training.

    Returns False when a circuit took longer than ``max_circuit_s`` (the run stops).
    """
    cfg, task, clock, session = run.cfg, run.task, run.clock, run.session
    done = len(task.circuits)
    last_progress_s = clock.now() if done else 0.0
    if done >= cfg.train_circuits and session.control.mode != "dpcc":
        session.set_control(session.control.replace(mode="dpcc"))
    limit_s = cfg.max_circuit_s + (30.0 if done == 0 else 0.0)
    # No cyclic garbage collection during the loop: a step makes no reference cycles, and
    # the collector's passes over the growing list of records cost ~5% of a session.
    # (Switched back on after, as it was; nothing it would free waits meanwhile.)
    gc_was_on = gc.isenabled()
    gc.disable()
    try:
        return _step_until(run, until, progress, done, last_progress_s, limit_s)
    finally:
        if gc_was_on:
            gc.enable()


def _step_until(run: Run, until: int, progress: Callable[[int], None] | None, done: int,
                last_progress_s: float, limit_s: float) -> bool:
    """The loop of :func:`run_circuits`."""
    cfg, task, clock, session, user = run.cfg, run.task, run.clock, run.session, run.user
    dt = 1.0 / cfg.rate_hz
    append = run.records.append
    # Bound methods and the stall limit looked up once (the loop runs ~80,000 times a session).
    act, step, now, advance, scoring = user.act, session.step, clock.now, clock.advance, session.scoring
    while done < until:
        # The person looks at the arm itself, not at its sensor: the angles the task
        # was scored on (the truth on the simulator).
        seen = scoring.last
        t = now()
        append(step(act(t, session.angles if seen is None else seen, session.state.attended)))
        advance(dt)
        n = len(task.circuits)
        if n != done:
            done = n
            last_progress_s = now()
            limit_s = cfg.max_circuit_s + (30.0 if done == 0 else 0.0)
            if done == cfg.train_circuits and session.control.mode != "dpcc":
                session.set_control(session.control.replace(mode="dpcc"))
            if progress is not None:
                progress(done)
        elif now() - last_progress_s > limit_s:
            return False
    return True


def finish_run(run: Run, completed: bool, wall_time_s: float) -> ExperimentResult:
    run.backend.disconnect()
    s = run.session
    return ExperimentResult(
        config=run.cfg, task=run.task, records=run.records, events=s.events, circuits=list(run.task.circuits),
        control=s.control, learner=s.learner_settings, completed=completed, wall_time_s=wall_time_s,
        assist=s.assist.selection,
    )


def run_experiment(
    cfg: ExperimentConfig,
    *,
    progress: Callable[[int], None] | None = None,
) -> ExperimentResult:
    """Run the protocol; ``progress(n_circuits_done)`` is called after each circuit."""
    import time

    t_wall = time.perf_counter()
    run = build_run(cfg)
    completed = run_circuits(run, cfg.train_circuits + cfg.dpcc_circuits, progress=progress)
    return finish_run(run, completed, time.perf_counter() - t_wall)


def extended_summary(result: ExperimentResult) -> bool:
    """Whether the summary carries the N-joint measures (switching time, grasps) and the
    switching strategy: for tasks of more than two joints and for any switching but
    ``fixed``. A paper-style run (two joints, the fixed toggle) keeps the paper's
    summary byte for byte."""
    return len(result.task.joints) > 2 or result.config.switching != "fixed"


def summarize(result: ExperimentResult) -> dict[str, Any]:
    """The Table-I-style summary (the JSON document of ``summary.json``)."""
    phases: dict[str, Any] = {}
    extended = extended_summary(result)
    for phase in ("tpc", "dpcc"):
        cs = [c for c in result.circuits if c.phase == phase]
        phases[phase] = phase_stats(cs)
        if extended:
            phases[phase].update(switching_stats(cs))
    out = {
        "task": result.task.name,
        "seed": result.config.seed,
        "steps": len(result.records),
        "rate_hz": result.config.rate_hz,
        "k": result.control.k,
        "gamma": list(result.learner.gamma),
        "completed": result.completed,
        "assist": (result.assist or result.config.selection()).to_dict(),
        "user": {"profile": result.config.user_profile, "params": replace(result.config.user,
                                                                          seed=result.config.seed).to_dict()},
        "arm_profile": result.config.arm_profile,
        "phases": phases,
        "circuits": [
            {"phase": c.phase, "index": c.index, "toggles": c.toggles, "time_s": round(c.time_s, 4),
             "contacts": c.contacts,
             **({"switch_time_s": round(c.switch_time_s, 4), "grasps": c.grasps} if extended else {})}
            for c in result.circuits
        ],
    }
    if extended:
        out["switching"] = result.config.switching
    return out


_phase_stats = phase_stats
"""Old private name of :func:`app.tasks.stats.phase_stats` (kept importable)."""
