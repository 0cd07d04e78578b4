"""``python -m app.inputs.emg``: calibrate EMG from a live LSL stream (rest, then each site)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from app.inputs.emg.calibration import calibrate
from app.inputs.emg.sources import LslEmgSource, record


def _calibrate_cli(argv: Sequence[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m app.inputs.emg",
                                description="Calibrate EMG thresholds (Smin/Smax) from an LSL stream.")
    p.add_argument("--stream", default=None, help="LSL stream name (default: the first of type EMG)")
    p.add_argument("--rest", type=float, default=5.0, help="seconds of rest to record")
    p.add_argument("--contraction", type=float, default=5.0, help="seconds per site of maximum contraction")
    p.add_argument("--sites", type=int, default=3, help="how many sites to contract in turn")
    p.add_argument("--out", default="emg_calibration.json")
    a = p.parse_args(argv)
    src = LslEmgSource(name=a.stream)
    try:
        input(f"Stream {src.name!r}: {src.n_channels} channels at {src.sample_rate_hz:g} Hz. "
              f"Relax completely, then press Enter ({a.rest:g} s)...")
        rest = record(src, a.rest)
        parts = []
        for site in range(a.sites):
            input(f"Contract site {site} as hard as you can, then press Enter ({a.contraction:g} s)...")
            parts.append(record(src, a.contraction))
        cal = calibrate(rest, np.concatenate(parts))
    finally:
        src.close()
    cal.save(a.out)
    print(f"saved {a.out}: s_min {cal.s_min}, s_max {cal.s_max}")
    return 0


if __name__ == "__main__":
    raise SystemExit(_calibrate_cli())
