"""Record a paper-size live session headless, then time ``write_report`` on it.

The live :class:`~app.live.loop.ControlLoop` (the one ``serve`` runs, with its recorder)
on a simulated clock, driven by the simulated user: ``--train`` TPC circuits, then DPCC
(the loop's automatic switch), with k changed once through the settings path (as the API
or the dashboard would) after ``--change-k-at`` circuits. Then the report is written and
its time printed (median of ``--repeat`` runs)::

    python benchmarks/report_session.py --task maze --train 30 --dpcc 53
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.core.clock import SimClock  # noqa: E402
from app.experiment.report import write_report  # noqa: E402
from app.live.loop import ControlLoop, LoopConfig  # noqa: E402
from app.live.settings import apply_settings  # noqa: E402


def record(folder: Path, task: str, train: int, dpcc: int, change_k_at: int | None, k_new: float,
           seed: int = 0) -> Path:
    """Record one session under ``folder``; the session folder."""
    clock = SimClock()
    loop = ControlLoop(LoopConfig(task=task, record_dir=folder, auto_dpcc_after=train, seed=seed),
                       clock=clock, sleep=clock.advance)
    dt = 1.0 / loop.session.control.rate_hz
    changed = False
    try:
        while len(loop.session.task.circuits) < train + dpcc:
            loop.tick()
            clock.advance(dt)
            if change_k_at is not None and not changed and len(loop.session.task.circuits) >= change_k_at:
                apply_settings(loop, {"k": k_new})
                changed = True
            if clock.now() > 240.0 * (train + dpcc + 1):
                raise RuntimeError("the simulated user did not finish the circuits")
        assert loop.recorder is not None
        out = loop.recorder.folder
    finally:
        loop.stop(checkpoint=False)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="maze")
    ap.add_argument("--train", type=int, default=30)
    ap.add_argument("--dpcc", type=int, default=53)
    ap.add_argument("--change-k-at", type=int, default=56)
    ap.add_argument("--k-new", type=float, default=0.05)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--keep", type=Path, default=None, help="record here (kept) instead of a temporary folder")
    ap.add_argument("--session", type=Path, default=None, help="time the report of this recorded session instead")
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory()
    base = args.keep or Path(tmp.name)
    t0 = time.perf_counter()
    session = args.session or record(base, args.task, args.train, args.dpcc, args.change_k_at, args.k_new)
    rec_s = time.perf_counter() - t0
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        index = write_report(session)
        times.append(time.perf_counter() - t0)
    size_mb = (session / "session.mcap").stat().st_size / 1e6
    if args.session is None:
        print(f"recorded {session.name}: {args.train}+{args.dpcc} circuits of {args.task} in {rec_s:.1f} s "
              f"(session.mcap {size_mb:.1f} MB)")
    print(f"write_report: median {statistics.median(times):.2f} s over {len(times)} runs "
          f"({', '.join(f'{t:.2f}' for t in times)}); {index}")


if __name__ == "__main__":
    main()
