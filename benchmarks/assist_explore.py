"""Screen assistance variants on a layout with a short protocol (exploration, not the report).

    python benchmarks/assist_explore.py --task maze --seeds 0,1 --train 12 --assisted 12 \\
        'conf=confidence' 'conf_g2=confidence:gain=2' 'ms40=multiscale:h_max_steps=40'

Each variant is ``LABEL=STRATEGY[:NAME=VALUE,...]``. Per seed, one training phase and every
variant from a copy of it (:func:`app.experiment.compare.compare_seed`); prints the mean
over seeds of toggles, time and contacts per circuit and the change against TPC.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout's app, not an installed one

from app.experiment.compare import compare_seed  # noqa: E402


def parse_variant(text: str) -> tuple[str, str, dict[str, float]]:
    label, _, rest = text.partition("=")
    name, _, params = rest.partition(":")
    p = {}
    for item in filter(None, params.split(",")):
        k, _, v = item.partition("=")
        p[k] = float(v)
    return label, name, p


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="maze")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--train", type=int, default=12)
    ap.add_argument("--assisted", type=int, default=12)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("variants", nargs="+")
    a = ap.parse_args()
    vs = [parse_variant(v) for v in a.variants]
    labels = [v[0] for v in vs]
    assists = [(v[1], v[2]) for v in vs]
    seeds = [int(s) for s in a.seeds.split(",")]
    with ProcessPoolExecutor(min(a.workers, len(seeds))) as ex:
        res = list(ex.map(compare_seed, [a.task] * len(seeds), seeds, [assists] * len(seeds),
                          [a.train] * len(seeds), [a.assisted] * len(seeds), [labels] * len(seeds)))
    m = lambda xs: statistics.fmean(xs)  # noqa: E731
    tpc = {k: m([r["tpc"][k] for r in res]) for k in ("toggles", "time_s", "contacts")}
    print(f"{a.task} seeds {seeds} {a.train}+{a.assisted}: TPC toggles {tpc['toggles']:.2f} time {tpc['time_s']:.1f} "
          f"contacts {tpc['contacts']:.2f}")
    for lab in labels:
        tg = m([r["assists"][lab]["toggles"] / r["tpc"]["toggles"] - 1 for r in res])
        tm = m([r["assists"][lab]["time_s"] / r["tpc"]["time_s"] - 1 for r in res])
        ct = m([r["assists"][lab]["contacts"] for r in res])
        ok = all(r["completed"][lab] for r in res)
        print(f"  {lab:<24} toggles {tg:+7.1%}  time {tm:+7.1%}  contacts {ct:5.2f}{'' if ok else '  INCOMPLETE'}")


if __name__ == "__main__":
    main()
