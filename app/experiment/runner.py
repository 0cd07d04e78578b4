"""Headless experiments: the paper's protocol on a simulated clock.

A TPC training phase of ``train_circuits`` circuits, then ``dpcc_circuits``
circuits with DPCC, learning on throughout (Sherstan et al. 2015, sec. II-IV).
The mode switches at the circuit boundary. Everything runs through
:meth:`app.session.session.Session.step`, the step the live service runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from app.arms.config import load_arm_config
from app.arms.sim import SimulatedArm
from app.control.settings import ControlSettings
from app.inputs.simulated_user import SimulatedUser, UserModelConfig
from app.learning.features import FeatureConfig
from app.learning.settings import LearnerSettings
from app.session.clock import SimClock
from app.session.session import Session, SessionEvent, StepRecord
from app.tasks import CircuitResult, Task, load_task

__all__ = ["ExperimentConfig", "ExperimentResult", "run_experiment", "summarize", "PAPER_K", "ARM_PROFILES",
           "ArmProfile"]

PAPER_K = {"maze": 0.1, "waypoints": 0.025}
"""The paper's DPCC gain per task kind (maze: 0.1; waypoints: 0.5 / 20 = 0.025)."""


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

    def __post_init__(self) -> None:
        if self.arm_profile not in ARM_PROFILES:
            raise ValueError(f"unknown arm profile {self.arm_profile!r}; known: {sorted(ARM_PROFILES)}")
        if self.train_circuits < 0 or self.dpcc_circuits < 0:
            raise ValueError("circuit counts must be >= 0")
        if self.train_circuits + self.dpcc_circuits == 0:
            raise ValueError("run at least one circuit")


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
    prof = ARM_PROFILES[cfg.arm_profile]
    backend = SimulatedArm(
        arm_cfg, clock=clock, initial_rad=q0,
        noise_std_rad=prof.sensor_noise_rad if cfg.sensor_noise_rad is None else cfg.sensor_noise_rad,
        latency_s=prof.latency_s if cfg.latency_s is None else cfg.latency_s, seed=cfg.seed + 1,
    )
    backend.connect()
    k = cfg.k if cfg.k is not None else PAPER_K.get(task.kind, 0.1)
    control = ControlSettings(mode="tpc" if cfg.train_circuits > 0 else "dpcc", k=k, rate_hz=cfg.rate_hz)
    learner = LearnerSettings(gamma=(cfg.gamma,))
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
        # The person looks at the arm itself, not at its sensor: the angles the task
        # was scored on (the truth on the simulator).
        seen = session.scoring.last
        inp = user.act(clock.now(), session.angles if seen is None else seen, attended)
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
        phases[phase] = _phase_stats(cs)
    return {
        "task": result.task.name,
        "seed": result.config.seed,
        "steps": len(result.records),
        "rate_hz": result.config.rate_hz,
        "k": result.control.k,
        "gamma": list(result.learner.gamma),
        "completed": result.completed,
        "user": {"profile": result.config.user_profile, "params": replace(result.config.user,
                                                                          seed=result.config.seed).to_dict()},
        "arm_profile": result.config.arm_profile,
        "phases": phases,
        "circuits": [
            {"phase": c.phase, "index": c.index, "toggles": c.toggles, "time_s": round(c.time_s, 4),
             "contacts": c.contacts}
            for c in result.circuits
        ],
    }


def _phase_stats(cs: list[CircuitResult]) -> dict[str, Any]:
    if not cs:
        return {"circuits": 0, "toggles": {"mean": None, "std": None, "min": None},
                "time_s": {"mean": None, "std": None, "min": None}, "contacts": {"mean": None}}
    tog = np.array([c.toggles for c in cs], dtype=np.float64)
    tim = np.array([c.time_s for c in cs], dtype=np.float64)
    con = np.array([c.contacts for c in cs], dtype=np.float64)
    std = (lambda x: float(x.std(ddof=1)) if x.size > 1 else 0.0)
    return {
        "circuits": len(cs),
        "toggles": {"mean": float(tog.mean()), "std": std(tog), "min": int(tog.min())},
        "time_s": {"mean": float(tim.mean()), "std": std(tim), "min": float(tim.min())},
        "contacts": {"mean": float(con.mean())},
    }
