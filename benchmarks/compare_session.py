"""A paper-size maze session, this tree against another git revision, side by side.

    python benchmarks/compare_session.py [--base REF] [--repeats 5] [--instructions] [--diff]

Wall clock on this VM drifts by up to 2x within minutes, so speed changes are
measured here the only two ways that survive it:

* **interleaved wall time**: the base revision (checked out into a temporary
  git worktree) and this tree run the same session (maze, 30 TPC + 53 DPCC
  circuits, seed 0) alternately in fresh processes; medians and their ratio;
* **instructions per step** (``--instructions``, needs valgrind): callgrind
  counts of a 1 + 1 and a 3 + 3 circuit run; their difference divided by the
  difference in steps removes start-up and imports. Deterministic, so one run
  is enough, but about 2 minutes per revision.

``--diff`` also compares the two sessions' per-step outputs (angles, predictions,
commands, controller requests, TD errors, user signal, toggles, circuits): the
largest absolute difference of each, and whether the step and circuit counts
agree. A faster step must leave the results equal to rounding.
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_RUN = """
import sys, time
sys.path.insert(0, sys.argv[1])
from app.experiment.runner import ExperimentConfig, run_experiment
import app
assert app.__file__.startswith(sys.argv[1]), app.__file__
t, c = time.perf_counter(), time.process_time()
r = run_experiment(ExperimentConfig(task="maze", seed=0, train_circuits=int(sys.argv[2]),
                                    dpcc_circuits=int(sys.argv[3])))
print(time.perf_counter() - t, len(r.records), time.process_time() - c)
"""


_DUMP = """
import sys
sys.path.insert(0, sys.argv[1])
import numpy as np
from app.experiment.runner import ExperimentConfig, run_experiment
import app
assert app.__file__.startswith(sys.argv[1]), app.__file__
r = run_experiment(ExperimentConfig(task="maze", seed=0, train_circuits=30, dpcc_circuits=53))
rec = r.records
np.savez(sys.argv[2],
    t=np.array([x.t_s for x in rec]), attended=np.array([x.attended for x in rec]),
    signal=np.array([x.signal for x in rec]), toggle=np.array([x.toggle for x in rec]),
    angles=np.array([x.angles_rad for x in rec]), prediction=np.array([x.prediction_rad for x in rec]),
    command=np.array([x.command_rad_s for x in rec]), requested=np.array([x.requested_rad_s for x in rec]),
    engaged=np.array([x.dpcc_engaged for x in rec]), td_error=np.array([x.td_error for x in rec]),
    circuit=np.array([x.circuit for x in rec]),
    circuits=np.array([[c.toggles, c.time_s, c.contacts] for c in r.circuits]))
"""


def output_diff(trees: dict[str, Path]) -> None:
    """Run the paper-size session in each tree and print how far the outputs differ."""
    import numpy as np

    with tempfile.TemporaryDirectory() as tmp:
        out = {}
        for label, tree in trees.items():
            out[label] = Path(tmp) / f"{label}.npz"
            subprocess.run([sys.executable, "-c", _DUMP, str(tree), str(out[label])], check=True,
                           cwd=tempfile.gettempdir())
        a, b = (np.load(out[k]) for k in trees)
        print(f"  per-step outputs ({a['t'].size} vs {b['t'].size} steps, "
              f"{a['circuits'].shape[0]} vs {b['circuits'].shape[0]} circuits):")
        for k in a.files:
            x, y = a[k], b[k]
            if x.shape != y.shape:
                print(f"    {k:10s} shapes differ: {x.shape} vs {y.shape}")
            elif x.dtype.kind == "f":
                same = np.array_equal(x, y, equal_nan=True)
                d = float(np.nanmax(np.abs(x - y))) if x.size else 0.0
                print(f"    {k:10s} max |difference| {d:.3g}{' (bit-identical)' if same else ''}")
            else:
                print(f"    {k:10s} {'identical' if np.array_equal(x, y) else 'DIFFERENT'}")


def _run(tree: Path, train: int, dpcc: int, wrap: tuple[str, ...] = ()) -> tuple[str, str]:
    p = subprocess.run([*wrap, sys.executable, "-c", _RUN, str(tree), str(train), str(dpcc)],
                       capture_output=True, text=True, check=True, cwd=tempfile.gettempdir())
    return p.stdout, p.stderr


def wall_times(trees: dict[str, Path], repeats: int) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Wall and CPU seconds of each tree's session, ``repeats`` interleaved runs each.
    (CPU time counts only this process's own time: on a machine shared with other
    work it drifts less than the wall clock.)"""
    out: dict[str, list[float]] = {k: [] for k in trees}
    cpu: dict[str, list[float]] = {k: [] for k in trees}
    for i in range(repeats):
        for label, tree in trees.items():  # interleaved: drift hits both alike
            wall, steps, c = _run(tree, 30, 53)[0].split()
            out[label].append(float(wall))
            cpu[label].append(float(c))
            print(f"  run {i + 1} {label:>5}: {float(wall):6.2f} s wall, {float(c):6.2f} s CPU ({steps} steps)",
                  flush=True)
    return out, cpu


def instructions_per_step(tree: Path) -> float:
    counts = []
    _run(tree, 1, 0)  # outside valgrind first: compiled kernels are cached on disk for both runs
    with tempfile.TemporaryDirectory() as tmp:
        for c in (1, 3):
            stdout, stderr = _run(tree, c, c, ("valgrind", "--tool=callgrind",
                                               f"--callgrind-out-file={tmp}/cg.{c}"))
            ir = int(re.search(r"Collected : (\d+)", stderr).group(1))
            counts.append((ir, int(stdout.split()[1])))
    (i1, s1), (i3, s3) = counts
    return (i3 - i1) / (s3 - s1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", default="HEAD~1", help="git revision to compare against (default HEAD~1)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--instructions", action="store_true", help="also count instructions per step (valgrind)")
    ap.add_argument("--diff", action="store_true", help="also compare the per-step outputs of both sessions")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(base), args.base], check=True)
        try:
            trees = {"base": base, "this": ROOT}
            print(f"paper-size maze session, base = {args.base}, this = working tree, interleaved:")
            walls, cpus = wall_times(trees, args.repeats)
            med = {k: statistics.median(v) for k, v in walls.items()}
            mc = {k: statistics.median(v) for k, v in cpus.items()}
            print(f"  median wall: base {med['base']:.2f} s, this {med['this']:.2f} s, "
                  f"ratio this/base {med['this'] / med['base']:.2f}")
            print(f"  median CPU:  base {mc['base']:.2f} s, this {mc['this']:.2f} s, "
                  f"ratio this/base {mc['this'] / mc['base']:.2f}")
            if args.instructions:
                if shutil.which("valgrind") is None:
                    sys.exit("--instructions needs valgrind")
                ir = {k: instructions_per_step(t) for k, t in trees.items()}
                print(f"  instructions/step: base {ir['base']:,.0f}, this {ir['this']:,.0f}, "
                      f"ratio {ir['this'] / ir['base']:.2f}")
            if args.diff:
                output_diff(trees)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], check=False)


if __name__ == "__main__":
    main()
