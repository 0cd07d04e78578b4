"""The live system under its intended use: dashboard open in a browser, API polled.

    python benchmarks/live_soak.py [--duration 300] [--poll-hz 20] [--gvfs N] [--json out.json]

Starts ``python -m app serve`` (simulated arm, simulated user on the waypoint task)
on free loopback ports, measures the time from launching ``serve`` to the first
rendered frame of the arm in headless Chromium (Debian's ``chromium`` through
Playwright), keeps that dashboard open while a client polls ``GET /api/state`` at
``--poll-hz`` for ``--duration`` seconds, and samples the serve process every 10 s:
RSS, CPU time and the loop's own timing from ``/api/metrics``. Prints the loop's
mean period and p99 lateness over the run, overruns, RSS first/last/max, the serve
process's CPU use, and the poller's request latency. Bounded and self-stopping.
``--gvfs 6000`` serves with a Horde of that many GVFs learning every tick
(``benchmarks/bench_horde_loop.py --serve-gvfs``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _proc_stats(pid: int) -> tuple[float, float]:
    """(RSS in MB, CPU seconds user+system) of a process."""
    with open(f"/proc/{pid}/statm") as f:
        rss_pages = int(f.read().split()[1])
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    tick = os.sysconf("SC_CLK_TCK")
    return rss_pages * os.sysconf("SC_PAGE_SIZE") / 2**20, (int(fields[11]) + int(fields[12])) / tick


def _rendered(png: bytes) -> bool:
    """True once the 3-D view shows the arm: the centre region is not one flat colour."""
    import io

    from PIL import Image

    im = Image.open(io.BytesIO(png)).convert("L")
    w, h = im.size
    crop = im.crop((int(w * 0.35), int(h * 0.3), int(w * 0.75), int(h * 0.8)))
    lo, hi = crop.getextrema()
    return hi - lo > 40


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--poll-hz", type=float, default=20.0)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--gvfs", type=int, default=2, help="GVFs learned every tick (2: the session's own)")
    args = ap.parse_args()
    if shutil.which("chromium") is None:
        sys.exit("needs Debian's chromium (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    api, viser = _free_port(), _free_port()
    tmp = Path(tempfile.mkdtemp(prefix="soak-"))
    t_launch = time.monotonic()
    serve = [sys.executable, "-m", "app", "serve"]
    if args.gvfs > 2:
        serve = [sys.executable, str(Path(__file__).with_name("bench_horde_loop.py")), "--serve-gvfs",
                 str(args.gvfs), "--"]
    opts = ["--api-port", str(api), "--viser-port", str(viser), "--record-dir", str(tmp / "rec")]
    # (the benchmark's Horde wrapper has no checkpoint form)
    opts += ["--checkpoint", str(tmp / "ck.npz") if args.gvfs <= 2 else "none"]
    proc = subprocess.Popen(serve + opts, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{api}"
    result: dict[str, Any] = {}
    try:
        with httpx.Client(base_url=base, timeout=5.0) as http:
            while True:
                try:
                    if http.get("/api/health").status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if time.monotonic() - t_launch > 60:
                    raise SystemExit("serve did not answer within 60 s")
                time.sleep(0.05)
            t_api = time.monotonic() - t_launch
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=shutil.which("chromium"), headless=True,
                                             args=CHROMIUM_ARGS)
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                page.goto(f"http://127.0.0.1:{viser}/")
                while not _rendered(page.screenshot()):
                    if time.monotonic() - t_launch > 120:
                        raise SystemExit("no rendered frame within 120 s")
                    time.sleep(0.25)
                t_frame = time.monotonic() - t_launch
                print(f"serve -> API answering {t_api:.2f} s; serve -> first rendered frame {t_frame:.2f} s", flush=True)

                m0 = http.get("/api/metrics").json()["timing"]
                rss0, cpu0 = _proc_stats(proc.pid)
                t0 = time.monotonic()
                samples, lat = [], []
                next_poll, next_sample = t0, t0
                period = 1.0 / args.poll_hz
                while (now := time.monotonic()) - t0 < args.duration:
                    if now >= next_poll:
                        a = time.perf_counter()
                        http.get("/api/state")
                        lat.append(time.perf_counter() - a)
                        next_poll += period
                    if now >= next_sample:
                        rss, cpu = _proc_stats(proc.pid)
                        tm = http.get("/api/metrics").json()["timing"]
                        samples.append({"t_s": now - t0, "rss_mb": rss, "cpu_s": cpu, **tm})
                        next_sample += 10.0
                    page.wait_for_timeout(max(1.0, 1000 * (min(next_poll, next_sample) - time.monotonic())))
                m1 = http.get("/api/metrics").json()["timing"]
                rss1, cpu1 = _proc_stats(proc.pid)
                elapsed = time.monotonic() - t0
                browser.close()
        ticks = m1["ticks"] - m0["ticks"]
        result = {
            "duration_s": elapsed, "serve_to_api_s": t_api, "serve_to_first_frame_s": t_frame,
            "ticks": ticks, "mean_period_ms": elapsed / ticks * 1000 if ticks else None,
            "lateness_p99_ms_samples": [s["lateness_p99_ms"] for s in samples],
            "lateness_p99_ms_max": max(s["lateness_p99_ms"] for s in samples),
            "lateness_p99_ms_median": statistics.median(s["lateness_p99_ms"] for s in samples),
            "overruns": m1["overruns"] - m0["overruns"],
            "rss_mb_first": rss0, "rss_mb_last": rss1, "rss_mb_max": max(s["rss_mb"] for s in samples),
            "serve_cpu_percent_of_one_core": 100 * (cpu1 - cpu0) / elapsed,
            "poll_requests": len(lat), "poll_latency_p50_ms": 1000 * statistics.median(lat),
            "poll_latency_p99_ms": 1000 * sorted(lat)[int(0.99 * (len(lat) - 1))],
        }
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            result["exit_code"] = proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            result["exit_code"] = None
    for k, v in result.items():
        if not isinstance(v, list):
            print(f"{k}: {v:.3f}" if isinstance(v, float) else f"{k}: {v}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
