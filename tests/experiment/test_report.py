"""The report of a recorded live session: the same Table I and figures as ``experiment``,
per phase, with the settings in force for each circuit."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from app.cli import main
from app.core.clock import SimClock
from app.experiment.report import write_report
from app.live.loop import ControlLoop, LoopConfig
from app.live.settings import apply_settings
from app.tasks.stats import phase_summary


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list, float]:
    """A live session on a simulated clock: 2 TPC + 2 DPCC waypoint circuits, k changed
    through the settings path 5 s into the third circuit."""
    base = tmp_path_factory.mktemp("sessions")
    clock = SimClock()
    loop = ControlLoop(LoopConfig(task="waypoints", record_dir=base, auto_dpcc_after=2, seed=1),
                       clock=clock, sleep=clock.advance)
    changed_at = -1.0
    ticks_in_third = 0
    try:
        while len(loop.session.task.circuits) < 4:
            loop.tick()
            clock.advance(1 / 30)
            ticks_in_third += len(loop.session.task.circuits) == 2
            if changed_at < 0 and ticks_in_third == 150:
                apply_settings(loop, {"k": 0.05})
                changed_at = clock.now()
            assert clock.now() < 600
        circuits = list(loop.session.task.circuits)
        assert loop.recorder is not None
        folder = loop.recorder.folder
    finally:
        loop.stop(checkpoint=False)
    return folder, circuits, changed_at


def test_report_has_the_loops_table_one_per_phase(recorded: tuple[Path, list, float], tmp_path: Path) -> None:
    folder, circuits, _ = recorded
    index = write_report(folder, tmp_path / "rep")
    assert index == tmp_path / "rep" / "index.html"
    doc = json.loads((tmp_path / "rep" / "summary.json").read_text())
    want = phase_summary(circuits)
    for ph in ("tpc", "dpcc"):
        got = {k: v for k, v in doc["phases"][ph].items() if k != "k"}
        assert got == want[ph]  # the circuits travel through the events at full precision
    assert [c["index"] for c in doc["circuits"]] == [c.index for c in circuits]
    assert [c["phase"] for c in doc["circuits"]] == ["tpc", "tpc", "dpcc", "dpcc"]
    assert doc["task"] == "waypoints" and doc["k"] == 0.025
    assert doc["steps"] > 0 and doc["prediction_nrmse"]["end_of_training"]["circuit"] == 1


def test_each_circuit_carries_the_settings_in_force_when_it_started(recorded: tuple[Path, list, float],
                                                                    tmp_path: Path) -> None:
    folder, circuits, changed_at = recorded
    write_report(folder, tmp_path)
    doc = json.loads((tmp_path / "summary.json").read_text())
    ks = [c["settings"]["k"] for c in doc["circuits"]]
    modes = [c["settings"]["mode"] for c in doc["circuits"]]
    # The third circuit started at k = 0.025 and k changed during it; the fourth ran at 0.05.
    assert ks == [0.025, 0.025, 0.025, 0.05]
    assert modes == ["tpc", "tpc", "dpcc", "dpcc"]
    assert [c["changed_during"] for c in doc["circuits"]] == [[], [], ["k"], []]
    assert circuits[2].t_start_s < changed_at <= circuits[2].t_end_s
    assert doc["phases"]["dpcc"]["k"] == [0.025, 0.05]
    groups = {(g["phase"], g["settings"].split()[0]): g["circuits"] for g in doc["by_settings"]}
    assert groups == {("tpc", "k=0.025"): 2, ("dpcc", "k=0.025"): 1, ("dpcc", "k=0.05"): 1}
    timeline = [(e["detail"], e["changes"].get("mode"), e["changes"].get("k")) for e in doc["settings_timeline"]]
    assert timeline == [("start", "tpc", 0.025), ("auto: mode=dpcc", "dpcc", None), ("update", None, 0.05)]


def test_the_page_shows_the_tables_and_embeds_the_figures(recorded: tuple[Path, list, float], tmp_path: Path) -> None:
    folder, _, _ = recorded
    text = write_report(folder, tmp_path).read_text()
    for heading in ("Table I per phase", "Per phase and settings", "Circuits", "Settings timeline", "Figures"):
        assert f"<h2>{heading}</h2>" in text
    assert len(re.findall(r'src="data:image/png;base64,[A-Za-z0-9+/=]{1000,}"', text)) == 4
    for png in ("fig3b_ideal_outcomes.png", "fig3c_dpcc_vs_training.png", "fig4_angles.png", "circuits.png"):
        assert (tmp_path / png).stat().st_size > 10_000
    assert "auto: mode=dpcc" in text and "k=0.05" in text


def test_cli_report_defaults_to_the_session_folder(recorded: tuple[Path, list, float],
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    folder, _, _ = recorded
    assert main(["report", str(folder)]) == 0
    assert (folder / "report" / "index.html").is_file() and (folder / "report" / "summary.json").is_file()
    assert "index.html" in capsys.readouterr().out


def test_a_recording_without_its_start_settings_is_refused(recorded: tuple[Path, list, float], tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    folder, _, _ = recorded
    old = tmp_path / "old"
    old.mkdir()
    (old / "steps.csv").write_bytes((folder / "steps.csv").read_bytes())
    lines = (folder / "events.jsonl").read_text().splitlines()
    (old / "events.jsonl").write_text("\n".join(ln for ln in lines if '"start"' not in ln) + "\n")
    assert main(["report", str(old), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "names no task" in err and len(err.splitlines()) == 1


def test_mcap_only_session_reads_the_same(recorded: tuple[Path, list, float], tmp_path: Path) -> None:
    folder, _, _ = recorded
    only = tmp_path / "mcap_only"
    only.mkdir()
    (only / "session.mcap").write_bytes((folder / "session.mcap").read_bytes())
    write_report(only, tmp_path / "a")
    write_report(folder, tmp_path / "b")
    a = json.loads((tmp_path / "a" / "summary.json").read_text())
    b = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert a["phases"] == b["phases"] and a["circuits"] == b["circuits"] and a["steps"] == b["steps"]
