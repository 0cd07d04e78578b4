"""The results row of a cell, the spread over seeds and the t quantiles behind the 95% interval."""

from __future__ import annotations

import math
from typing import Any

import pytest

from app.experiment.runner import ExperimentConfig
from app.sweep._grid import expand_cells, parse_grid
from app.sweep._results import FIGURES, result_row, rows_of, summarize_rows, t975


def _doc(tpc_toggles: float, dpcc_toggles: float, tpc_contacts: float = 0.0) -> dict[str, Any]:
    def ph(tog: float, con: float) -> dict[str, Any]:
        return {"circuits": 3, "toggles": {"mean": tog, "std": 1.0, "min": 2},
                "time_s": {"mean": 30.0, "std": 2.0, "min": 25.0}, "contacts": {"mean": con}}

    return {"key": "abc", "cell_time_s": 1.5, "summary": {
        "task": "maze", "seed": 0, "steps": 900, "completed": True,
        "phases": {"tpc": ph(tpc_toggles, tpc_contacts), "dpcc": ph(dpcc_toggles, 2.0)},
        "prediction_nrmse": {"end_of_training": {"circuit": 2, "shoulder": 0.04, "elbow": 0.06},
                             "last_circuit": None},
        "wall_time_s": 1.2}}


def test_t_quantiles_match_the_tables() -> None:
    assert t975(1) == 12.706 and t975(2) == 4.303 and t975(30) == 2.042
    assert 2.021 > t975(50) > 2.000  # interpolated between the table's 40 and 60
    assert 1.980 > t975(1000) > 1.96


def test_a_row_flattens_the_summary_and_adds_the_change_against_tpc() -> None:
    cell = expand_cells(["maze"], parse_grid(["k=0.2"]), [0], ExperimentConfig())[0]
    row = result_row(cell, _doc(20.0, 15.0))
    assert list(row)[:4] == ["k", "task", "seed", "steps"] and row["k"] == 0.2
    assert row["tpc_toggles_mean"] == 20.0 and row["dpcc_toggles_min"] == 2 and row["tpc_time_s_std"] == 2.0
    assert row["toggles_change"] == -5.0 and row["toggles_change_rel"] == pytest.approx(-0.25)
    assert row["contacts_change"] == 2.0 and row["contacts_change_rel"] is None  # TPC had none
    assert row["nrmse_end_of_training"] == pytest.approx(0.05)
    assert row["nrmse_end_of_training_elbow"] == 0.06 and row["nrmse_last_circuit"] is None
    assert row["cell"] == "abc" and row["cell_time_s"] == 1.5


def test_the_summary_spreads_each_figure_over_seeds() -> None:
    cells = expand_cells(["maze"], parse_grid(["k=0.2"]), [0, 1, 2], ExperimentConfig())
    docs = [_doc(20.0, d) for d in (14.0, 15.0, 19.0)]
    rows = rows_of(cells, docs)
    (g,) = summarize_rows(rows, ["k"])
    assert g["settings"] == {"k": 0.2} and g["seeds"] == [0, 1, 2] and g["incomplete"] == 0
    assert set(g["figures"]) == set(FIGURES)
    st = g["figures"]["dpcc_toggles_mean"]
    sd = math.sqrt(((14 - 16) ** 2 + (15 - 16) ** 2 + (19 - 16) ** 2) / 2)
    assert (st["n"], st["mean"], st["std"]) == (3, 16.0, pytest.approx(sd))
    assert st["ci95_low"] == pytest.approx(16.0 - 4.303 * sd / math.sqrt(3))


def test_one_seed_has_a_mean_but_no_interval() -> None:
    cells = expand_cells(["maze"], {}, [0], ExperimentConfig())
    (g,) = summarize_rows(rows_of(cells, [_doc(20.0, 10.0)]), [])
    st = g["figures"]["toggles_change_rel"]
    assert st["n"] == 1 and st["mean"] == pytest.approx(-0.5) and st["std"] is None and st["ci95_high"] is None


def test_unfinished_cells_have_no_row() -> None:
    cells = expand_cells(["maze"], parse_grid(["k=0.1,0.2"]), [0], ExperimentConfig())
    rows = rows_of(cells, [None, _doc(20.0, 10.0)])
    assert [r["k"] for r in rows] == [0.2]
