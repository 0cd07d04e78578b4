"""The dashboard draws the tasks of more than two joints (corridor3, pick_and_place)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import viser

from app.live.dashboard import Dashboard
from app.live.dashboard._geometry import corridor_walls
from app.live.dashboard._plots import JointSpaceChart
from app.live.loop import ControlLoop
from app.live.loop_config import LoopConfig
from app.tasks import LAYOUTS_DIR, load_task
from tests.waiting import poll_until


def test_walls_of_a_3d_corridor_lie_half_a_width_from_its_projection() -> None:
    p = np.array(json.loads((LAYOUTS_DIR / "corridor3.json").read_text())["centerline"])
    hw = 0.04
    from app.tasks.geometry import Polyline

    xy = p[:, :2]
    keep = np.concatenate(([True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-9))
    line2 = Polyline(xy[keep])
    for wall in corridor_walls(p, hw):
        assert wall.shape[1] == 3
        d, _ = line2.project(wall[:, :2])
        # the projection folds back on itself (the elbow/wrist diagonal is elbow-only in it):
        # no wall point is further than a half width from it, most lie at exactly that
        assert d.max() <= hw + 1e-9 and np.mean(np.abs(d - hw) < 1e-9) > 0.5
        # the third joint follows the centreline's range
        assert p[:, 2].min() - 1e-9 <= wall[:, 2].min() and wall[:, 2].max() <= p[:, 2].max() + 1e-9


@pytest.mark.parametrize("task", ["corridor3", "pick_and_place"])
def test_the_joint_space_view_draws_an_n_joint_task(task: str) -> None:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        layout = load_task(task).layout()
        chart = JointSpaceChart(server.gui, layout)
        n = len(layout["joints"])
        q = np.full(n, 0.05)
        x, *ys = chart.data(q, q + 0.01, n - 1, np.zeros((0, n)), target=None)
        assert len(x) and all(len(y) == len(x) for y in ys)
    finally:
        server.stop()


@pytest.mark.parametrize("task", ["corridor3", "pick_and_place"])
def test_a_live_loop_with_an_n_joint_task_runs_under_the_dashboard(task: str) -> None:
    loop = ControlLoop(LoopConfig(task=task))
    loop.start()
    dash = Dashboard(loop, port=0)
    dash.start()
    try:
        # The loop and the dashboard run on their own real-time threads here (the subject).
        poll_until(lambda: dash.joint_space is not None and loop.snapshot.step > 30, 5.0)
        assert dash.joint_space is not None and dash.joint_space.kind == load_task(task).kind
        assert loop.snapshot.task["name"] == task
        assert loop.thread_alive and loop.thread_error is None
    finally:
        dash.stop()
        loop.stop()


def test_the_status_panel_shows_the_joints_the_next_toggle_offers() -> None:
    from app.live.dashboard._status import status_html

    loop = ControlLoop(LoopConfig(task="pick_and_place", switching="adaptive", record_dir=None, checkpoint_path=None))
    snap = loop.snapshot
    assert snap.switching is not None and snap.switching["name"] == "adaptive"
    # untrained: the cyclic order after the attended joint (the one left comes last, not shown)
    assert snap.switching["next_joints"] == ["elbow", "wrist_flexion", "hand"]
    page = status_html(snap)
    assert 'data-testid="next-joints"' in page and "next toggle (adaptive)" in page
    # two joints: nothing to choose, nothing shown
    two = ControlLoop(LoopConfig(task="waypoints", switching="adaptive", record_dir=None, checkpoint_path=None))
    assert 'data-testid="next-joints"' not in status_html(two.snapshot)
