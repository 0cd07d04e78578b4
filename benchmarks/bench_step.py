"""Cost of one full control step and the real-time factor of a paper-size session.

    python benchmarks/bench_step.py [--repeats 7] [--steps 3000] [--backend auto|numpy|numba]

Prints medians over repeats, measured side by side in one run:
* one full step (features + True Online TD(lambda) for 2, 8 and 32 GVFs +
  TPC/DPCC controller + safety filter + simulated arm), the way Session.step
  composes them (target: < 0.3 ms for 32 GVFs);
* ``Session.step`` itself (the paper's 2 GVFs, maze task, DPCC, simulated arm),
  fed recorded simulated-user inputs, and the simulated user's own cost per step
  (target: full step < 20 us);
* a whole paper-size maze session (30 TPC + 53 DPCC circuits) headless: wall
  time and real-time factor (target: < 2 s).

``--backend`` picks the learner's path (``DPCC_LEARNER_BACKEND``) for all of it.

    python benchmarks/bench_step.py --against /path/to/other/checkout [--rounds 5]

measures ``Session.step`` (replayed inputs) and the paper-size session in that checkout
and in this one, alternately, each measurement in its own process, and prints both
medians and their ratio (this / other): the way to compare revisions on a shared,
noisy machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import time
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

# This checkout's app, not an installed one (or, for --against's workers, the checkout compared).
sys.path.insert(0, os.environ.get("DPCC_BENCH_ROOT") or str(Path(__file__).resolve().parent.parent))

from app.arms.config import load_arm_config  # noqa: E402
from app.arms.sim import SimulatedArm  # noqa: E402
from app.control.controller import ControllerState, UserInput, control_step  # noqa: E402
from app.control.safety import SafetyFilter  # noqa: E402
from app.control.settings import ControlSettings  # noqa: E402
from app.experiment.runner import ExperimentConfig, run_experiment  # noqa: E402
from app.inputs.simulated_user import SimulatedUser, UserModelConfig  # noqa: E402
from app.learning.features import FeatureVector  # noqa: E402
from app.learning.gvf import TrueOnlineTD  # noqa: E402
from app.session.clock import SimClock  # noqa: E402
from app.session.session import Session  # noqa: E402
from app.tasks import load_task  # noqa: E402


def full_step_cost(n_gvfs: int, steps: int, seed: int = 0) -> float:
    """Median-free mean cost (s) of one composed step with ``n_gvfs`` GVFs."""
    cfg = load_arm_config()
    clock = SimClock()
    arm = SimulatedArm(cfg, clock=clock)
    arm.connect()
    lo, hi = np.array([-0.45, -0.05]), np.array([0.45, 0.40])
    fv = FeatureVector(lo, hi)
    gam = 1.0 - 1.0 / np.linspace(5, 120, n_gvfs)  # a Horde of time scales
    td = TrueOnlineTD(fv.n_features, n_gvfs, 0.3 / fv.n_active_nominal, 0.95, gam,
                      np.full((fv.n_features, n_gvfs), -0.45 / fv.n_active_nominal))
    settings = ControlSettings(mode="dpcc", k=0.1)
    a_lo, a_hi = cfg.limits_rad()
    safety = SafetyFilter(a_lo, a_hi, cfg.speed_cap_rad_s, settings.dt_s)
    state = ControllerState()
    rng = np.random.default_rng(seed)
    signals = rng.uniform(-1, 1, steps)
    prev = None
    used = np.array([0, 1])
    one_minus_g = 1.0 - gam
    t0 = time.perf_counter()
    for i in range(steps):
        q_all = arm.read().angles_rad
        q = q_all[used]
        active = fv(q)
        if prev is not None:
            pred = td.update(prev, one_minus_g * q[i % 2], active, assume_unique=True)
        else:
            pred = td.predict(active)
        prev = active
        v, state, _ = control_step(q, pred[:2], UserInput(float(signals[i]), i % 97 == 0), state, settings, clock.now())
        v_all = np.zeros(cfg.n_joints)
        v_all[used] = v
        arm.send(safety.apply(v_all, q_all))
        clock.advance(settings.dt_s)
    return (time.perf_counter() - t0) / steps


def session_step_cost(steps: int, seed: int = 0) -> tuple[float, float]:
    """Median cost (s) of ``Session.step`` (maze, DPCC, 2 GVFs) over chunks of 100 steps,
    and the simulated user's mean cost per step (its inputs drive the session)."""
    task = load_task("maze")
    cfg = load_arm_config()
    clock = SimClock()
    q0 = np.zeros(cfg.n_joints)
    q0[[cfg.index(j) for j in task.joints]] = task.start_rad
    arm = SimulatedArm(cfg, clock=clock, initial_rad=q0, seed=seed + 1)
    arm.connect()
    session = Session(arm, task, clock, control=ControlSettings(mode="dpcc", k=0.1))
    user = SimulatedUser(task, 30.0, replace(UserModelConfig(), seed=seed))
    dt = 1.0 / 30.0
    chunks, user_s = [], 0.0
    for _ in range(steps // 100):
        t_step = 0.0
        for _ in range(100):
            t0 = time.perf_counter()
            inp = user.act(clock.now(), session.angles, session.state.attended)
            t1 = time.perf_counter()
            session.step(inp)
            t2 = time.perf_counter()
            clock.advance(dt)
            user_s += t1 - t0
            t_step += t2 - t1
        chunks.append(t_step / 100)
    return statistics.median(chunks), user_s / (100 * len(chunks))


def replayed_step_cost(steps: int, seed: int = 0) -> float:
    """Median cost (s of CPU time) of ``Session.step`` over 100-step chunks, fed the inputs
    the simulated user gave in a first run (so the user's cost is not in it). CPU time,
    not the wall clock: on a shared machine a chunk's wall time includes the time the
    process waited for a core (up to 100x the step itself at a load average of 15)."""
    task = load_task("maze")
    cfg = load_arm_config()

    def build() -> tuple[Session, SimClock]:
        clock = SimClock()
        q0 = np.zeros(cfg.n_joints)
        q0[[cfg.index(j) for j in task.joints]] = task.start_rad
        arm = SimulatedArm(cfg, clock=clock, initial_rad=q0, seed=seed + 1)
        arm.connect()
        return Session(arm, load_task("maze"), clock, control=ControlSettings(mode="dpcc", k=0.1)), clock

    session, clock = build()
    user = SimulatedUser(session.task, 30.0, replace(UserModelConfig(), seed=seed))
    inputs = []
    for _ in range(steps):
        inputs.append(user.act(clock.now(), session.angles, session.state.attended))
        session.step(inputs[-1])
        clock.advance(1.0 / 30.0)
    session, clock = build()
    step, advance = session.step, clock.advance
    chunks = []
    for c0 in range(0, steps - 99, 100):
        t0 = time.thread_time()
        for inp in inputs[c0:c0 + 100]:
            step(inp)
            advance(1.0 / 30.0)
        chunks.append((time.thread_time() - t0) / 100)
    return statistics.median(chunks)


def _worker(kind: str, steps: int) -> None:
    """One measurement in this process (``--against``): a JSON line on stdout."""
    if kind == "step":
        print(json.dumps({"step_s": replayed_step_cost(steps)}))
        return
    run_experiment(ExperimentConfig(task="maze", train_circuits=1, dpcc_circuits=0, seed=0))  # kernels loaded
    c0 = time.process_time()
    result = run_experiment(ExperimentConfig(task="maze", train_circuits=30, dpcc_circuits=53, seed=0))
    print(json.dumps({"wall_s": result.wall_time_s, "cpu_s": time.process_time() - c0,
                      "steps": len(result.records)}))


def against(other: Path, rounds: int, steps: int) -> None:
    """This checkout and ``other`` alternately, each measurement in a fresh process."""
    here = Path(__file__).resolve().parent.parent
    script = "benchmarks/bench_step.py"
    res: dict[str, dict[str, list[float]]] = {"this": {}, "other": {}}
    for _ in range(rounds):
        for kind in ("step", "session"):
            for name, root in (("other", other), ("this", here)):
                # The other checkout may predate --worker: run this file against its app.
                env = dict(os.environ, PYTHONPATH=str(root), DPCC_BENCH_ROOT=str(root))
                out = subprocess.run([sys.executable, str(here / script), "--worker", kind, "--steps", str(steps)],
                                     cwd=root, env=env, capture_output=True, text=True, check=True).stdout
                for k, v in json.loads(out.strip().splitlines()[-1]).items():
                    res[name].setdefault(k, []).append(v)
    print(f"side by side ({rounds} alternating rounds, each in its own process): this = {here}, other = {other}")
    for key, label, scale, unit in (("step_s", "Session.step (replayed inputs, CPU time, median of 100-step chunks; target < 20 us)", 1e6, "us"),
                                    ("wall_s", "paper-size maze session, wall time (target < 2 s)", 1.0, "s"),
                                    ("cpu_s", "paper-size maze session, CPU time", 1.0, "s")):
        a, b = res["this"][key], res["other"][key]
        print(f"  {label}: this {statistics.median(a) * scale:.2f} {unit} (min {min(a) * scale:.2f}), "
              f"other {statistics.median(b) * scale:.2f} {unit} (min {min(b) * scale:.2f}), "
              f"ratio {statistics.median(a) / statistics.median(b):.2f}")
    steps_run = res["this"]["steps"][0]
    wall = statistics.median(res["this"]["wall_s"])
    print(f"  this: {steps_run:.0f} steps, {steps_run / 30.0 / wall:.0f}x real time")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--session-repeats", type=int, default=3)
    ap.add_argument("--backend", default="auto", choices=("auto", "numpy", "numba"))
    ap.add_argument("--against", type=Path, default=None, help="another checkout to compare with, side by side")
    ap.add_argument("--rounds", type=int, default=5, help="alternating rounds for --against")
    ap.add_argument("--worker", choices=("step", "session"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.backend != "auto":
        os.environ["DPCC_LEARNER_BACKEND"] = args.backend
    if args.worker:
        _worker(args.worker, args.steps)
        return
    if args.against is not None:
        against(args.against.resolve(), args.rounds, args.steps)
        return
    from app.learning.gvf import resolve_backend

    print(f"learner backend: {resolve_backend()}")

    print(f"full step (features + GVFs + controller + safety + simulated arm), {args.steps} steps, "
          f"median of {args.repeats}:")
    res: dict[int, list[float]] = {2: [], 8: [], 32: []}
    for _ in range(args.repeats):
        for n in res:  # interleaved so machine noise hits all sizes alike
            res[n].append(full_step_cost(n, args.steps))
    for n, xs in res.items():
        print(f"  {n:>2} GVFs: {statistics.median(xs) * 1e6:7.1f} us/step "
              f"(min {min(xs) * 1e6:.1f}, max {max(xs) * 1e6:.1f})")
    print(f"  ratio 32/2 GVFs: {statistics.median(res[32]) / statistics.median(res[2]):.2f}")

    print(f"\nSession.step (maze, DPCC, 2 GVFs, simulated arm; inputs from the simulated user), "
          f"{args.steps} steps, median of {args.repeats}:")
    sess, users = [], []
    for _ in range(args.repeats):
        a, b = session_step_cost(args.steps)
        sess.append(a)
        users.append(b)
    print(f"  Session.step: {statistics.median(sess) * 1e6:7.1f} us/step (median of 100-step chunks; "
          f"min {min(sess) * 1e6:.1f}, max {max(sess) * 1e6:.1f}; target < 20 us)")
    print(f"  simulated user: {statistics.median(users) * 1e6:7.1f} us/step")

    print(f"\npaper-size maze session (30 TPC + 53 DPCC circuits, simulated user, 2 GVFs), "
          f"median of {args.session_repeats}:")
    walls, steps = [], 0
    for r in range(args.session_repeats):
        t0 = time.perf_counter()
        result = run_experiment(ExperimentConfig(task="maze", train_circuits=30, dpcc_circuits=53, seed=r))
        walls.append(time.perf_counter() - t0)
        steps = len(result.records)
        sim_s = steps / result.config.rate_hz
        print(f"  seed {r}: {walls[-1]:.2f} s wall for {steps} steps ({sim_s:.0f} s simulated): "
              f"{sim_s / walls[-1]:.0f}x real time, {walls[-1] / steps * 1e6:.1f} us/step")
    print(f"  median wall time {statistics.median(walls):.2f} s (target < 2 s)")


if __name__ == "__main__":
    main()
