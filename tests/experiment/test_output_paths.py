"""Every command that writes checks its output path before any work: one line, exit 2."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import app.experiment.runner as runner
from app.cli import main
from app.core.paths import check_output_dir, check_output_file


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any simulation, replay, export or report started counts as a failure."""

    def boom(*a: object, **k: object) -> None:
        raise AssertionError("work started before the output path was checked")

    monkeypatch.setattr(runner, "run_experiment", boom)
    import app.experiment.recorded as recorded
    import app.experiment.replay as replay

    monkeypatch.setattr(replay, "replay", boom)
    monkeypatch.setattr(replay, "export", boom)
    monkeypatch.setattr(recorded, "read_recorded", boom)
    import app.experiment.report as report

    monkeypatch.setattr(report, "read_recorded", boom)


def _one_line(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("error: ")
    for n in needles:
        assert n in err, err
    return err


@pytest.fixture
def session_dir(tmp_path: Path) -> Path:
    d = tmp_path / "session"
    d.mkdir()
    (d / "steps.csv").write_text("step,t_s\n")
    return d


def test_experiment_out_under_a_file_is_refused_before_the_simulation(no_work: None,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["experiment", "--task", "waypoints", "--out", "/dev/null/x"]) == 2
    _one_line(capsys, "--out /dev/null/x", "/dev/null is not a folder")


def test_experiment_out_that_is_a_file(no_work: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "f"
    f.write_text("")
    assert main(["experiment", "--out", str(f)]) == 2
    _one_line(capsys, "not a folder")


def test_report_out_refused(no_work: None, session_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(session_dir), "--out", "/dev/null/r"]) == 2
    _one_line(capsys, "--out /dev/null/r", "/dev/null is not a folder")


def test_report_of_a_missing_session_creates_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(tmp_path / "nope")]) == 2
    _one_line(capsys, "no such session folder")
    assert not (tmp_path / "nope").exists()


def test_replay_out_refused(no_work: None, session_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(session_dir), "--out", "/dev/null/x.png"]) == 2
    _one_line(capsys, "--out /dev/null/x.png")


def test_export_out_refused(no_work: None, session_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", str(session_dir), "--out", "/dev/null/x.csv"]) == 2
    _one_line(capsys, "--out /dev/null/x.csv")
    assert main(["export", str(session_dir), "--out", str(session_dir)]) == 2
    _one_line(capsys, "is a folder, not a file")


@pytest.mark.parametrize("option,value,needle", [
    ("--record-dir", "/dev/null/rec", "--record-dir /dev/null/rec"),
    ("--checkpoint", "/dev/null/ck/latest.npz", "--checkpoint /dev/null/ck/latest.npz"),
])
def test_serve_output_paths_refused_before_anything_starts(option: str, value: str, needle: str,
                                                            monkeypatch: pytest.MonkeyPatch,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("fastapi")
    import app.live.serve as serve

    def boom(*a: object, **k: object) -> int:
        raise AssertionError("serve started before its output paths were checked")

    monkeypatch.setattr(serve, "_serve", boom)
    assert main(["serve", option, value, "--api-port", "0", "--viser-port", "0"]) == 2
    _one_line(capsys, needle)


def test_check_output_dir_creates_a_writable_folder(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b"
    assert check_output_dir(target) is None
    assert target.is_dir() and list(target.iterdir()) == []  # the probe is gone


def test_check_output_dir_leaves_nothing_behind_when_refused(tmp_path: Path) -> None:
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        problem = check_output_dir(ro / "x" / "y")
        assert problem is not None and "cannot create" in problem
        assert not (ro / "x").exists()
    finally:
        ro.chmod(0o700)


def test_check_output_file(tmp_path: Path) -> None:
    assert check_output_file(tmp_path / "d" / "f.png") is None
    assert (tmp_path / "d").is_dir() and not (tmp_path / "d" / "f.png").exists()
    assert "is a folder" in str(check_output_file(tmp_path))
    assert check_output_file("/dev/null/f.png", "--checkpoint") == \
        "--checkpoint /dev/null/f.png: /dev/null is not a folder"
