"""The tiny 2 x 2 x 2-seed sweep on the local pool: the results table, summary, plots, resume."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from sweep_support import TINY, read_rows, run_cli, without_timing

from app.cli import main

SETTING_COLUMNS = ["k", "gamma"]
FIGURE_COLUMNS = [f"{ph}_{m}_{s}" for ph in ("tpc", "dpcc")
                  for m, stats in (("toggles", ("mean", "std", "min")), ("time_s", ("mean", "std", "min")),
                                   ("contacts", ("mean",))) for s in stats]


def test_results_have_one_row_per_cell_and_seed_with_the_named_columns(local_sweep: tuple[Path, str]) -> None:
    out, _ = local_sweep
    rows = read_rows(out / "results.csv")
    assert len(rows) == 8
    cols = list(rows[0])
    assert cols[:4] == [*SETTING_COLUMNS, "task", "seed"]
    assert set(FIGURE_COLUMNS) <= set(cols)
    assert {"tpc_circuits", "dpcc_circuits", "toggles_change_rel", "time_s_change_rel", "contacts_change",
            "nrmse_end_of_training", "completed", "steps"} <= set(cols)
    assert sorted((r["k"], r["gamma"], r["seed"]) for r in rows) == sorted(
        (k, g, s) for k in ("0.05", "0.1") for g in ("0.9", "0.95") for s in ("0", "1"))
    assert {r["task"] for r in rows} == {"maze"}
    for r in rows:
        assert r["tpc_circuits"] == r["dpcc_circuits"] == "1"
        rel = float(r["dpcc_toggles_mean"]) / float(r["tpc_toggles_mean"]) - 1
        assert float(r["toggles_change_rel"]) == pytest.approx(rel)


def test_parquet_holds_the_same_table_with_numeric_types(local_sweep: tuple[Path, str]) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    out, _ = local_sweep
    table = pq.read_table(out / "results.parquet")
    csv_rows = read_rows(out / "results.csv")
    assert table.column_names == list(csv_rows[0])
    assert str(table.schema.field("k").type) == "double" and str(table.schema.field("seed").type) == "int64"
    assert str(table.schema.field("completed").type) == "bool"
    pl = table.to_pylist()
    assert [r["dpcc_toggles_mean"] for r in pl] == [float(r["dpcc_toggles_mean"]) for r in csv_rows]


def test_summary_per_combination_matches_the_rows(local_sweep: tuple[Path, str]) -> None:
    out, stdout = local_sweep
    doc = json.loads(stdout)
    assert stdout == (out / "summary.json").read_text()
    assert doc["grid"] == {"k": [0.05, 0.1], "gamma": [0.9, 0.95]} and doc["cells"] == 8 and doc["ran"] == 8
    assert len(doc["combinations"]) == 4
    rows = read_rows(out / "results.csv")
    for g in doc["combinations"]:
        mine = [float(r["dpcc_toggles_mean"]) for r in rows
                if float(r["k"]) == g["settings"]["k"] and float(r["gamma"]) == g["settings"]["gamma"]]
        st = g["figures"]["dpcc_toggles_mean"]
        assert st["n"] == 2 and st["mean"] == pytest.approx(sum(mine) / 2)
        sd = abs(mine[0] - mine[1]) / math.sqrt(2)
        assert st["std"] == pytest.approx(sd)
        assert st["ci95_high"] - st["mean"] == pytest.approx(12.706 * sd / math.sqrt(2))
    long = read_rows(out / "summary.csv")
    assert len(long) == 4 * len(doc["combinations"][0]["figures"])
    assert list(long[0]) == ["task", "k", "gamma", "figure", "n", "mean", "std", "ci95_low", "ci95_high"]


def test_two_numeric_axes_give_a_heatmap(local_sweep: tuple[Path, str]) -> None:
    out, _ = local_sweep
    png = out / "heatmap_maze.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_a_cell_is_exactly_the_experiment_command_with_that_seed(local_sweep: tuple[Path, str],
                                                               tmp_path: Path) -> None:
    out, _ = local_sweep
    code, _, _ = run_cli(["experiment", "--task", "maze", "--train-circuits", "1", "--dpcc-circuits", "1",
                          "--seed", "1", "--k", "0.1", "--gamma", "0.9", "--out", str(tmp_path), "--no-figures"])
    assert code == 0
    expected = json.loads((tmp_path / "summary.json").read_text())
    cells = [json.loads(p.read_text()) for p in (out / "cells").glob("*.json")]
    (cell,) = [c for c in cells if c["settings"] == {"k": 0.1, "gamma": 0.9} and c["config"]["seed"] == 1]
    got = cell["summary"]
    assert {k: v for k, v in got.items() if k != "wall_time_s"} == \
        {k: v for k, v in expected.items() if k != "wall_time_s"}


def test_a_rerun_skips_every_finished_cell_and_rewrites_the_same_table(local_sweep: tuple[Path, str]) -> None:
    out, _ = local_sweep
    before = read_rows(out / "results.csv")
    code, stdout, _ = run_cli(["sweep", *TINY, "--out", str(out), "--workers", "2", "--json", "--no-figures"])
    assert code == 0
    doc = json.loads(stdout)
    assert (doc["ran"], doc["skipped"]) == (0, 8)
    assert read_rows(out / "results.csv") == before


def test_a_wider_grid_in_the_same_folder_runs_only_the_new_cells(local_sweep: tuple[Path, str],
                                                                  tmp_path: Path) -> None:
    out = tmp_path / "copy"
    import shutil

    shutil.copytree(local_sweep[0] / "cells", out / "cells")
    argv = [*TINY[:-6], "--seeds", "3", *TINY[-4:]]  # seeds 0, 1 stored, seed 2 new
    code, stdout, _ = run_cli(["sweep", *argv, "--out", str(out), "--workers", "2", "--json", "--no-figures"])
    assert code == 0
    doc = json.loads(stdout)
    assert (doc["cells"], doc["ran"], doc["skipped"]) == (12, 4, 8)


def test_a_run_stopped_by_the_time_limit_is_data_not_a_failure(tmp_path: Path) -> None:
    code = main(["sweep", "--task", "maze", "--grid", "max_circuit_s=-1,240", "--seeds", "1",
                 "--train-circuits", "1", "--dpcc-circuits", "0", "--out", str(tmp_path), "--workers", "1",
                 "--no-figures", "--json"])
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert code == 0 and doc["ran"] == 2
    rows = read_rows(tmp_path / "results.csv")
    assert [r["completed"] for r in rows] == ["False", "True"]
    assert without_timing(rows)[1]["tpc_circuits"] == "1"
