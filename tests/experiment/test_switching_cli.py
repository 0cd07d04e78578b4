"""--switching on experiment and compare; the N-joint measures in the summary."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from app.cli import main
from app.experiment.compare import CompareConfig
from app.experiment.runner import ExperimentConfig


@pytest.mark.parametrize("command", [
    ["experiment", "--task", "pick_and_place", "--switching", "smart"],
    ["compare", "--task", "pick_and_place", "--switching", "smart"],
])
def test_a_bad_switching_name_is_one_clear_message_and_exit_2(command: list[str], tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*command, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: unknown switching 'smart'; choose one of ['adaptive', 'fixed']"]
    assert not (tmp_path / "out").exists()


def test_configs_refuse_a_bad_switching_name() -> None:
    with pytest.raises(ValueError, match="unknown switching 'cyclic'"):
        ExperimentConfig(task="pick_and_place", switching="cyclic")
    with pytest.raises(ValueError, match="unknown switching 'cyclic'"):
        CompareConfig(task="pick_and_place", switching="cyclic")


def test_a_hand_task_summary_has_switching_time_and_grasps(tmp_path: Path) -> None:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["experiment", "--task", "pick_and_place", "--train-circuits", "1", "--dpcc-circuits", "1",
                     "--switching", "adaptive", "--assist", "none", "--seed", "2", "--no-figures",
                     "--out", str(tmp_path), "--json"])
    assert code == 0
    doc = json.loads(buf.getvalue())
    assert doc["switching"] == "adaptive"
    for ph in ("tpc", "dpcc"):
        p = doc["phases"][ph]
        assert p["circuits"] == 1
        # one object picked up and put down per circuit; switching takes time but less than the circuit
        assert p["grasps"] == {"mean": 1.0, "total": 1}
        assert 0.0 < p["switch_time_s"]["mean"] < p["time_s"]["mean"]
    assert all(c["grasps"] == 1 and c["switch_time_s"] > 0.0 for c in doc["circuits"])
    # the same schema: the paper's keys are all there
    assert {"toggles", "time_s", "contacts", "circuits"} <= set(doc["phases"]["tpc"])


def test_a_paper_run_has_no_extra_keys(tmp_path: Path) -> None:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["experiment", "--task", "waypoints", "--train-circuits", "1", "--dpcc-circuits", "1",
                     "--no-figures", "--out", str(tmp_path), "--json"]) == 0
    doc = json.loads(buf.getvalue())
    assert "switching" not in doc
    assert set(doc["phases"]["tpc"]) == {"circuits", "toggles", "time_s", "contacts"}
    assert set(doc["circuits"][0]) == {"phase", "index", "toggles", "time_s", "contacts"}


def test_serve_takes_a_switching_and_the_live_session_uses_it() -> None:
    import argparse

    from app.live.loop import ControlLoop
    from app.live.serve_options import add_serve_arguments, loop_config

    p = argparse.ArgumentParser()
    add_serve_arguments(p)
    cfg = loop_config(p.parse_args(["--task", "pick_and_place", "--switching", "adaptive", "--record-dir", "none",
                                    "--checkpoint", "none"]))
    assert cfg.switching == "adaptive"
    loop = ControlLoop(cfg)
    assert loop.session.switching.name == "adaptive" and loop.session.switching.usage is not None
    loop.set_task("corridor3")  # a new session keeps the strategy
    assert loop.session.switching.name == "adaptive"
    with pytest.raises(SystemExit) as e:
        p.parse_args(["--switching", "smart"])
    assert e.value.code == 2


def test_a_layout_naming_a_joint_the_arm_has_not_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from app.tasks import LAYOUTS_DIR

    raw = json.loads((LAYOUTS_DIR / "corridor3.json").read_text())
    raw["joints"][2] = "thumb"
    raw["joint_range"]["thumb"] = raw["joint_range"].pop("wrist_flexion")
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(raw))
    assert main(["experiment", "--task", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: unknown joint 'thumb'; this arm has ['shoulder', 'elbow', 'wrist_rotation', "
                   "'wrist_flexion', 'hand']"]
