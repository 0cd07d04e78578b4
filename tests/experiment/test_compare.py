"""``python -m app compare`` end to end, the experiment's ``--assist`` options, and refusals."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.experiment.compare import branch_run, circuit_measures, ideal_path_rad
from app.experiment.runner import ExperimentConfig, build_run, run_circuits, run_experiment, summarize
from app.tasks import load_task


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def compared(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("cmp")
    code, stdout, _ = _run(["compare", "--task", "waypoints", "--assists", "none,paper,recommended", "--seeds", "2",
                            "--train-circuits", "2", "--assisted-circuits", "1", "--workers", "2",
                            "--out", str(out), "--json"])
    assert code == 0
    return out, json.loads(stdout)


def test_compare_writes_table_chart_and_json(compared: tuple[Path, dict]) -> None:
    out, doc = compared
    assert json.loads((out / "compare.json").read_text()) == doc
    assert (out / "compare.png").stat().st_size > 10_000
    rows = (out / "compare.csv").read_text().splitlines()
    assert rows[0] == "assist,metric,mean,std,ci95_lo,ci95_hi,n"
    assert len(rows) == 1 + 4 * 5  # tpc + 3 assistances, 5 measures each
    assert doc["seeds"] == [0, 1] and doc["protocol"] == {"train_circuits": 2, "assisted_circuits": 1}
    assert list(doc["rows"]) == ["tpc", "none", "paper", "recommended"]
    assert doc["assists"]["recommended"]["name"] == "recommended"
    for row in doc["rows"].values():
        for m in doc["metrics"]:
            s = row[m]
            assert s["n"] == 2 and s["ci95"][0] <= s["mean"] <= s["ci95"][1]
    for r in doc["per_seed"]:
        assert r["tpc"]["circuits"] == 2 and all(a["circuits"] == 1 for a in r["assists"].values())
        assert all(r["completed"].values())
        # A real path is never shorter than the ideal one.
        assert all(a["path_ratio"] >= 1.0 for a in r["assists"].values()) and r["tpc"]["path_ratio"] >= 1.0
        assert all(0.0 <= a["toggle_share"] < 1.0 for a in r["assists"].values())


def test_compare_training_is_the_experiments_training(compared: tuple[Path, dict]) -> None:
    _, doc = compared
    s = summarize(run_experiment(ExperimentConfig(task="waypoints", train_circuits=2, dpcc_circuits=1, seed=1)))
    assert doc["per_seed"][1]["tpc"]["toggles"] == s["phases"]["tpc"]["toggles"]["mean"]
    assert doc["per_seed"][1]["tpc"]["time_s"] == pytest.approx(s["phases"]["tpc"]["time_s"]["mean"])


def test_branches_are_independent_and_identical() -> None:
    cfg = ExperimentConfig(task="maze", train_circuits=1, dpcc_circuits=1, seed=2)
    run = build_run(cfg, learn_assist=True)
    assert run_circuits(run, 1)
    a, b = branch_run(run), branch_run(run)
    for br in (a, b):
        assert run_circuits(br, 2)
    assert len(a.records) == len(b.records)
    assert all(np.array_equal(x.command_rad_s, y.command_rad_s) for x, y in zip(a.records, b.records, strict=True))
    assert len(run.task.circuits) == 1  # the trained state itself did not move on
    m = circuit_measures(a, "dpcc")
    assert m["circuits"] == 1 and m["toggles"] == a.task.circuits[-1].toggles


def test_ideal_paths() -> None:
    maze = load_task("maze")
    assert ideal_path_rad(maze) == pytest.approx(2 * maze.centerline.length)
    wp = load_task("waypoints")
    # 1 -> 2 -> 3 -> 2 -> 1 of the paper's circuit.
    d12 = float(np.hypot(0.25, 0.20))
    assert ideal_path_rad(wp) == pytest.approx(2 * d12 + 2 * 0.20)


def test_experiment_names_its_assistance_and_keeps_the_phase_names(tmp_path: Path) -> None:
    code, stdout, _ = _run(["experiment", "--task", "waypoints", "--train-circuits", "1", "--dpcc-circuits", "1",
                            "--assist", "none", "--out", str(tmp_path), "--json", "--no-figures"])
    assert code == 0
    doc = json.loads(stdout)
    assert doc["assist"] == {"name": "none", "strategy": "none", "params": {}}
    assert set(doc["phases"]) == {"tpc", "dpcc"} and doc["phases"]["dpcc"]["circuits"] == 1
    code, stdout, _ = _run(["experiment", "--task", "waypoints", "--train-circuits", "1", "--dpcc-circuits", "1",
                            "--assist", "confidence", "--assist-param", "gain=2", "--out", str(tmp_path), "--json",
                            "--no-figures"])
    assert code == 0
    doc = json.loads(stdout)
    assert doc["assist"]["name"] == "confidence" and doc["assist"]["params"]["gain"] == 2.0


def test_list_assists_prints_one_line_per_strategy() -> None:
    code, stdout, _ = _run(["experiment", "--list-assists"])
    assert code == 0
    heads = [ln.split()[0] for ln in stdout.splitlines() if not ln.startswith(" ")]
    assert heads == ["none", "paper", "confidence", "multiscale", "blend", "follow", "arbitrate", "settle",
                     "recommended"]


@pytest.mark.parametrize("argv,message", [
    (["experiment", "--assist", "nope"], "unknown assist 'nope'"),
    (["experiment", "--assist", "confidence", "--assist-param", "gain=99"], r"gain must be in \[0, 4\]"),
    (["experiment", "--assist", "confidence", "--assist-param", "gain"], "NAME=VALUE"),
    (["experiment", "--assist", "confidence", "--assist-param", "gain=fast"], "not a number"),
    (["experiment", "--assist", "paper", "--assist-param", "gain=1"], "has no parameter"),
    (["compare", "--assists", "paper,nope"], "unknown assist 'nope'"),
    (["compare", "--assists", "paper,paper"], "listed twice"),
    (["compare", "--assists", "paper", "--assist-param", "confidence:gain=1"], "not compared"),
    (["compare", "--assists", "confidence", "--assist-param", "confidence:threshold=1"], "threshold must be in"),
    (["compare", "--seeds", "x"], "--seeds"),
    (["compare", "--task", "nowhere"], "unknown task"),
])
def test_bad_names_and_values_are_refused_with_a_clear_message(argv: list[str], message: str, tmp_path: Path) -> None:
    code, stdout, stderr = _run(argv + ["--out", str(tmp_path / "x")])
    assert code == 2 and stdout == ""
    assert stderr.startswith("error: ") and __import__("re").search(message, stderr)
    assert not (tmp_path / "x").exists()  # nothing written
