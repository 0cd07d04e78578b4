"""A short version of ``benchmarks/load_test.py``: 50 clients for 10 s against a real
``python -m app serve`` on loopback: no 5xx, nothing refused, the loop on time."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from tests.security.conftest import MIN_IDLE_CORES, idle_cores

REPO = Path(__file__).resolve().parents[2]


def _load_test_module():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("dpcc_load_test", REPO / "benchmarks" / "load_test.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
@pytest.mark.exclusive  # its timing assertions measure the machine: no other test beside it (tests/conftest.py)
def test_fifty_clients_for_ten_seconds(tmp_path: Path) -> None:
    idle = idle_cores()
    res = _load_test_module().run_load(duration_s=10.0, clients=50, record_dir=tmp_path / "rec")
    lp, lat = res["loop"], res["latency_ms"]
    print(f"\nload: {res['requests']} requests ({res['requests_per_s']:.0f}/s), errors {res['errors']}, "
          f"latency p50 {lat['p50']:.1f} ms p99 {lat['p99']:.1f} ms; loop: {lp['ticks']} ticks, period mean "
          f"{lp['period_mean_ms']:.2f} ms, lateness p99 {lp['lateness_p99_ms']:.2f} ms, overruns {lp['overruns']}")
    assert res["http_5xx"] == 0, res["first_errors"]
    assert res["errors"] == 0, res["first_errors"]  # no 4xx either: every request was a valid one
    assert res["ws"]["sent"] > 0 and res["ws"]["received"] > 0 and res["ws"]["closed_early"] == 0
    assert res["server"]["recording_dropped"] == 0
    assert res["serve_exit_code"] == 0
    if idle < MIN_IDLE_CORES:
        pytest.skip(f"timing not asserted: only {idle:.2f} CPU cores were idle before the test (other work "
                    f"running); measured overruns {lp['overruns']} of {lp['ticks']} ticks")
    assert res["requests"] >= 1000
    assert lp["ticks"] >= 250
    assert lp["overruns"] < 0.02 * lp["ticks"], lp
    assert abs(lp["period_mean_ms"] - 1000 / 30) < 0.05 * 1000 / 30, lp
