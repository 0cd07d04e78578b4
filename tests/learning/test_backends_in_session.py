"""The learner's two paths inside a whole closed-loop session give the same run."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from app.experiment.runner import ExperimentConfig, run_experiment
from app.learning.gvf import numba_available


def _run(monkeypatch: pytest.MonkeyPatch, backend: str):  # type: ignore[no-untyped-def]
    monkeypatch.setenv("DPCC_LEARNER_BACKEND", backend)
    return run_experiment(ExperimentConfig(task="maze", seed=3, train_circuits=1, dpcc_circuits=1))


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
def test_numba_and_numpy_sessions_agree_to_rounding(monkeypatch: pytest.MonkeyPatch) -> None:
    a, b = _run(monkeypatch, "numpy"), _run(monkeypatch, "numba")
    assert len(a.records) == len(b.records) > 1000
    assert [c.toggles for c in a.circuits] == [c.toggles for c in b.circuits]
    assert_array_equal([r.attended for r in a.records], [r.attended for r in b.records])
    pa = np.array([r.prediction_rad for r in a.records])
    pb = np.array([r.prediction_rad for r in b.records])
    assert_allclose(pb, pa, rtol=0, atol=1e-11)
    assert_allclose(np.array([r.td_error for r in b.records]), np.array([r.td_error for r in a.records]),
                    rtol=0, atol=1e-11)
    assert_allclose(np.array([r.command_rad_s for r in b.records]),
                    np.array([r.command_rad_s for r in a.records]), rtol=0, atol=1e-10)
    # The records own their arrays: TD errors of different steps are different objects.
    assert b.records[10].td_error is not b.records[11].td_error
