"""A paper-size maze session, this tree against another git revision, side by side.

    python benchmarks/compare_session.py [--base REF] [--repeats 5] [--instructions]

Wall clock on this VM drifts by up to 2x within minutes, so speed changes are
measured here the only two ways that survive it:

* **interleaved wall time**: the base revision (checked out into a temporary
  git worktree) and this tree run the same session (maze, 30 TPC + 53 DPCC
  circuits, seed 0) alternately in fresh processes; medians and their ratio;
* **instructions per step** (``--instructions``, needs valgrind): callgrind
  counts of a 1 + 1 and a 3 + 3 circuit run; their difference divided by the
  difference in steps removes start-up and imports. Deterministic, so one run
  is enough, but about 2 minutes per revision.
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
t = time.perf_counter()
r = run_experiment(ExperimentConfig(task="maze", seed=0, train_circuits=int(sys.argv[2]), dpcc_circuits=int(sys.argv[3])))
print(time.perf_counter() - t, len(r.records))
"""


def _run(tree: Path, train: int, dpcc: int, wrap: tuple[str, ...] = ()) -> tuple[str, str]:
    p = subprocess.run([*wrap, sys.executable, "-c", _RUN, str(tree), str(train), str(dpcc)],
                       capture_output=True, text=True, check=True, cwd=tempfile.gettempdir())
    return p.stdout, p.stderr


def wall_times(trees: dict[str, Path], repeats: int) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {k: [] for k in trees}
    for i in range(repeats):
        for label, tree in trees.items():  # interleaved: drift hits both alike
            wall, steps = _run(tree, 30, 53)[0].split()
            out[label].append(float(wall))
            print(f"  run {i + 1} {label:>5}: {float(wall):6.2f} s ({steps} steps)", flush=True)
    return out


def instructions_per_step(tree: Path) -> float:
    counts = []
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
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(base), args.base], check=True)
        try:
            trees = {"base": base, "this": ROOT}
            print(f"paper-size maze session, base = {args.base}, this = working tree, interleaved:")
            walls = wall_times(trees, args.repeats)
            med = {k: statistics.median(v) for k, v in walls.items()}
            print(f"  median wall: base {med['base']:.2f} s, this {med['this']:.2f} s, "
                  f"ratio this/base {med['this'] / med['base']:.2f}")
            if args.instructions:
                if shutil.which("valgrind") is None:
                    sys.exit("--instructions needs valgrind")
                ir = {k: instructions_per_step(t) for k, t in trees.items()}
                print(f"  instructions/step: base {ir['base']:,.0f}, this {ir['this']:,.0f}, "
                      f"ratio {ir['this'] / ir['base']:.2f}")
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], check=False)


if __name__ == "__main__":
    main()
