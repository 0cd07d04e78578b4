"""Two runs on one output folder: the second is refused at once, nothing of the first is touched."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from app.cli import main
from app.core.run_lock import lock_output_dir

SHORT = ["--task", "waypoints", "--train-circuits", "1", "--dpcc-circuits", "1", "--seed", "2", "--no-figures"]

HOLDER = """
import sys
from app.core.run_lock import lock_output_dir
lock = lock_output_dir(sys.argv[1])
print("locked", flush=True)
sys.stdin.read()  # hold it until the test closes stdin (or kills this process)
"""


def _holder(folder: Path) -> subprocess.Popen[str]:
    """Another process that holds ``folder``'s lock, as a run in progress does."""
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(folder)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, cwd=Path(__file__).resolve().parents[2])
    assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"  # blocks until it holds it
    return proc


def test_a_second_experiment_on_the_default_folder_is_refused_before_any_work(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "runs" / "experiment"  # the default --out
    out.mkdir(parents=True)
    (out / "summary.json").write_text('{"from": "the first run"}')
    first = _holder(out)
    try:
        assert main(["experiment", *SHORT, "--json"]) == 2
        err = capsys.readouterr()
        assert err.out == ""  # no summary printed, not even the other run's
        assert "runs/experiment: another run is writing to this folder" in err.err and "--out" in err.err
        assert (out / "summary.json").read_text() == '{"from": "the first run"}'
        assert not (out / "steps.csv").exists()
        assert main(["compare", "--task", "waypoints", "--seeds", "1", "--out", str(out)]) == 2
        assert "another run is writing" in capsys.readouterr().err
    finally:
        first.kill()  # the kernel drops the lock with the process: nothing stale is left
        first.wait()
    assert main(["experiment", *SHORT, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc == json.loads((out / "summary.json").read_text()) and doc["seed"] == 2
    assert sorted(p.name for p in out.iterdir()) == ["circuits.csv", "steps.csv", "summary.json"]


def test_the_lock_is_held_for_the_run_and_released_after_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "exp"
    seen: list[str] = []
    import app.experiment.outputs as outputs

    real = outputs.write_outputs

    def write_and_probe(*args: object, **kwargs: object) -> object:
        try:  # while the run writes its files, another run on the folder is refused
            lock_output_dir(out).release()
            seen.append("free")
        except ValueError as e:
            seen.append(str(e))
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(outputs, "write_outputs", write_and_probe)
    assert main(["experiment", *SHORT, "--out", str(out)]) == 0
    capsys.readouterr()
    assert len(seen) == 1 and "another run is writing" in seen[0]
    with lock_output_dir(out):  # released once the command returned
        pass
