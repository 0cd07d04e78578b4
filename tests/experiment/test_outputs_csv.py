"""The per-step CSV writer (app.experiment.outputs): what csv's default dialect writes."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pytest

from app.experiment.outputs import _fmt, _write_columns_csv


def _reference(cols: dict[str, np.ndarray]) -> bytes:
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(list(cols))
    rows = [[_fmt(v) for v in c.tolist()] if c.dtype.kind == "f" else c.tolist() for c in cols.values()]
    w.writerows(zip(*rows))
    return buf.getvalue().encode()


@pytest.mark.parametrize("names", [["shoulder", "elbow"], ["a,b", 'say "x"']])
def test_bytes_equal_the_csv_module(tmp_path: Path, names: list[str]) -> None:
    # Plain names take the fast path; names needing quotes take csv's own.
    rng = np.random.default_rng(0)
    cols = {
        "step": np.arange(50),
        "t_s": np.arange(50) / 30.0,
        "attended": np.array([names[i % 2] for i in range(50)]),
        "angle": np.concatenate([rng.normal(size=46), [np.nan, np.inf, -0.0, 1e-12]]),
        "toggle": (np.arange(50) % 7 == 0).astype(np.int64),
    }
    path = tmp_path / "steps.csv"
    _write_columns_csv(path, cols)
    assert path.read_bytes() == _reference(cols)
    back = list(csv.reader(path.open(newline="")))
    assert back[0] == list(cols) and len(back) == 51
    assert {r[2] for r in back[1:]} == set(names)
