"""Which settings a grid may name, how values are read, and what is refused before anything runs."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Literal

import pytest
from sweep_support import run_cli

from app.control.settings import ControlSettings
from app.experiment.runner import ExperimentConfig
from app.learning.settings import LearnerSettings
from app.sweep._grid import GridError, _settings_of, expand_cells, parse_grid, sweepable_settings


def test_sweepable_names_come_from_the_experiment_config() -> None:
    names = set(sweepable_settings())
    assert {"k", "gamma", "lambda", "alpha", "rate_hz", "train_circuits", "dpcc_circuits"} <= names
    assert "user.reaction_delay_s" in names  # a nested dataclass's fields, dotted
    assert not {"task", "seed", "user.seed", "lambda_", "user"} & names


@dataclass(frozen=True)
class _Inner:
    gain: float = 1.0
    seed: int = 0


@dataclass(frozen=True)
class _LaterConfig:
    """A config as it may grow: a profile name, a strategy, a switch, an optional number, a nested part."""

    task: str = "maze"
    seed: int = 0
    user: str = "default"
    assist: Literal["none", "paper"] = "paper"
    switching: bool = False
    horizon: int | None = None
    inner: _Inner = field(default_factory=_Inner)
    table: dict = field(default_factory=dict)  # type: ignore[type-arg]


def test_a_setting_added_to_a_config_later_is_sweepable_with_its_type() -> None:
    s = _settings_of(_LaterConfig, ())
    assert set(s) == {"user", "assist", "switching", "horizon", "inner.gain"}
    assert s["user"].parse("novice") == "novice" and not s["user"].numeric
    assert s["assist"].parse("paper") == "paper"
    with pytest.raises(ValueError, match="one of"):
        s["assist"].parse("magic")
    assert s["switching"].parse("true") is True and s["switching"].parse("0") is False
    assert s["horizon"].parse("none") is None and s["horizon"].parse("20") == 20 and s["horizon"].numeric
    assert s["inner.gain"].path == ("inner", "gain")


def test_parse_grid_reads_values_by_the_settings_type() -> None:
    g = parse_grid(["k=0.05, 0.1", "lambda=0.9", "train_circuits=2,4"])
    assert g == {"k": [0.05, 0.1], "lambda": [0.9], "train_circuits": [2, 4]}
    assert parse_grid(["k=none,0.1"]) == {"k": [None, 0.1]}  # None: the paper's gain


@pytest.mark.parametrize(("spec", "message"), [
    (["kk=1"], "unknown setting 'kk'"),
    (["seed=1,2"], "unknown setting 'seed'"),
    (["k="], "k: empty list"),
    (["k=0.1,,0.2"], "empty value"),
    (["k"], "expected NAME=V1,V2"),
    (["k=abc"], "expected a number"),
    (["train_circuits=1.5"], "expected an integer"),
    (["k=0.1,0.1"], "listed twice"),
    (["k=0.1", "k=0.2"], "given twice"),
])
def test_parse_grid_refuses(spec: list[str], message: str) -> None:
    with pytest.raises(GridError, match=message):
        parse_grid(spec)


@pytest.mark.parametrize(("spec", "own"), [
    ("k=0.1,5", lambda: ControlSettings(k=5.0)),
    ("gamma=0.9,1", lambda: LearnerSettings(gamma=(1.0,))),
    ("lambda=1.5", lambda: LearnerSettings(lambda_=1.5)),
    ("alpha=0", lambda: LearnerSettings(alpha=0.0)),
    ("rate_hz=0.5", lambda: ControlSettings(rate_hz=0.5)),
])
def test_a_value_the_setting_refuses_is_refused_with_the_settings_own_message(
        spec: str, own: Callable[[], object]) -> None:
    with pytest.raises(ValueError) as expected:
        own()
    with pytest.raises(GridError) as got:
        expand_cells(["maze"], parse_grid([spec]), [0], ExperimentConfig())
    assert str(expected.value) in str(got.value)
    assert spec.split("=")[0] in str(got.value)


def test_cells_cover_every_task_combination_and_seed_with_valid_configs() -> None:
    cells = expand_cells(["maze", "waypoints"], parse_grid(["k=0.05,0.1", "lambda=0.8,0.9,0.95"]), [0, 1],
                         ExperimentConfig(train_circuits=1, dpcc_circuits=1))
    assert len(cells) == 2 * 3 * 2 * 2
    assert len({(c.config.task, c.config.k, c.config.lambda_, c.config.seed) for c in cells}) == len(cells)
    c = cells[0]
    assert c.settings == (("k", 0.05), ("lambda", 0.8))
    assert (c.config.train_circuits, c.config.dpcc_circuits, c.config.gamma) == (1, 1, 0.95)


def test_nested_settings_rebuild_the_nested_config() -> None:
    cells = expand_cells(["maze"], parse_grid(["user.reaction_delay_s=0.15,0.25"]), [3], ExperimentConfig())
    assert [c.config.user.reaction_delay_s for c in cells] == [0.15, 0.25]
    assert all(c.config.user.noise_std == ExperimentConfig().user.noise_std for c in cells)


@pytest.mark.parametrize(("argv", "message"), [
    (["--task", "maze", "--grid", "nope=1"], "unknown setting 'nope'"),
    (["--task", "maze", "--grid", "k=0.1,2"], "k must be in (0, 1], got 2.0"),
    (["--task", "maze", "--grid", "gamma="], "empty list"),
    (["--task", "nowhere", "--grid", "k=0.1"], "unknown task 'nowhere'"),
    (["--task", "maze,maze"], "listed twice"),
    (["--task", "maze", "--grid", "train_circuits=1,2", "--train-circuits", "3"], "both on the grid"),
    (["--task", "maze", "--address", "127.0.0.1:6379"], "--address is for --engine ray"),
])
def test_cli_refuses_a_bad_grid_in_one_line_before_running(tmp_path: Path, argv: list[str], message: str) -> None:
    out = tmp_path / "sweep"
    code, stdout, stderr = run_cli(["sweep", *argv, "--seeds", "1", "--out", str(out)])
    assert code == 2
    assert stdout == ""
    assert stderr.count("\n") == 1 and stderr.startswith("error: ") and message in stderr
    assert not out.exists()  # nothing ran, nothing written
