"""The experiment's user and arm options through the command line."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from app.cli import ARM_PROFILE_NAMES, main
from app.experiment.runner import ARM_PROFILES, ExperimentConfig


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse refusals
            code = int(e.code or 0)
    return code, out.getvalue(), err.getvalue()


def test_arm_profile_names_agree() -> None:
    assert sorted(ARM_PROFILE_NAMES) == sorted(ARM_PROFILES)
    assert ARM_PROFILES["ideal"].sensor_noise_rad == 0.0 and ARM_PROFILES["ideal"].latency_s == 0.0
    assert ARM_PROFILES["mx"].sensor_noise_rad == pytest.approx(0.0015)
    assert 0.03 <= ARM_PROFILES["mx"].latency_s <= 0.05
    with pytest.raises(ValueError, match="arm profile"):
        ExperimentConfig(arm_profile="robot")


@pytest.mark.parametrize("argv,match", [
    (["--user", "nobody"], "unknown user profile 'nobody'"),
    (["--user-param", "reaction_delay_s=2"], r"reaction_delay_s must be in \[0.05, 1.0\]"),
    (["--user-param", "speed"], "NAME=VALUE"),
    (["--user-param", "nonsense=1"], "unknown user parameter"),
    (["--users", "0"], "--users must be >= 1"),
])
def test_bad_user_options_exit_2_with_a_message(tmp_path: Path, argv: list[str], match: str) -> None:
    code, out, err = _run(["experiment", "--train-circuits", "1", "--dpcc-circuits", "0", "--out", str(tmp_path),
                           *argv])
    assert code == 2
    assert match.replace("\\", "") in err, err
    assert not (tmp_path / "summary.json").exists()


def test_profile_params_and_arm_profile_reach_the_summary(tmp_path: Path) -> None:
    code, out, _ = _run(["experiment", "--task", "waypoints", "--train-circuits", "1", "--dpcc-circuits", "0",
                         "--user", "expert", "--user-param", "hesitation_s=0.5", "--arm-profile", "mx",
                         "--seed", "4", "--out", str(tmp_path), "--json", "--no-figures"])
    assert code == 0
    doc = json.loads(out)
    assert doc["arm_profile"] == "mx"
    assert doc["user"]["profile"] == "expert"
    assert doc["user"]["params"]["hesitation_s"] == 0.5
    assert doc["user"]["params"]["reaction_delay_s"] == 0.17  # from the expert profile
    assert doc["user"]["params"]["seed"] == 4


def test_population_reports_mean_and_spread_over_users(tmp_path: Path) -> None:
    code, out, _ = _run(["experiment", "--task", "waypoints", "--train-circuits", "1", "--dpcc-circuits", "1",
                         "--users", "3", "--seed", "10", "--out", str(tmp_path), "--json"])
    assert code == 0
    pop = json.loads(out)
    assert pop == json.loads((tmp_path / "population.json").read_text())
    assert pop["users"] == 3 and pop["completed"] == 3
    assert [u["seed"] for u in pop["per_user"]] == [10, 11, 12]
    delays = {u["user"]["reaction_delay_s"] for u in pop["per_user"]}
    assert len(delays) == 3  # different people
    tpc = pop["phases"]["tpc"]
    means = [u["phases"]["tpc"]["time_s"]["mean"] for u in pop["per_user"]]
    assert tpc["time_s"]["mean"] == pytest.approx(sum(means) / 3)
    assert tpc["time_s"]["min"] == min(means) and tpc["time_s"]["sd"] > 0
    assert pop["dpcc_vs_tpc"]["toggles"]["users"] == 3
