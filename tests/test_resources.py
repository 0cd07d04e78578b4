"""Where the data folders are found (app.resources): the installed copy inside the
package first, else the source checkout's top-level folders; DPCC_ARM_MODELS overrides
the arm models. (That a built wheel carries them is checked by .ci/wheel_smoke.py.)"""

from __future__ import annotations

from pathlib import Path

import pytest

import app.resources as resources

REPO = Path(__file__).resolve().parents[1]


def test_a_checkout_reads_the_top_level_folders(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DPCC_ARM_MODELS", raising=False)
    assert resources.arm_models_dir() == REPO / "arm_models"
    assert resources.static_dir() == REPO / "static"
    assert (resources.arm_models_dir() / "bento_arm" / "calibration.json").is_file()
    assert (resources.static_dir() / "index.html").is_file()


def test_the_copy_inside_the_package_comes_first(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    package = tmp_path / "site-packages" / "app"
    (package / "_data" / "static").mkdir(parents=True)
    monkeypatch.setattr(resources, "_PACKAGE_DIR", package)
    monkeypatch.delenv("DPCC_ARM_MODELS", raising=False)
    assert resources.static_dir() == package / "_data" / "static"
    # Not shipped: the folder beside the package (a checkout), never the caller's cwd.
    assert resources.arm_models_dir() == tmp_path / "site-packages" / "arm_models"


def test_dpcc_arm_models_overrides(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DPCC_ARM_MODELS", str(tmp_path))
    assert resources.arm_models_dir() == tmp_path.resolve()
    monkeypatch.setenv("DPCC_ARM_MODELS", "")  # empty: as if unset
    assert resources.arm_models_dir() == REPO / "arm_models"


def test_unknown_folder_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown data folder"):
        resources.data_dir("tests")

