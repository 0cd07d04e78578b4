"""Headless experiments: the paper's protocol on a simulated clock.

A TPC training phase of ``train_circuits`` circuits, then ``dpcc_circuits``
circuits with DPCC, learning on throughout (Sherstan et al. 2015, sec. II-IV).
The mode switches at the circuit boundary. Everything runs through
:meth:`app.session.session.Session.step`, the step the live service runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any
from collections.abc import Callable

import numpy as np

from app.arms.config import load_arm_config
from app.arms.sim import SimulatedArm
from app.control.settings import PAPER_K, ControlSettings
from app.inputs.simulated_user import SimulatedUser, UserModelConfig
from app.learning.features import FeatureConfig
from app.learning.settings import LearnerSettings
from app.session.clock import SimClock
from app.session.session import Session, SessionEvent, StepRecord
from app.tasks import CircuitResult, Task, load_task
from app.tasks.stats import phase_stats

__all__ = ["ExperimentConfig", "ExperimentResult", "run_experiment", "summarize", "PAPER_K"]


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
    sensor_noise_rad: float = 0.0
    latency_s: float = 0.0

    def __post_init__(self) -> None:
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


def run_experiment(
    cfg: ExperimentConfig,
    *,
    progress: Callable[[int], None] | None = None,
) -> ExperimentResult:
    """Run the protocol; ``progress(n_circuits_done)`` is called after each circuit."""
    import time

    task = load_task(cfg.task)
    arm_cfg = load_arm_config(cfg.arm)
    clock = SimClock()
    q0 = np.zeros(arm_cfg.n_joints)
    used = [arm_cfg.index(j) for j in task.joints]
    q0[used] = task.start_rad
    backend = SimulatedArm(
        arm_cfg, clock=clock, initial_rad=q0, noise_std_rad=cfg.sensor_noise_rad,
        latency_s=cfg.latency_s, seed=cfg.seed + 1,
    )
    backend.connect()
    k = cfg.k if cfg.k is not None else PAPER_K.get(task.kind, 0.1)
    control = ControlSettings(mode="tpc" if cfg.train_circuits > 0 else "dpcc", k=k, rate_hz=cfg.rate_hz)
    learner = LearnerSettings(gamma=(cfg.gamma,), lambda_=cfg.lambda_, alpha=cfg.alpha)
    session = Session(backend, task, clock, control=control, learner=learner, features=FeatureConfig())
    user_cfg = replace(cfg.user, seed=cfg.seed)
    user = SimulatedUser(task, cfg.rate_hz, user_cfg)

    records: list[StepRecord] = []
    total = cfg.train_circuits + cfg.dpcc_circuits
    dt = 1.0 / cfg.rate_hz
    done = 0
    completed = True
    t_wall = time.perf_counter()
    last_progress_s = 0.0
    append = records.append
    while done < total:
        attended = session.state.attended
        inp = user.act(clock.now(), session.angles, attended)
        append(session.step(inp))
        clock.advance(dt)
        n = len(task.circuits)
        if n != done:
            done = n
            last_progress_s = clock.now()
            if done == cfg.train_circuits and session.control.mode != "dpcc":
                session.set_control(session.control.replace(mode="dpcc"))
            if progress is not None:
                progress(done)
        elif clock.now() - last_progress_s > cfg.max_circuit_s + (30.0 if done == 0 else 0.0):
            completed = False
            break
    backend.disconnect()
    return ExperimentResult(
        config=cfg, task=task, records=records, events=session.events, circuits=list(task.circuits),
        control=session.control, learner=session.learner_settings, completed=completed,
        wall_time_s=time.perf_counter() - t_wall,
    )


def summarize(result: ExperimentResult) -> dict[str, Any]:
    """The Table-I-style summary (the JSON document of ``summary.json``)."""
    phases: dict[str, Any] = {}
    for phase in ("tpc", "dpcc"):
        cs = [c for c in result.circuits if c.phase == phase]
        phases[phase] = phase_stats(cs)
    return {
        "task": result.task.name,
        "seed": result.config.seed,
        "steps": len(result.records),
        "rate_hz": result.config.rate_hz,
        "k": result.control.k,
        "gamma": list(result.learner.gamma),
        "completed": result.completed,
        "phases": phases,
        "circuits": [
            {"phase": c.phase, "index": c.index, "toggles": c.toggles, "time_s": round(c.time_s, 4),
             "contacts": c.contacts}
            for c in result.circuits
        ],
    }


_phase_stats = phase_stats
"""Old private name of :func:`app.tasks.stats.phase_stats` (kept importable)."""
