"""Does the live loop hold 30 Hz with a Horde of GVFs? A ControlLoop ticking in real time.

    python benchmarks/bench_horde_loop.py [--gvfs 6000] [--seconds 30] [--task waypoints]
    python benchmarks/bench_horde_loop.py --serve-gvfs 6000 -- [serve options]

The second form is ``python -m app serve`` with every session's learner replaced by
a Horde of ``--serve-gvfs`` GVFs (as below): ``benchmarks/live_soak.py --gvfs 6000``
runs it with the dashboard open in a browser.

Builds the live :class:`app.live.loop.ControlLoop` (simulated arm, simulated user,
its real clock and absolute-deadline scheduling, snapshots published every tick),
headless (no dashboard), and runs it twice for ``--seconds`` each: with the
session's own 2 GVFs, then with a learner of ``--gvfs`` GVFs on the same
features (the session's 2 plus extra GVFs over a spread of time scales, each with
the angle of a controlled joint as its cumulant). The session reads the first 2
predictions, so control is the same. Prints the loop's own timing: period mean,
lateness p99 and max, skipped deadlines and the step cost.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout's app, not an installed one

from app.learning.gvf import TrueOnlineTD  # noqa: E402
from app.live.loop import ControlLoop, LoopConfig  # noqa: E402


class HordeLearner:
    """A TrueOnlineTD of ``n_gvfs`` GVFs seen by the session as its ``n`` own GVFs
    (the first ``n`` columns); the others learn alongside on tiled cumulants."""

    def __init__(self, own: TrueOnlineTD, n_gvfs: int) -> None:
        n = own.n_gvfs
        gam = np.concatenate([own.gamma, 1.0 - 1.0 / np.linspace(2, 300, n_gvfs - n)])
        w0 = np.tile(own.w, (1, -(-n_gvfs // n)))[:, :n_gvfs]
        self.big = TrueOnlineTD(own.n_features, n_gvfs, own.alpha, own.lam, gam, w0)
        self.n = self.n_gvfs = n
        self.n_features = own.n_features
        self.gamma = own.gamma
        self._cum = np.empty(n_gvfs)
        self._pred = np.empty(n_gvfs)
        self._reps = -(-n_gvfs // n)

    def update(self, active, cumulant, active_next, *, assume_unique=False, out=None):  # type: ignore[no-untyped-def]
        self._cum[:] = np.tile(cumulant, self._reps)[: self._cum.size]
        self.big.update(active, self._cum, active_next, assume_unique=assume_unique, out=self._pred)
        return self._pred[: self.n].copy()

    def predict(self, active, *, assume_unique=False, out=None):  # type: ignore[no-untyped-def]
        return self.big.predict(active, assume_unique=assume_unique)[: self.n]

    @property
    def delta(self) -> np.ndarray:
        return self.big.delta[: self.n]

    def set_params(self, *, alpha: float | None = None, lam: float | None = None,
                   gamma: np.ndarray | None = None) -> None:
        g = None
        if gamma is not None:
            g = self.big.gamma.copy()
            g[: self.n] = gamma
            self.gamma = g[: self.n].copy()
        self.big.set_params(alpha=alpha, lam=lam, gamma=g)

    def reset_traces(self) -> None:
        self.big.reset_traces()

    @property
    def w(self) -> np.ndarray:
        """The session's own GVFs' weights (reading them materialises the whole Horde's)."""
        return self.big.w[:, : self.n]


def serve_with_horde(n_gvfs: int, serve_args: list[str]) -> int:
    """``python -m app serve serve_args`` with every session learning ``n_gvfs`` GVFs."""
    from app.cli import main as cli_main
    from app.session.session import Session

    init = Session.__init__

    def horde_init(self: Session, *a: Any, **k: Any) -> None:
        init(self, *a, **k)
        self.td = HordeLearner(self.td, n_gvfs)  # type: ignore[assignment]

    Session.__init__ = horde_init  # type: ignore[method-assign]
    return cli_main(["serve", *serve_args])


def run(n_gvfs: int, seconds: float, task: str) -> dict[str, float]:
    loop = ControlLoop(LoopConfig(task=task, auto_dpcc_after=1))
    if n_gvfs > loop.session.td.n_gvfs:
        loop.session.td = HordeLearner(loop.session.td, n_gvfs)  # type: ignore[assignment]
    loop.start()
    time.sleep(seconds)
    loop.stop(checkpoint=False)
    t = loop.timing()
    return {"ticks": t.ticks, "period_mean_ms": t.period_mean_ms, "lateness_p99_ms": t.lateness_p99_ms,
            "lateness_max_ms": t.lateness_max_ms, "overruns": t.overruns,
            "step_mean_ms": t.step_cost_mean_ms, "step_p99_ms": t.step_cost_p99_ms}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gvfs", type=int, default=6000)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--task", default="waypoints")
    ap.add_argument("--serve-gvfs", type=int, default=None, help="run serve with this Horde (options after --)")
    argv = sys.argv[1:]
    serve_args = argv[argv.index("--") + 1 :] if "--" in argv else []
    args = ap.parse_args(argv[: argv.index("--")] if "--" in argv else argv)
    if args.serve_gvfs is not None:
        sys.exit(serve_with_horde(args.serve_gvfs, serve_args))
    print(f"ControlLoop at 30 Hz, real clock, simulated arm and user, {args.task}, {args.seconds:.0f} s each "
          f"(timing window: the last 3000 ticks)")
    print(f"{'GVFs':>6} {'ticks':>6} {'period mean':>12} {'late p99':>9} {'late max':>9} {'skipped':>8} "
          f"{'step mean':>10} {'step p99':>9}")
    for n in (2, args.gvfs):
        r = run(n, args.seconds, args.task)
        print(f"{n:>6} {r['ticks']:>6.0f} {r['period_mean_ms']:>10.2f}ms {r['lateness_p99_ms']:>7.2f}ms "
              f"{r['lateness_max_ms']:>7.2f}ms {r['overruns']:>8.0f} {r['step_mean_ms']:>8.2f}ms "
              f"{r['step_p99_ms']:>7.2f}ms", flush=True)


if __name__ == "__main__":
    main()
