"""The same tiny sweep on a local Ray instance (started once for this module, 2 CPUs): the same table."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from sweep_support import TINY, read_rows, run_cli, without_timing

ray = pytest.importorskip("ray")


@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    from app.sweep._engines import start_local_ray

    saved = os.environ.get("PYTHONPATH")
    start_local_ray(2)  # puts this checkout on the workers' PYTHONPATH
    try:
        yield
    finally:
        ray.shutdown()
        if saved is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = saved


def test_ray_gives_the_same_results_as_the_local_pool(local_ray: None, local_sweep: tuple[Path, str],
                                                     tmp_path: Path) -> None:
    code, stdout, _ = run_cli(["sweep", *TINY, "--out", str(tmp_path), "--engine", "ray", "--json"])
    assert code == 0
    doc = json.loads(stdout)
    assert doc["engine"] == "ray" and doc["workers"] == 2 and doc["ran"] == 8
    assert without_timing(read_rows(tmp_path / "results.csv")) == \
        without_timing(read_rows(local_sweep[0] / "results.csv"))
    assert (tmp_path / "heatmap_maze.png").exists()
    assert ray.is_initialized()  # an instance the sweep did not start is left running


def test_a_ray_sweep_resumes_from_the_cells_of_a_local_one(local_ray: None, local_sweep: tuple[Path, str],
                                                          tmp_path: Path) -> None:
    import shutil

    shutil.copytree(local_sweep[0] / "cells", tmp_path / "cells")
    code, stdout, _ = run_cli(["sweep", *TINY, "--out", str(tmp_path), "--engine", "ray", "--json",
                               "--no-figures"])
    assert code == 0 and (json.loads(stdout)["ran"], json.loads(stdout)["skipped"]) == (0, 8)


def test_a_sweep_joins_a_running_cluster_with_address(local_ray: None, local_sweep: tuple[Path, str],
                                                       tmp_path: Path) -> None:
    """Another process joins this module's Ray instance by its address, as a driver joins a cluster."""
    address = ray.get_runtime_context().gcs_address
    argv = ["sweep", "--task", "maze", "--grid", "k=0.05,0.1", "--grid", "gamma=0.95", "--seeds", "1",
            "--train-circuits", "1", "--dpcc-circuits", "1", "--out", str(tmp_path), "--engine", "ray",
            "--address", address, "--json", "--no-figures"]
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-m", "app", *argv], cwd=root, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert (doc["engine"], doc["ran"], doc["workers"]) == ("ray", 2, 2)
    mine = without_timing(read_rows(tmp_path / "results.csv"))
    local = [r for r in without_timing(read_rows(local_sweep[0] / "results.csv"))
             if r["gamma"] == "0.95" and r["seed"] == "0"]
    assert mine == local
