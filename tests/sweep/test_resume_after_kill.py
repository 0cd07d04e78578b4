"""A sweep killed mid-way (SIGKILL to its whole process group) resumes: the stored cells are
skipped, the rest run, and the table is the one an uninterrupted sweep gives."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from sweep_support import read_rows, run_cli, without_timing
from tests.waiting import wait_until

ROOT = Path(__file__).resolve().parents[2]
ARGV = ["sweep", "--task", "maze", "--grid", "k=0.05,0.1", "--seeds", "2", "--train-circuits", "1",
        "--dpcc-circuits", "1", "--workers", "1"]


def stored_cells(out: Path) -> list[Path]:
    """The finished cells' files. (pathlib's glob also matches the hidden ``.tmp-*.json`` a
    cell is written to before its atomic rename: killed then, it is not a stored cell.)"""
    return [p for p in (out / "cells").glob("*.json") if not p.name.startswith(".")]


@pytest.mark.slow  # a sweep process killed mid-run: seconds (sorted early, tests/conftest.py)
def test_resume_after_a_kill(tmp_path: Path) -> None:
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "app", *ARGV, "--out", str(out), "--no-figures"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        def stored() -> bool:  # the sweep process and its pool run on the real clock
            assert proc.poll() is None, "the sweep ended before a cell was stored"
            return bool(stored_cells(out))

        wait_until(stored, 240.0, "no cell stored", every_s=0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its pool, as a crash or an OOM kill would
        proc.wait()
    stored = len(stored_cells(out))
    assert 1 <= stored < 4
    assert not (out / "results.csv").exists()

    code, stdout, _ = run_cli([*ARGV, "--out", str(out), "--json"])
    assert code == 0
    doc = json.loads(stdout)
    assert (doc["skipped"], doc["ran"], doc["cells"]) == (stored, 4 - stored, 4)
    assert len(stored_cells(out)) == 4
    assert not list((out / "cells").glob(".tmp-*"))
    assert (out / "bars.png").exists()  # one axis: bars with intervals

    fresh = tmp_path / "fresh"
    code, _, _ = run_cli([*ARGV, "--out", str(fresh), "--no-figures"])
    assert code == 0
    assert without_timing(read_rows(out / "results.csv")) == without_timing(read_rows(fresh / "results.csv"))
