"""The simulated user's own cost per step, side by side against other checkouts.

    python benchmarks/user_step_cost.py [--train 3] [--dpcc 3] [--arm-profile ideal] [--repeats 7]
                                        [--against DIR ...]

Records what the user observes in one headless maze run of this checkout (the
paper's protocol, shortened: ``--train`` TPC and ``--dpcc`` DPCC circuits; the
angles they see, the joint they attend, the task's target and circuit count,
and their outputs), then replays it into a fresh ``SimulatedUser`` of this
checkout and of each ``--against`` checkout (a directory holding an ``app``
package, e.g. ``git archive <commit> | tar -x -C DIR``), one process per replay,
interleaved round by round so machine noise hits all alike. Prints the median
over rounds of the mean cost of ``act`` per step, and how many of the replayed
outputs differ from the recorded ones (0: the same user). The session, arm and
learner are not in the measurement: only the user.

For a count that does not depend on the load of a shared machine, run a replay
under ``valgrind --tool=callgrind`` with the full trace and with a one-step
trace (``--steps 1``) and divide the difference of the instruction counts by
the number of steps.
"""

from __future__ import annotations

import argparse
import pickle
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent.parent


def record(train: int, dpcc: int, arm: str, path: Path) -> int:
    """Run this checkout headless and write the user's observations and outputs to ``path``."""
    sys.path.insert(0, str(HERE))
    from app.experiment.runner import ExperimentConfig, build_run

    run = build_run(ExperimentConfig(task="maze", train_circuits=train, dpcc_circuits=dpcc, seed=0,
                                     arm_profile=arm))
    task, clock, session, user = run.task, run.clock, run.session, run.user
    rows: list[tuple[Any, ...]] = []
    dt = 1.0 / run.cfg.rate_hz
    while len(task.circuits) < train + dpcc:
        if len(task.circuits) >= train and session.control.mode != "dpcc":
            session.set_control(session.control.replace(mode="dpcc"))
        seen = session.scoring.last
        angles = (session.angles if seen is None else seen).copy()
        attended = session.state.attended
        t = clock.now()
        inp = user.act(t, angles, attended)
        rows.append((t, angles, attended, task.target, len(task.circuits), inp.signal, inp.toggle))
        session.step(inp)
        clock.advance(dt)
    with open(path, "wb") as f:
        pickle.dump(rows, f)
    return len(rows)


def replay(root: str, trace: str, steps: int) -> None:
    """Feed the recorded observations to the user of the checkout at ``root``; print
    ``us_per_step mismatches``."""
    sys.path.insert(0, root)
    from app.inputs.user import SimulatedUser, UserModelConfig
    from app.tasks import load_task

    with open(trace, "rb") as f:
        rows = pickle.load(f)[:steps] if steps else pickle.load(f)
    task = load_task("maze")
    user = SimulatedUser(task, 30.0, UserModelConfig(seed=0))
    planner = user.planner
    if hasattr(planner, "_ray_choice"):  # load the compiled scans before the clock starts
        planner._ray_choice(100, 100, 0.03, 0.0, 1.0, -1)
        planner._l_path_clear(planner.view.target_rad, planner.view.target_rad, 0, 0.03)
    circuits = task.circuits
    mismatches = 0
    t0 = time.perf_counter()
    for t, angles, attended, target, n_circuits, signal, toggle in rows:
        task.target = target
        while len(circuits) < n_circuits:
            circuits.append(None)  # the view reads only how many there are
        inp = user.act(t, angles, attended)
        mismatches += inp.signal != signal or inp.toggle != toggle
    wall = time.perf_counter() - t0
    print(f"{wall / len(rows) * 1e6:.3f} {mismatches}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--train", type=int, default=3)
    ap.add_argument("--dpcc", type=int, default=3)
    ap.add_argument("--arm-profile", default="ideal")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--against", nargs="*", default=[], help="other checkouts to measure side by side")
    ap.add_argument("--trace", help="write (or, with --replay, read) the trace here")
    ap.add_argument("--replay", metavar="ROOT", help="(internal) replay the trace into ROOT's user")
    ap.add_argument("--steps", type=int, default=0, help="replay only the first N steps (0: all)")
    args = ap.parse_args()
    if args.replay:
        replay(args.replay, args.trace, args.steps)
        return
    trace = Path(args.trace) if args.trace else Path(tempfile.mkdtemp()) / "user_trace.pkl"
    n = record(args.train, args.dpcc, args.arm_profile, trace)
    roots = [str(HERE), *[str(Path(d).resolve()) for d in args.against]]
    print(f"trace: {n} steps (maze, {args.train} TPC + {args.dpcc} DPCC circuits, arm {args.arm_profile}), "
          f"{trace}; {args.repeats} rounds, interleaved")
    costs: dict[str, list[float]] = {r: [] for r in roots}
    wrong: dict[str, int] = {}
    for _ in range(args.repeats):
        for r in roots:
            out = subprocess.run([sys.executable, __file__, "--replay", r, "--trace", str(trace)],
                                 check=True, capture_output=True, text=True).stdout.split()
            costs[r].append(float(out[0]))
            wrong[r] = int(out[1])
    for r in roots:
        xs = costs[r]
        print(f"  {r}: {statistics.median(xs):7.2f} us/step median (min {min(xs):.2f}, max {max(xs):.2f}); "
              f"outputs differing from the recording: {wrong[r]}")


if __name__ == "__main__":
    main()
