"""Shared fixture: one tiny 2 x 2 sweep with 2 seeds on the local pool, run once for the package."""

from __future__ import annotations

from pathlib import Path

import pytest
from sweep_support import TINY, run_cli


@pytest.fixture(scope="package")
def local_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The tiny sweep on 2 local workers, with --json: (its folder, its stdout)."""
    out = tmp_path_factory.mktemp("sweep_local")
    code, stdout, _ = run_cli(["sweep", *TINY, "--out", str(out), "--workers", "2", "--json"])
    assert code == 0
    return out, stdout
