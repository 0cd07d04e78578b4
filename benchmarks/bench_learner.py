"""Cost of one True Online TD(lambda) step at Horde scale, next to the memory-traffic floor.

    python benchmarks/bench_learner.py [--gvfs 2,32,600,6000] [--features 2049,16385]
                                       [--steps 300] [--repeats 5] [--backends numpy,numba]

For each size (GVFs x features) it times ``TrueOnlineTD.update`` on a stream of
active sets from the paper's feature vector (4-D tile coding, 100 tilings +
bias, 101 active) along a slow random walk of two joint angles, so successive
sets overlap as they do on an arm, and folds (every ~67 steps) are included.
Printed next to it, measured in the same run and interleaved with it:

* **floor**: the bare memory traffic a step cannot avoid: gather the active rows
  of the learner's ``(n_features, 2 n_gvfs)`` array (weights and traces of every
  GVF) into a buffer and scatter them back (the faster of numpy's
  ``take``/``put`` and a compiled loop);
* **x floor**: the step's cost over that floor;
* **30 Hz budget**: the share of the 33.3 ms period of a 30 Hz control step.

Medians over ``--repeats`` rounds of ``--steps`` steps. 16,385 features is the
``FeatureConfig(memory_size=16384)`` option (plus the bias).
"""

from __future__ import annotations

import argparse
import statistics
import time

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout's app, not an installed one

from app.learning.features import FeatureConfig, FeatureVector  # noqa: E402
from app.learning.gvf import TrueOnlineTD, numba_available  # noqa: E402

BUDGET_S = 1.0 / 30.0


def active_stream(n_features: int, steps: int, seed: int = 0) -> list[np.ndarray]:
    """Active sets of the paper's features along a slow random walk of two angles."""
    fv = FeatureVector(np.array([-0.5, -0.1]), np.array([0.5, 0.5]),
                       FeatureConfig(memory_size=n_features - 1))
    rng = np.random.default_rng(seed)
    q = np.array([0.0, 0.2])
    out = []
    for _ in range(steps + 1):
        q = np.clip(q + rng.normal(0.0, 0.01, 2), [-0.5, -0.1], [0.5, 0.5])  # ~0.3 rad/s at 30 Hz
        out.append(fv(q))
    return out


def _floor_numba():
    if not numba_available():
        return None
    from numba import njit

    @njit(cache=True, nogil=True)
    def gather_scatter(m: np.ndarray, idx: np.ndarray, buf: np.ndarray) -> None:
        for r in range(idx.shape[0]):
            buf[r, :] = m[idx[r]]
        for r in range(idx.shape[0]):
            m[idx[r]] = buf[r, :]

    return gather_scatter


def floor_cost(m: np.ndarray, stream: list[np.ndarray], steps: int, nb) -> float:
    """Mean seconds per step of gather + scatter of the active rows (the faster way)."""
    buf = np.empty((max(a.size for a in stream), m.shape[1]))
    best = float("inf")
    t0 = time.perf_counter()
    for t in range(steps):
        a = stream[t]
        b = np.take(m, a, axis=0, out=buf[: a.size])
        m[a] = b
    best = min(best, (time.perf_counter() - t0) / steps)
    if nb is not None:
        nb(m, stream[0], buf)  # compile outside the timing
        t0 = time.perf_counter()
        for t in range(steps):
            nb(m, stream[t], buf)
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def step_cost(td: TrueOnlineTD, stream: list[np.ndarray], steps: int, cum: np.ndarray,
              out: np.ndarray) -> float:
    t0 = time.perf_counter()
    for t in range(steps):
        td.update(stream[t], cum, stream[t + 1], assume_unique=True, out=out)
    return (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gvfs", default="2,32,600,6000")
    ap.add_argument("--features", default="2049,16385")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--backends", default="numpy,numba")
    args = ap.parse_args()
    backends = [b for b in args.backends.split(",") if b != "numba" or numba_available()]
    nb_floor = _floor_numba()
    print(f"TrueOnlineTD.update, 101 active features, {args.steps} steps x {args.repeats} rounds "
          f"(median; numba {'installed' if numba_available() else 'NOT installed'})")
    head = f"{'GVFs':>6} {'features':>8} {'floor':>9}"
    for b in backends:
        head += f" | {b + ' step':>11} {'x floor':>7} {'30 Hz':>6}"
    print(head)
    for n_features in (int(x) for x in args.features.split(",")):
        stream = active_stream(n_features, args.steps)
        for n_gvfs in (int(x) for x in args.gvfs.split(",")):
            rng = np.random.default_rng(1)
            gam = 1.0 - 1.0 / np.linspace(5, 120, n_gvfs)  # a Horde of time scales
            w0 = rng.normal(0.0, 0.01, (n_features, n_gvfs))
            tds = {b: TrueOnlineTD(n_features, n_gvfs, 0.3 / 101, 0.95, gam, w0, backend=b)  # type: ignore[arg-type]
                   for b in backends}
            del w0
            cum = rng.normal(0.0, 0.05, n_gvfs)
            out = np.empty(n_gvfs)
            for td in tds.values():  # warm up: compile, touch the memory
                step_cost(td, stream, 3, cum, out)
            floors: list[float] = []
            costs: dict[str, list[float]] = {b: [] for b in backends}
            for _ in range(args.repeats):  # interleaved: machine drift hits all alike
                floors.append(floor_cost(next(iter(tds.values()))._m, stream, args.steps, nb_floor))
                for b, td in tds.items():
                    costs[b].append(step_cost(td, stream, args.steps, cum, out))
            fl = statistics.median(floors)
            line = f"{n_gvfs:>6} {n_features:>8} {fl * 1e3:>7.3f}ms"
            for b in backends:
                c = statistics.median(costs[b])
                line += f" | {c * 1e3:>9.3f}ms {c / fl:>7.2f} {c / BUDGET_S:>6.1%}"
            print(line, flush=True)
            del tds


if __name__ == "__main__":
    main()
