"""Learner reset, save and load, and the checkpoint folder as a security boundary."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.live.routers.deps import resolve_checkpoint_path


def _weights(loop: Any) -> np.ndarray:
    return loop.call(lambda: loop.session.td.w.copy())


def _freeze(client: Any, step: Any) -> None:
    """Arm held and learning off: weights and predictions stay put."""
    client.post("/api/task/stop")
    client.patch("/api/settings", json={"learning": False})
    step(3)


def _prediction_after_ticks(client: Any, step: Any) -> list[float]:
    step(3)
    return client.get("/api/state").json()["prediction_rad"]


def test_save_load_round_trip(client: Any, loop: Any, tmp_path: Path, step: Any) -> None:
    step(15)  # learn something first
    _freeze(client, step)
    p0, w0 = _prediction_after_ticks(client, step), _weights(loop)

    r = client.post("/api/learner/save", json={"path": "round.npz"})
    assert r.status_code == 200, r.text
    assert r.json()["path"] == "round.npz"
    assert Path(r.json()["file"]) == (tmp_path / "ckpt" / "round.npz").resolve()

    assert client.post("/api/learner/reset").status_code == 200
    p1 = _prediction_after_ticks(client, step)
    assert not np.allclose(p1, p0, atol=1e-6) and not np.array_equal(_weights(loop), w0)

    r = client.post("/api/learner/load", json={"path": "round.npz"})
    assert r.status_code == 200, r.text
    np.testing.assert_array_equal(_weights(loop), w0)
    np.testing.assert_allclose(_prediction_after_ticks(client, step), p0, atol=1e-12)


def test_save_without_a_path_names_the_file(client: Any, tmp_path: Path) -> None:
    r = client.post("/api/learner/save")
    assert r.status_code == 200, r.text
    name = r.json()["path"]
    assert name.startswith("waypoints-") and name.endswith(".npz")
    assert (tmp_path / "ckpt" / name).is_file()
    # A name without a suffix gets .npz; sub-folders inside the folder are fine.
    assert client.post("/api/learner/save", json={"path": "sub/dir/x"}).json()["path"] == "sub/dir/x.npz"
    assert client.post("/api/learner/load", json={"path": "sub/dir/x.npz"}).status_code == 200


def test_corrupt_checkpoint_is_refused_and_nothing_changes(client: Any, loop: Any, tmp_path: Path,
                                                           step: Any) -> None:
    _freeze(client, step)
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    (ckpt / "bad.npz").write_bytes(b"this is not a zip file")
    before, w0 = client.get("/api/settings").json(), _weights(loop)
    r = client.post("/api/learner/load", json={"path": "bad.npz"})
    assert r.status_code == 422
    d = r.json()["detail"][0]
    assert d["loc"] == ["body", "path"] and "corrupt" in d["msg"]
    np.testing.assert_array_equal(_weights(loop), w0)
    assert client.get("/api/settings").json() == before
    assert (ckpt / "bad.npz").read_bytes() == b"this is not a zip file"  # left in place


@pytest.mark.parametrize(("key", "value"), [
    ("feature_traces", np.zeros(3)),  # a trace per joint: this session has two
    ("prev_active", np.array([0, 5, 99999])),  # beyond the feature vector
    ("prev_active", np.array([-1, 5])),  # negative: numpy would wrap round to the last rows
    ("prev_active", np.array([5, 5])),  # not distinct
    ("td_gamma", np.array([0.95, 1.5])),  # the learner's own rule
    ("assist_bank_w", np.full((2049, 12), np.nan)),  # non-finite assistance weights
])
def test_a_checkpoint_that_does_not_fit_is_refused_and_nothing_changes(
        client: Any, loop: Any, tmp_path: Path, step: Any, key: str, value: np.ndarray) -> None:
    step(15)
    _freeze(client, step)
    assert client.post("/api/learner/save", json={"path": "good.npz"}).status_code == 200
    ckpt = tmp_path / "ckpt"
    with np.load(ckpt / "good.npz") as z:
        data = {k: z[k] for k in z.files}
    data[key] = value
    np.savez(ckpt / "bad.npz", **data)  # type: ignore[arg-type]
    before, w0 = client.get("/api/settings").json(), _weights(loop)
    prev = loop.call(lambda: loop.session._prev_active)
    r = client.post("/api/learner/load", json={"path": "bad.npz"})
    assert r.status_code == 422, r.text
    np.testing.assert_array_equal(_weights(loop), w0)
    assert client.get("/api/settings").json() == before
    now = loop.call(lambda: loop.session._prev_active)
    assert (prev is None and now is None) or np.array_equal(prev, now)
    step(3)  # and the loop goes on
    assert loop.thread_error is None


def test_checkpoint_of_another_task_is_refused(client: Any, loop: Any) -> None:
    assert client.post("/api/learner/save", json={"path": "wp.npz"}).status_code == 200
    client.put("/api/task", json={"name": "maze"})
    w0 = _weights(loop)
    r = client.post("/api/learner/load", json={"path": "wp.npz"})
    assert r.status_code == 422 and "does not fit" in r.json()["detail"][0]["msg"]
    assert _weights(loop).shape == w0.shape


def test_missing_checkpoint_is_404(client: Any) -> None:
    r = client.post("/api/learner/load", json={"path": "nothing-here.npz"})
    assert r.status_code == 404 and "nothing-here.npz" in r.json()["detail"]


@pytest.mark.parametrize("path", ["../escape.npz", "../../escape.npz", "sub/../../escape.npz", "/tmp/escape.npz",
                                  "/etc/passwd", "..", ".", "", "x.txt", "a\x00b.npz"])
@pytest.mark.parametrize("action", ["save", "load"])
def test_paths_outside_the_checkpoint_folder_are_refused(client: Any, tmp_path: Path, action: str,
                                                         path: str) -> None:
    r = client.post(f"/api/learner/{action}", json={"path": path})
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == ["body", "path"]
    assert not (tmp_path / "escape.npz").exists() and not Path("/tmp/escape.npz").exists()


def test_symlink_out_of_the_folder_is_refused(client: Any, tmp_path: Path) -> None:
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    outside = tmp_path / "outside"
    outside.mkdir()
    os.symlink(outside, ckpt / "link")
    r = client.post("/api/learner/save", json={"path": "link/x.npz"})
    assert r.status_code == 422 and not (outside / "x.npz").exists()


def test_absolute_path_inside_the_folder_is_allowed(client: Any, tmp_path: Path) -> None:
    target = (tmp_path / "ckpt" / "abs.npz").resolve()
    r = client.post("/api/learner/save", json={"path": str(target)})
    assert r.status_code == 200 and r.json()["path"] == "abs.npz" and target.is_file()


def test_reset_forgets_the_weights(client: Any, loop: Any, step: Any) -> None:
    step(15)
    _freeze(client, step)
    w_learned = _weights(loop)
    assert client.post("/api/learner/reset").json() == {"reset": True}
    w = _weights(loop)
    assert not np.array_equal(w, w_learned)
    # Back to the paper's initialisation: every row is the joint's minimum over n_active.
    np.testing.assert_allclose(w, np.broadcast_to(w[0], w.shape))


_SEGMENTS = st.sampled_from(["..", ".", "a", "b.npz", "", "/", "x.txt", "ckpt", "~", "..."])


@settings(max_examples=300, deadline=None)
@given(parts=st.lists(_SEGMENTS, min_size=1, max_size=6), absolute=st.booleans())
def test_resolved_checkpoint_paths_never_leave_the_folder(tmp_path_factory: Any, parts: list[str],
                                                          absolute: bool) -> None:
    root = tmp_path_factory.getbasetemp() / "ckpt-prop" / "root"
    raw = "/".join(parts)
    if absolute:
        raw = str(root.parent) + "/" + raw
    try:
        p = resolve_checkpoint_path(root, raw)
    except ValueError:
        return
    assert p.is_relative_to(root.resolve()) and p != root.resolve() and p.suffix == ".npz"
